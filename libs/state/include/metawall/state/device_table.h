// The newest state of every device (docs/ARCHITECTURE.md data flow step 1), the sequence rules that
// keep replayed and stale reordered packets out, staleness, and frame-locked packets. Pure: times
// come in as arguments (monotonic microseconds for intervals, wall-clock microseconds for the
// wire).
//
// Sequence rules (handheld.proto): packets of one boot of a device must carry increasing
// sequence numbers; one at or below the newest accepted of its boot is dropped as replayed. A
// packet with another boot id is a restarted handheld: accepted, and its sequence starts over.
//
// Time rules, where packets are signed (DeviceTableOptions::signed_times; stated turns them on
// with device keys, docs/SECURITY.md): a signed send_time_us is the handheld's word, so it can
// be held to it.
//   - Every packet's send_time_us must lie within max_clock_skew_us of stated's clock (the
//     offer's wall_us), else it is dropped as clock_skew. A recorded packet is of use to whoever
//     replays it for that long at most.
//   - A packet whose boot id is not the device's newest boot is accepted (as a restart) only if
//     it was sent later than the device's newest accepted packet, of any boot; else it is dropped
//     as old_boot. A boot the device left is thus refused whatever the number of boots since
//     (the sends of a later boot come after every send of an earlier one), and a replay can
//     never make the device leave its live boot, so the live handheld is never locked out.
//     Without keys a new boot id is taken as a restart at once: anyone may then forge any boot,
//     sequence and time, so holding unsigned senders to their clocks would only turn away
//     honest handhelds whose clock is unset.
// What these rules cost an honest handheld: its clock must be within the skew of stated's
// (handheld/ stamps each packet with its wall clock as it sends it; frame-locked scripts are sent
// as they run, so their stamps are fresh too; USB pointers take no such checks, set() below), and
// a handheld whose clock is stepped back across a reboot is refused until its clock passes its
// previous boot's newest stamp, at most the skew later.
//
// Why the newest send times need not outlive stated (nothing is written to disk): after a
// restart of stated a device is new, and the first packet of any boot is accepted. A replay then
// needs a packet recorded within the skew (30 s by default), and it holds the device only until
// the live handheld's next packet: that one is sent later (a new boot's time rule) or numbered
// higher (the same boot's sequence), so it is accepted and the replay is superseded within one
// packet interval. It cannot lock the handheld out, which is what an outlived record would guard
// against.
//
// Frame-locked packets (HandheldPacket.frame > 0, interfaces.md): kept pending per device (at
// most max_pending_per_device, oldest dropped first; a newer packet for the same frame replaces
// the older). applyPending(N, floor), which latching snapshot N calls first, applies to each
// device the newest pending packet with frame <= N: the state as of frame N whatever the order
// in which frames are latched. It forgets only the packets no frame from `floor` on can choose
// (the latch's oldest frame that can still be latched), so a request that latches a frame ahead
// of the renderers takes nothing from the frames between: they get what a clean run gives them.
// Pending packets keep the device fresh but are not its state until applied.
//
// Each device keeps its state already encoded as the head of its snapshot entry (DeviceState
// fields 1-3: id, the packet's bytes as they arrived in its SignedPacket's body, arrival time),
// written when the state is applied. The table also keeps every device's whole entry (Snapshot
// field 3: the head, stale, source) in one block in id order, the snapshot's body: a state whose
// entry keeps its size is written over its old entry there as it is applied, so latching a
// snapshot of 1,000 devices is a copy of one block, not a gather of 1,000 entries from as many
// places in memory at the moment a renderer waits. What changes an entry's size (a device's
// first state, a packet of another size, a device going stale or fresh again) has the block
// built anew at the next snapshot. Staleness is checked against the block only once the first
// fresh device in it can have gone stale (the oldest last_seen_us plus the timeout, as of the
// last check), so a steady wall checks about once per timeout. Not thread-safe: stated's loop
// thread owns it.
#pragma once

#include <cstddef>
#include <cstdint>
#include <deque>
#include <memory>
#include <span>
#include <string>
#include <unordered_map>
#include <vector>

#include "metawall/state/packet_codec.h"
#include "metawall/v1/handheld.pb.h"

namespace metawall::state {

namespace wire {
class RawWriter;
}

enum class Source { kUdp, kUsb };
// DeviceState.source: "udp" or "usb".
std::string_view sourceName(Source source);

inline constexpr int64_t kDefaultStaleAfterUs = 2'000'000;
inline constexpr int64_t kDefaultMaxClockSkewUs = 30'000'000;

struct DeviceTableOptions {
  // A device without an accepted packet for longer than this is stale (snapshot says so, the
  // last state is kept). Default 2 s (wall file stated.stale_after_ms).
  int64_t stale_after_us = kDefaultStaleAfterUs;
  size_t max_pending_per_device = 4096;
  // Devices tracked at most: with keys the key table bounds them; without, this does, so that
  // made-up device ids cost a bounded table. Packets of further devices are unknown_device.
  size_t max_devices = 65536;
  // The time rules above (stated: where the wall has device keys). max_clock_skew_us 0 leaves
  // the skew unchecked; the boots are still ordered by their send times.
  bool signed_times = false;
  int64_t max_clock_skew_us = kDefaultMaxClockSkewUs;
};

class DeviceTable {
 public:
  struct Device {
    uint32_t id = 0;
    // The applied state encoded as DeviceState fields 1-3 (see above); empty until a first state
    // is applied. The serialized HandheldPacket lies at [body_offset, body_offset + body_size).
    std::string encoded;
    uint32_t body_offset = 0;
    uint32_t body_size = 0;
    std::string_view body() const {
      return std::string_view(encoded).substr(body_offset, body_size);
    }
    bool has_state = false;
    uint64_t sequence = 0;  // of the applied state
    uint64_t arrival_wall_us = 0;
    Source source = Source::kUdp;
    int64_t last_seen_us = 0;  // newest accepted packet, pending ones included
    // Sequence checking of the current boot.
    bool has_boot = false;
    uint64_t boot_id = 0;
    uint64_t newest_sequence = 0;
    // send_time_us of the newest accepted packet, any boot (the time rules).
    uint64_t newest_send_us = 0;
    // The pending packet (its sequence) that the applied state came from; 0: none.
    uint64_t applied_pending_sequence = 0;
    struct Pending {
      uint64_t frame;
      uint64_t sequence;
      std::string body;
      uint64_t arrival_wall_us;
    };
    std::deque<Pending> pending;  // ascending by frame
    // Its entry in the snapshot block (offset, size incl. tag and length, the stale flag it was
    // written with), meaningful while the block is valid and in_block.
    bool in_block = false;
    bool block_stale = false;
    uint32_t block_offset = 0;
    uint32_t block_size = 0;
  };

  explicit DeviceTable(DeviceTableOptions options = {});

  // Offers an authenticated packet whose serialized form is `body`. Returns kNone when accepted
  // (applied now, or pending when packet.frame > 0), kReplayed under the sequence rules,
  // kClockSkew or kOldBoot under the time rules, or kUnknownDevice when a new device would
  // exceed max_devices. `now_us` is monotonic and non-decreasing; `wall_us` is stated's clock
  // (microseconds since the Unix epoch): what the time rules compare with, and
  // DeviceState.arrival_time_us.
  DropReason offer(const v1::HandheldPacket& packet, std::span<const std::byte> body, Source source,
                   int64_t now_us, uint64_t wall_us);
  // Applies a state without sequence checks (USB pointers, whose reports carry none).
  void set(const v1::HandheldPacket& packet, Source source, int64_t now_us, uint64_t wall_us);

  // Applies, per device, the newest pending packet with frame <= `frame`, and forgets the
  // pending packets that no frame >= `floor` can choose (see above). `floor` <= `frame`.
  void applyPending(uint64_t frame, uint64_t floor);

  // Appends a serialized v1::Snapshot to `out`: `frame`, `latched_wall_us`, every device with a
  // state in id order (stale as of `now_us`), and the primary device as snapshot.proto defines it
  // (the lowest-numbered non-stale device, else the lowest-numbered stale one, else 0). With
  // `wrap_field` > 0 the snapshot is written as that length-delimited field of an enclosing
  // message (1: QueryResponse.snapshot), so a query's response is built in one go.
  void writeSnapshot(uint64_t frame, uint64_t latched_wall_us, int64_t now_us, std::string& out,
                     uint32_t wrap_field = 0) const;

  struct Counts {
    uint32_t active = 0;  // devices seen within the stale timeout
    uint32_t stale = 0;   // devices seen before it
    size_t pending = 0;   // frame-locked packets kept (waiting, or the state of a latchable frame)
  };
  Counts counts(int64_t now_us) const;

  // The device, or nullptr when never seen.
  const Device* find(uint32_t id) const;
  size_t size() const { return by_id_.size(); }
  const DeviceTableOptions& options() const { return options_; }
  bool isStale(const Device& device, int64_t now_us) const {
    return now_us - device.last_seen_us > options_.stale_after_us;
  }

 private:
  Device* findOrAdd(uint32_t id);
  // A DeviceState's encoded size: the device's encoded head plus stale and source.
  static size_t entrySize(const Device& device, bool stale);
  void applyState(Device& device, std::string_view body, uint64_t sequence, uint64_t wall_us);
  // A packet from `source` arrived for `device` at `now_us` (accepted, applied or pending).
  void touch(Device& device, Source source, int64_t now_us);
  // Writes the device's whole snapshot entry (Snapshot field 3) as of `stale`.
  static void writeEntry(const Device& device, bool stale, wire::RawWriter& w);
  // Makes the snapshot block current as of `now_us`: checks staleness when due, rebuilds the
  // block when it is invalid.
  void refreshBlock(int64_t now_us) const;
  int64_t staleCheckAfter(int64_t oldest_fresh) const;
  void addPending(Device& device, const v1::HandheldPacket& packet, std::span<const std::byte> body,
                  uint64_t wall_us);

  DeviceTableOptions options_;
  std::unordered_map<uint32_t, std::unique_ptr<Device>> by_id_;
  std::vector<Device*> ordered_;  // ascending id, for snapshots
  size_t pending_total_ = 0;      // frame-locked packets waiting, over all devices
  // The snapshot block (see above): a cache that writeSnapshot brings up to date.
  mutable std::string block_;
  mutable bool block_valid_ = false;
  mutable int64_t stale_check_after_us_ = 0;  // no fresh device in the block is stale before
  mutable const Device* block_primary_ = nullptr;
};

}  // namespace metawall::state

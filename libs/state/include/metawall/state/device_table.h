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
// Frame-locked packets (HandheldPacket.frame > 0, interfaces.md): kept pending per device (a
// newer packet for the same frame replaces the older). applyPending(N, floor), which latching
// snapshot N calls first, applies to each device the newest pending packet with frame <= N: the
// state as of frame N whatever the order in which frames are latched. It forgets only the packets
// no frame from `floor` on can choose (the latch's oldest frame that can still be latched), so a
// request that latches a frame ahead of the renderers takes nothing from the frames between: they
// get what a clean run gives them. Pending packets keep the device fresh but are not its state
// until applied.
//
// What bounds the table's memory, whatever its peers send (stated must not grow with the input;
// each bound is counted where it bites, never silent):
//   - Devices: at most max_devices. A new device when the table is full takes the place of the
//     device seen longest ago if that one is stale (its state and pending packets go with it:
//     counted in evicted() and pendingDropped(kEvicted)); else its packet is dropped as
//     too_many_devices. Every entry of a snapshot is at most a datagram's body plus a few bytes,
//     so a snapshot is at most maxSnapshotBytes(max_devices). An evicted device's sequence and
//     send times are forgotten as a restart of stated forgets them (see above: a replay then
//     holds the device only until the live handheld's next packet).
//   - Pending packets: at most max_pending_per_device per device and max_pending_total in all,
//     each body at most kMaxDatagramBytes (a longer body is refused as oversized), so the bodies
//     held are at most max_pending_total * kMaxDatagramBytes. What goes when a cap bites is what
//     costs the wall least: at a device's cap its packet furthest ahead (the frames the wall
//     reaches last); at the total cap, first the packets of stale devices, then the packets
//     furthest ahead of every device, furthest first. The total cap frees an eighth of itself at
//     once, so that a flood at the cap costs one pass over the table per eighth, not per packet.
//   - Frames far ahead: once a frame was latched (setNewestLatched), a packet for a frame more
//     than max_frames_ahead beyond the newest latched frame is refused as frame_too_far_ahead
//     (4,096 frames are over a minute of a wall's frames; a handheld keeps its script within a
//     window of the newest latched frame, StatedStats.newest_latched_frame), and the packets kept
//     from before for such frames are forgotten (kTooFarAhead). Before the first latch any frame
//     is taken, as after a restart of stated while the wall runs.
//
// Each device keeps its state already encoded as the head of its snapshot entry (DeviceState
// fields 1-3: id, the packet's bytes as they arrived in its SignedPacket's body, arrival time),
// written when the state is applied. The table also keeps every device's whole entry (Snapshot
// field 3: the head, stale, source, clock offset) in one block in id order, the snapshot's body: a
// state whose entry keeps its size is written over its old entry there as it is applied (and an
// entry whose clock offset moved, as a pending packet moves it), so latching a snapshot of 1,000
// devices is a copy of one block, not a gather of 1,000 entries from as many places in memory at
// the moment a renderer waits. What changes an entry's size (a device's first state, a packet of
// another size, a device going stale or fresh again, a clock offset of another varint length:
// seldom, its minimum moves by microseconds) has the block built anew at the next snapshot.
// Staleness is checked against the block only once the first fresh device in it can have gone stale
// (the oldest last_seen_us plus the timeout, as of the last check), so a steady wall checks about
// once per timeout. Not thread-safe: stated's loop thread owns it.
#pragma once

#include <array>
#include <cstddef>
#include <cstdint>
#include <deque>
#include <memory>
#include <span>
#include <string>
#include <string_view>
#include <unordered_map>
#include <vector>

#include "metawall/state/clock_offset.h"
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
// A wall has a few handhelds; 4,096 devices of the largest packets make a snapshot of 4.4 MB, and
// the 64 latched snapshots a running wall keeps 279 MB at most.
inline constexpr size_t kDefaultMaxDevices = 4096;
// 68 s of frames at 60 Hz per device; 64 MiB of bodies at most in all.
inline constexpr size_t kDefaultMaxPendingPerDevice = 4096;
inline constexpr size_t kDefaultMaxPendingTotal = 65536;

// The largest serialized QueryResponse holding a snapshot of `devices` devices (every entry at
// its largest: a packet of kMaxDatagramBytes, the largest id, times and source): what a query
// stream must be able to carry (stated checks its device cap against its answer limit).
size_t maxSnapshotBytes(size_t devices);

// Devices whose predicted gaze a snapshot carries at most (Snapshot.predicted, gaze prediction
// on; state_service.h), the lowest ids first: a wall has a few viewers, and maxSnapshotBytes
// keeps room for them whatever the table holds.
inline constexpr size_t kMaxPredictedDevices = 64;
// The largest Snapshot.predicted entry (field 5, tag and length included).
size_t maxPredictedEntryBytes();
// The largest entry (Snapshot field 3, tag and length included) of one device.
size_t maxSnapshotEntryBytes();

// Why a pending frame-locked packet was forgotten before its frames were latched (the bounds
// above; a packet applied, or one no frame still to be latched can choose, is not dropped).
enum class PendingDrop {
  kDeviceCap,      // its device held max_pending_per_device: the packet furthest ahead went
  kTotalCapStale,  // the table held max_pending_total: a stale device's packet
  kTotalCapAhead,  // the same, no stale device's left: the packet furthest ahead
  kTooFarAhead,    // more than max_frames_ahead beyond the newest latched frame
  kEvicted,        // its device was evicted for a new one
  kNewBoot,        // its device restarted: the script the packet belonged to is gone
  kCount,          // number of reasons, not a reason
};
inline constexpr size_t kPendingDropCount = static_cast<size_t>(PendingDrop::kCount);
// Metric label: "device_cap", "total_cap_stale", "total_cap_ahead", "too_far_ahead", "evicted",
// "new_boot".
std::string_view pendingDropName(PendingDrop reason);

struct DeviceTableOptions {
  // A device without an accepted packet for longer than this is stale (snapshot says so, the
  // last state is kept). Default 2 s (wall file stated.stale_after_ms).
  int64_t stale_after_us = kDefaultStaleAfterUs;
  size_t max_pending_per_device = kDefaultMaxPendingPerDevice;  // at least 1
  size_t max_pending_total = kDefaultMaxPendingTotal;           // at least 1
  // Frames beyond the newest latched frame a pending packet may be for (see above).
  uint64_t max_frames_ahead = kDefaultMaxPendingPerDevice;
  // Devices tracked at most (at least 1): made-up device ids (on a wall without keys) cost a
  // bounded table, and a snapshot fits its stream (maxSnapshotBytes).
  size_t max_devices = kDefaultMaxDevices;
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
    // The device's clock against stated's (clock_offset.h; DeviceState.clock_offset_us): fed by
    // every accepted packet with a send time, pending ones included, at the arrival time the
    // table records; reset by a new boot. A USB pointer's state (set()) is stamped with stated's
    // own clock: it resets the estimate, which a snapshot then leaves out.
    ClockOffsetEstimator clock;
    // The pending packet (its sequence) that the applied state came from; 0: none.
    uint64_t applied_pending_sequence = 0;
    struct Pending {
      uint64_t frame;
      uint64_t sequence;
      std::string body;
      uint64_t arrival_wall_us;
    };
    std::deque<Pending> pending;  // ascending by frame
    // The devices in the order they were last seen (last_seen_us ascending): the first is the
    // one an eviction takes.
    Device* seen_before = nullptr;
    Device* seen_after = nullptr;
    // Its entry in the snapshot block (offset, size incl. tag and length, the stale flag it was
    // written with), meaningful while the block is valid and in_block.
    bool in_block = false;
    bool block_stale = false;
    uint32_t block_offset = 0;
    uint32_t block_size = 0;
  };

  explicit DeviceTable(DeviceTableOptions options = {});

  // Offers an authenticated packet whose serialized form is `body`. Returns kNone when accepted
  // (applied now, or pending when packet.frame > 0), kOversized for a body longer than
  // kMaxDatagramBytes, kFrameTooFarAhead (see above), kReplayed under the sequence rules,
  // kClockSkew or kOldBoot under the time rules, or kTooManyDevices when a new device finds the
  // table full and no device to evict. `now_us` is monotonic and non-decreasing; `wall_us` is
  // stated's clock (microseconds since the Unix epoch): what the time rules compare with, and
  // DeviceState.arrival_time_us.
  DropReason offer(const v1::HandheldPacket& packet, std::span<const std::byte> body, Source source,
                   int64_t now_us, uint64_t wall_us);
  // Applies a state without sequence checks (USB pointers, whose reports carry none; a packet of
  // stated's own, far below kMaxDatagramBytes). False when the device is new and the table full
  // with no device to evict.
  bool set(const v1::HandheldPacket& packet, Source source, int64_t now_us, uint64_t wall_us);

  // Applies, per device, the newest pending packet with frame <= `frame`, and forgets the
  // pending packets that no frame >= `floor` can choose (see above). `floor` <= `frame`.
  void applyPending(uint64_t frame, uint64_t floor);
  // The newest latched frame (SnapshotLatch::newest(); 0: none, as after a new run's clear),
  // after each latch: the limit of frames ahead (see above) follows it, and pending packets
  // beyond the limit are forgotten.
  void setNewestLatched(uint64_t frame);
  uint64_t newestLatched() const { return newest_latched_; }

  // Appends a serialized v1::Snapshot to `out`: `frame`, `latched_wall_us`, every device with a
  // state in id order (stale as of `now_us`), and the primary device as snapshot.proto defines it
  // (the lowest-numbered non-stale device, else the lowest-numbered stale one, else 0). With
  // `wrap_field` > 0 the snapshot is written as that length-delimited field of an enclosing
  // message (1: QueryResponse.snapshot), so a query's response is built in one go. `extra` is
  // more of the snapshot's fields, serialized (Snapshot.predicted), written after the devices.
  void writeSnapshot(uint64_t frame, uint64_t latched_wall_us, int64_t now_us, std::string& out,
                     uint32_t wrap_field = 0, std::string_view extra = {}) const;

  struct Counts {
    uint32_t active = 0;  // devices seen within the stale timeout
    uint32_t stale = 0;   // devices seen before it
    size_t pending = 0;   // frame-locked packets kept (waiting, or the state of a latchable frame)
  };
  Counts counts(int64_t now_us) const;
  // Bytes of the pending packets' bodies (at most max_pending_total * kMaxDatagramBytes).
  size_t pendingBytes() const { return pending_bytes_; }
  // Devices evicted for new ones, since construction.
  uint64_t evicted() const { return evicted_; }
  // Pending packets dropped for `reason`, since construction.
  uint64_t pendingDropped(PendingDrop reason) const {
    return pending_dropped_[static_cast<size_t>(reason)];
  }

  // The device, or nullptr when never seen.
  const Device* find(uint32_t id) const;
  size_t size() const { return by_id_.size(); }
  const DeviceTableOptions& options() const { return options_; }
  bool isStale(const Device& device, int64_t now_us) const {
    return now_us - device.last_seen_us > options_.stale_after_us;
  }

 private:
  // The device, added when new (evicting the device seen longest ago when the table is full and
  // that one is stale); nullptr when the table is full and no device is stale.
  Device* findOrAdd(uint32_t id, int64_t now_us);
  void evict(Device& device);
  void unlinkSeen(Device& device);
  void linkSeenLast(Device& device);
  // Forgets pending[first, last) of `device`; counted under `why` unless it is kCount (packets
  // no frame can choose any more, not dropped).
  void erasePending(Device& device, std::deque<Device::Pending>::iterator first,
                    std::deque<Device::Pending>::iterator last, PendingDrop why);
  // The total cap (see above): drops down to seven eighths of max_pending_total.
  void shedPending(int64_t now_us);
  // Drops `count` pending packets of the devices `which` accepts, the furthest ahead first.
  template <class Which>
  void dropFurthestAhead(size_t count, Which which, PendingDrop why);
  // A DeviceState's encoded size: the device's encoded head plus stale, source and clock offset.
  static size_t entrySize(const Device& device, bool stale);
  void applyState(Device& device, std::string_view body, uint64_t sequence, uint64_t wall_us);
  // Writes the device's entry over its old one in the block when it keeps its size; else the
  // block is built anew at the next snapshot.
  void rewriteEntry(Device& device);
  // A packet from `source` arrived for `device` at `now_us` (accepted, applied or pending).
  void touch(Device& device, Source source, int64_t now_us);
  // Writes the device's whole snapshot entry (Snapshot field 3) as of `stale`.
  static void writeEntry(const Device& device, bool stale, wire::RawWriter& w);
  // Makes the snapshot block current as of `now_us`: checks staleness when due, rebuilds the
  // block when it is invalid.
  void refreshBlock(int64_t now_us) const;
  int64_t staleCheckAfter(int64_t oldest_fresh) const;
  void addPending(Device& device, const v1::HandheldPacket& packet, std::span<const std::byte> body,
                  int64_t now_us, uint64_t wall_us);

  DeviceTableOptions options_;
  std::unordered_map<uint32_t, std::unique_ptr<Device>> by_id_;
  std::vector<Device*> ordered_;  // ascending id, for snapshots
  size_t pending_total_ = 0;      // frame-locked packets waiting, over all devices
  size_t pending_bytes_ = 0;      // ... and their bodies' bytes
  // No pending packet is for a frame above this (the pending frames' maximum at the last purge,
  // raised by every packet since), so that a latch need not look when none can be too far ahead.
  uint64_t pending_frame_bound_ = 0;
  uint64_t newest_latched_ = 0;
  Device* seen_first_ = nullptr;  // the order of last_seen_us (Device::seen_before / seen_after)
  Device* seen_last_ = nullptr;
  uint64_t evicted_ = 0;
  std::array<uint64_t, kPendingDropCount> pending_dropped_{};
  std::vector<uint64_t> shed_frames_;  // reused by dropFurthestAhead
  // The snapshot block (see above): a cache that writeSnapshot brings up to date.
  mutable std::string block_;
  mutable bool block_valid_ = false;
  mutable int64_t stale_check_after_us_ = 0;  // no fresh device in the block is stale before
  mutable const Device* block_primary_ = nullptr;
};

}  // namespace metawall::state

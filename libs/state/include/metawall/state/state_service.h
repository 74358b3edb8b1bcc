// StateService: everything metawall-stated decides, without sockets (docs/ARCHITECTURE.md: logic
// lives in pure libraries, a daemon is a thin loop around them). The daemon hands it each datagram
// with its source and the time, each USB pointer update, and each query; it answers with a
// DropReason, or with the serialized QueryResponse to send.
//
// Packet path, in order (cheap checks first, so a flood costs as little as possible): size, the
// source's rate limit, framing and version (PacketOpener), device key and mac, sequence and time
// rules (DeviceTable; the time rules where there are device keys). Counters per reason are kept
// here and read by stats() and the daemon's metrics.
//
// Not thread-safe: the loop thread owns it.
#pragma once

#include <array>
#include <cstddef>
#include <cstdint>
#include <map>
#include <span>
#include <string>
#include <string_view>

#include "metawall/core/result.h"
#include "metawall/state/device_table.h"
#include "metawall/state/packet_codec.h"
#include "metawall/state/rate_limiter.h"
#include "metawall/state/snapshot_latch.h"
#include "metawall/v1/snapshot.pb.h"
#include "metawall/wall/gaze_motion.h"
#include "metawall/wall/geometry.h"

namespace metawall::state {

// How long nothing must have been latched before a frame too old starts a new run of frames
// (StateService::answer): dozens of frames of a running wall, and less than the new run takes to
// number its frames into the old run's newest 64 after a restart of its renderers.
inline constexpr int64_t kNewRunAfterIdleUs = 1'000'000;

// The largest answer a query stream carries (stated's limit on the messages it sends; renderers
// and QueryClient take up to 64 MiB): 15,751 devices of the largest packets (and the predicted gaze
// of 64).
inline constexpr size_t kDefaultMaxAnswerBytes = 16u << 20;

// Gaze prediction (wall file gaze_prediction; snapshot.proto Snapshot.predicted): each live gaze
// device's samples (its packets' send times and gazes, frame-locked ones never) feed a
// wall::GazeMotion, and every snapshot carries where it expects the gaze `lead` past the
// snapshot's moment: the device's newest packet, carried on by the packet's age, plus the lead.
struct GazePredictionOptions {
  bool enabled = false;
  wall::WallGeometry geometry;  // the wall's, for the angles (validateGeometry is ok)
  double lead_ms = 0;           // 0: frames_in_flight times the smoothed time between latches
  uint32_t frames_in_flight = 2;
};

struct StateServiceOptions {
  KeyTable keys;  // empty: unsigned packets are accepted
  RateLimit rate_limit;
  // devices.signed_times is set from `keys` (device_table.h's time rules hold where packets are
  // signed); its max_clock_skew_us is used as given.
  DeviceTableOptions devices;
  // An answer larger than this is replaced by an error (answer()); checkSnapshotFits says
  // whether one can be.
  size_t max_answer_bytes = kDefaultMaxAnswerBytes;
  GazePredictionOptions prediction;
};

// Whether a snapshot of `max_devices` devices always fits an answer of `max_answer_bytes`
// (maxSnapshotBytes); the error says how many devices do ("a snapshot of 20000 devices may take
// 21302401 bytes (1065 per device), over the query answer limit of 16777216 bytes: at most 15751
// devices fit").
core::Status checkSnapshotFits(size_t max_devices, size_t max_answer_bytes);

class StateService {
 public:
  explicit StateService(const StateServiceOptions& options);

  // One received datagram. `original_size` is its length on the wire (larger than data.size()
  // when the socket cut it). `source_key` from SourceRateLimiter::keyOf. Returns why it was
  // dropped, kNone when accepted. Allocates nothing per packet in the steady state.
  DropReason ingest(std::span<const std::byte> data, size_t original_size, uint64_t source_key,
                    int64_t now_us, uint64_t wall_us);

  // A USB pointer's report (libs/usb PointerUpdate): becomes the device's state with source
  // "usb", gaze as given (clamped to [0, 1]), the unturned axes X = (1, 0), Y = (0, 1),
  // Z = (0, 0), zoom 1; staleness as for handhelds.
  void pointerUpdate(uint32_t device_id, double gaze_x, double gaze_y, uint32_t buttons,
                     uint64_t time_us, int64_t now_us, uint64_t wall_us);

  // A serialized v1::QueryResponse. A latched snapshot's bytes are held by `latched` (so that
  // they can be sent without a copy); other answers' bytes stay valid until the next call.
  struct Answer {
    std::string_view bytes;
    LatchedBytes latched;
    bool latched_now = false;  // this request latched the frame: call retireLatch() soon
    bool new_run = false;      // ... as the first frame of a new run of frames (see below)
  };
  // Answers one request. snapshot_frame N: latched as snapshot_latch.h says; an error for N = 0,
  // a frame too old, or a frame too far ahead (counted: refusedTooOld(), refusedAhead()). Any
  // snapshot larger than max_answer_bytes is answered with an error instead, at once, so that
  // a renderer is told rather than left to time out (counted: refusedTooLarge(); the frame stays
  // latched, and every request for it gets the same error).
  // Latching never takes a pending frame-locked packet from a frame still to be latched
  // (device_table.h applyPending). peek_frame N: the snapshot latched for N if there is one,
  // else the current state (frame 0); it latches nothing and applies nothing, so a tool that
  // peeks leaves the renderers' view as it was. current: the state now, frame 0 (frame-locked
  // packets still pending are not applied: only latching applies them); stats: stats();
  // hello / proof: an error (the stream's handshake is the caller's: query_gate.h); nothing
  // set: an error.
  //
  // A new run of frames: when the master compositor and the renderers restart while stated runs
  // on, frames are numbered from 1 again, far below the newest latched frame. A frame too old
  // is then the first of a new run, not a renderer lagging behind the others, if nothing was
  // latched for kNewRunAfterIdleUs and for 4 of the last gaps between two latches (a slow wall's
  // frames come seconds apart): the old latches are forgotten and the frame is latched anew.
  // Otherwise it is refused; a wall that restarted faster recovers once that time has passed.
  // Frames of the new run that reach the old run's newest 64 before then (an old run of 64
  // frames or fewer, or a restart within a second) get the old run's latches: what the wall
  // showed at most 64 frames before the restart. A frame too far ahead never starts a new run:
  // a running wall never jumps, and one request must not be able to stall it.
  Answer answer(const v1::QueryRequest& request, int64_t now_us, uint64_t wall_us);
  // A new latch is written into one reused buffer, warm in the cache, and sent from there; the
  // 64 kept snapshots live in memory last written 64 latches ago, which a 72 KB write would wait
  // on (a p99 of 260-400 us instead of 155-210 us here). retireLatch() moves the newest latch
  // into memory of its own (a copy, the same bytes) and frees the buffer for the next one. Call
  // it once the reply is sent; a latch before that retires the previous one first.
  void retireLatch();

  v1::StatedStats stats(int64_t now_us) const;

  uint64_t received() const { return received_; }
  uint64_t accepted() const { return accepted_; }
  uint64_t dropped(DropReason reason) const { return dropped_[static_cast<size_t>(reason)]; }
  uint64_t latches() const { return latches_; }
  uint64_t newRuns() const { return new_runs_; }
  // Snapshot requests refused: for a frame too old / too far ahead (or above kMaxFrameNumber).
  uint64_t refusedTooOld() const { return refused_too_old_; }
  uint64_t refusedAhead() const { return refused_ahead_; }
  // Snapshots answered with an error for their size (see answer()).
  uint64_t refusedTooLarge() const { return refused_too_large_; }
  // USB pointer reports of a new device dropped because the device table was full.
  uint64_t pointersDropped() const { return pointers_dropped_; }
  size_t maxAnswerBytes() const { return max_answer_bytes_; }
  const DeviceTable& devices() const { return devices_; }
  const SnapshotLatch& latched() const { return latch_; }
  bool requiresSignatures() const { return opener_.requiresSignatures(); }

 private:
  std::string_view error(std::string_view message);
  Answer answerAnySize(const v1::QueryRequest& request, int64_t now_us, uint64_t wall_us);
  Answer latchedAnswer(uint64_t frame, int64_t now_us, uint64_t wall_us);
  bool startsNewRun(int64_t now_us) const;
  // Gaze prediction: a live packet's gaze into its device's motion, and the serialized
  // Snapshot.predicted entries as of `wall_us` (empty when prediction is off).
  void observeGaze(const v1::HandheldPacket& packet, uint64_t wall_us);
  std::string_view predictions(uint64_t wall_us);

  PacketOpener opener_;
  SourceRateLimiter limiter_;
  DeviceTable devices_;
  SnapshotLatch latch_;
  std::shared_ptr<std::string> hot_;  // the newest latch's buffer (see retireLatch)
  uint64_t hot_frame_ = 0;            // the frame latched in hot_, not retired yet; 0: none
  v1::HandheldPacket packet_;         // reused for every datagram
  v1::HandheldPacket pointer_packet_;
  uint64_t pointer_sequence_ = 0;
  std::string response_;  // the last non-latched answer
  uint64_t received_ = 0;
  uint64_t accepted_ = 0;
  uint64_t latches_ = 0;
  uint64_t new_runs_ = 0;
  uint64_t refused_too_old_ = 0;
  uint64_t refused_ahead_ = 0;
  uint64_t refused_too_large_ = 0;
  uint64_t pointers_dropped_ = 0;
  size_t max_answer_bytes_;
  uint64_t instance_;              // StatedStats.instance: random per StateService
  int64_t last_latch_us_ = 0;      // when the newest latch was made
  int64_t last_latch_gap_us_ = 0;  // between it and the one before
  std::array<uint64_t, kDropReasonCount> dropped_{};
  GazePredictionOptions prediction_;
  struct Motion {
    wall::GazeMotion motion;
    uint64_t arrival_wall_us = 0;  // when its newest sample arrived
  };
  std::map<uint32_t, Motion> motions_;  // live gaze devices by id
  double latch_gap_smoothed_us_ = 0;    // the time between latches, smoothed
  int64_t stale_after_us_ = 0;
  size_t max_devices_ = 0;
  v1::Snapshot predicted_;       // reused: only its `predicted` entries are set
  std::string predicted_bytes_;  // ... serialized
};

}  // namespace metawall::state

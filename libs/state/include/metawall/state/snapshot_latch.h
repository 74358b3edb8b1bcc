// Snapshot latching (docs/ARCHITECTURE.md data flow step 3): the first request for frame N latches
// the state of that moment; every later request for N gets the same bytes, so every renderer draws
// the same gaze and view. The last kKeptSnapshots frames are kept; a request for a frame that far
// behind the newest latched one is refused (its snapshot is gone, and latching it anew would give
// two renderers different states for one frame).
//
// A request for a frame more than kLatchAhead frames ahead of the newest latched one is refused
// too (tooFarAhead): latching it would make every frame the wall has not reached yet too old, and
// the wall would stall until its frames count as a new run. Frame numbers of a running wall move
// one at a time; the master grants at most frames_in_flight (<= 16) frames ahead of what its
// renderers have asked for, and a master that restarts numbers its first grant after the
// largest last_frame its peers report (stream.proto Hello.last_frame), which is at most that far
// ahead of the newest latched frame; so 64 frames is generous. A first request when nothing is
// latched (stated started while the wall ran, or a new run) may be for any frame up to
// kMaxFrameNumber. No frame above kMaxFrameNumber is ever latched.
#pragma once

#include <cstddef>
#include <cstdint>
#include <map>
#include <memory>
#include <string>

namespace metawall::state {

inline constexpr size_t kKeptSnapshots = 64;
inline constexpr uint64_t kLatchAhead = 64;
// The largest frame number of the wall (stream.proto Hello.last_frame; libs/pixels
// kMaxFrameNumber, which libs/state does not link).
inline constexpr uint64_t kMaxFrameNumber = uint64_t{1} << 53;

// Latched bytes are shared: a connection sending them holds them (without a copy) even after the
// latch forgot them.
using LatchedBytes = std::shared_ptr<const std::string>;

class SnapshotLatch {
 public:
  // The bytes latched for `frame`, or nullptr when it was not latched (or has been forgotten).
  LatchedBytes find(uint64_t frame) const;
  // True when `frame` is at least kKeptSnapshots frames behind the newest latched frame.
  bool tooOld(uint64_t frame) const;
  // True when `frame` is above kMaxFrameNumber, or more than kLatchAhead frames ahead of the
  // newest latched frame while one is latched.
  bool tooFarAhead(uint64_t frame) const;
  // The oldest frame that is not tooOld once `frame` is latched too (>= 1).
  uint64_t floorAfter(uint64_t frame) const;
  // Keeps `bytes` as frame's snapshot and forgets the oldest beyond kKeptSnapshots and every
  // frame that became tooOld. Precondition:
  // find(frame) == nullptr and !tooOld(frame).
  LatchedBytes store(uint64_t frame, std::string bytes);
  LatchedBytes store(uint64_t frame, LatchedBytes bytes);
  // Swaps a latched frame's bytes for an identical copy (nothing when the frame is gone); holders
  // of the old bytes keep them.
  void replace(uint64_t frame, LatchedBytes bytes);
  // Forgets every latched frame (holders keep their bytes).
  void clear() { latched_.clear(); }

  size_t size() const { return latched_.size(); }
  // Newest latched frame, 0 when none.
  uint64_t newest() const { return latched_.empty() ? 0 : latched_.rbegin()->first; }

 private:
  std::map<uint64_t, LatchedBytes> latched_;
};

}  // namespace metawall::state

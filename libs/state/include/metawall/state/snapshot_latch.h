// Snapshot latching (docs/ARCHITECTURE.md data flow step 3): the first request for frame N latches
// the state of that moment; every later request for N gets the same bytes, so every renderer draws
// the same gaze and view. The last kKeptSnapshots frames are kept; a request for a frame that far
// behind the newest latched one is refused (its snapshot is gone, and latching it anew would give
// two renderers different states for one frame).
#pragma once

#include <cstddef>
#include <cstdint>
#include <map>
#include <memory>
#include <string>

namespace metawall::state {

inline constexpr size_t kKeptSnapshots = 64;

// Latched bytes are shared: a connection sending them holds them (without a copy) even after the
// latch forgot them.
using LatchedBytes = std::shared_ptr<const std::string>;

class SnapshotLatch {
 public:
  // The bytes latched for `frame`, or nullptr when it was not latched (or has been forgotten).
  LatchedBytes find(uint64_t frame) const;
  // True when `frame` is at least kKeptSnapshots frames behind the newest latched frame.
  bool tooOld(uint64_t frame) const;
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

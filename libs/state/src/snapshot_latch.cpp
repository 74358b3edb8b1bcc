#include "metawall/state/snapshot_latch.h"

#include <algorithm>

namespace metawall::state {

LatchedBytes SnapshotLatch::find(uint64_t frame) const {
  const auto it = latched_.find(frame);
  return it == latched_.end() ? nullptr : it->second;
}

bool SnapshotLatch::tooOld(uint64_t frame) const {
  const uint64_t latest = newest();
  return latest >= kKeptSnapshots && frame <= latest - kKeptSnapshots;
}

bool SnapshotLatch::tooFarAhead(uint64_t frame) const {
  if (frame > kMaxFrameNumber) return true;
  const uint64_t latest = newest();
  return latest != 0 && frame > latest + kLatchAhead;
}

uint64_t SnapshotLatch::floorAfter(uint64_t frame) const {
  const uint64_t latest = std::max(newest(), frame);
  return latest >= kKeptSnapshots ? latest - kKeptSnapshots + 1 : 1;
}

LatchedBytes SnapshotLatch::store(uint64_t frame, std::string bytes) {
  return store(frame, std::make_shared<const std::string>(std::move(bytes)));
}

void SnapshotLatch::replace(uint64_t frame, LatchedBytes bytes) {
  if (auto it = latched_.find(frame); it != latched_.end()) it->second = std::move(bytes);
}

LatchedBytes SnapshotLatch::store(uint64_t frame, LatchedBytes bytes) {
  const auto it = latched_.insert_or_assign(frame, std::move(bytes)).first;
  // Forget what is too old now (a jump ahead makes every older frame too old at once). With the
  // preconditions the frame lies within the newest kKeptSnapshots frames, so what is erased here
  // is always an older one and `it` stays valid.
  while (latched_.size() > kKeptSnapshots || tooOld(latched_.begin()->first)) {
    latched_.erase(latched_.begin());
  }
  return it->second;
}

}  // namespace metawall::state

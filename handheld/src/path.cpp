#include "metawall/handheld/path.h"

#include <algorithm>
#include <cassert>

#include "metawall/handheld/orbit.h"

namespace metawall::handheld {

namespace {

int orbitFrameOf(uint64_t i) {
  return static_cast<int>(i % kOrbitFrames);
}

}  // namespace

PathStep orbitStep(uint64_t tick, uint64_t frames, bool frame_locked, uint64_t stride) {
  const uint64_t k = std::max<uint64_t>(stride, 1);
  if (frame_locked) {
    const uint64_t count = frames > 0 ? frames : kOrbitFrames;
    const uint64_t i = std::min(tick, count - 1);
    return PathStep{orbitState(orbitFrameOf(i * k)), i + 1, tick >= count - 1};
  }
  if (frames == 0) return PathStep{orbitState(orbitFrameOf(tick * k)), 0, false};
  const uint64_t i = std::min(tick, frames - 1);
  return PathStep{orbitState(orbitFrameOf(i * k)), 0, tick >= frames - 1};
}

PathStep scriptStep(const std::vector<ScriptRow>& rows, uint64_t tick, double elapsed_s,
                    uint64_t frames, bool frame_locked) {
  assert(!rows.empty());
  const size_t count = frames > 0 ? std::min<uint64_t>(frames, rows.size()) : rows.size();
  if (frame_locked) {
    const size_t i = static_cast<size_t>(std::min<uint64_t>(tick, count - 1));
    return PathStep{rows[i].state, i + 1, tick >= count - 1};
  }
  // The newest row whose time has come: rows are sorted by t_s (parseScript checks it).
  const auto end = rows.begin() + static_cast<std::ptrdiff_t>(count);
  auto it = std::upper_bound(rows.begin(), end, elapsed_s,
                             [](double t, const ScriptRow& row) { return t < row.t_s; });
  const size_t i = it == rows.begin() ? 0 : static_cast<size_t>(it - rows.begin()) - 1;
  return PathStep{rows[i].state, 0, i == count - 1 && elapsed_s >= rows[i].t_s};
}

namespace {
size_t playedRows(const std::vector<ScriptRow>& rows, uint64_t frames) {
  return frames > 0 ? std::min<uint64_t>(frames, rows.size()) : rows.size();
}
}  // namespace

PathStep realtimeStep(const std::vector<ScriptRow>& rows, uint64_t tick, uint64_t frames) {
  assert(!rows.empty());
  const size_t count = playedRows(rows, frames);
  const size_t i = static_cast<size_t>(std::min<uint64_t>(tick, count - 1));
  return PathStep{rows[i].state, 0, tick >= count - 1};
}

std::optional<double> realtimeDue(const std::vector<ScriptRow>& rows, uint64_t tick,
                                  uint64_t frames) {
  if (tick >= playedRows(rows, frames)) return std::nullopt;
  return rows[static_cast<size_t>(tick)].t_s;
}

}  // namespace metawall::handheld

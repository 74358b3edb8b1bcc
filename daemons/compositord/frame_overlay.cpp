#include "frame_overlay.h"

#include <algorithm>
#include <climits>
#include <cstdint>
#include <tuple>

namespace metawall::compositord {

std::vector<pixels::OverlayViewport> overlayViewports(const FrameStats& stats, int viewport_width,
                                                      int viewport_height) {
  // x + width stays an int.
  const auto clamp = [](int64_t v) {
    constexpr int64_t kLimit = INT_MAX / 4;
    return static_cast<int>(std::clamp(v, -kLimit, kLimit));
  };
  std::vector<pixels::OverlayViewport> out;
  for (const auto& r : stats.renderers) {
    const int64_t scale = r.scale;
    pixels::OverlayViewport v;
    v.level = r.level;
    v.rect = {clamp(r.viewport_x), clamp(r.viewport_y), clamp(scale * viewport_width),
              clamp(scale * viewport_height)};
    out.push_back(v);
  }
  const auto key = [](const pixels::OverlayViewport& v) {
    return std::tuple(v.level, v.rect.y, v.rect.x, v.rect.height, v.rect.width);
  };
  std::sort(out.begin(), out.end(), [&](const auto& a, const auto& b) { return key(a) < key(b); });
  out.erase(std::unique(out.begin(), out.end(),
                        [&](const auto& a, const auto& b) { return key(a) == key(b); }),
            out.end());
  return out;
}

}  // namespace metawall::compositord

#include "metawall/wall/pyramid.h"

#include <algorithm>
#include <cassert>
#include <cmath>
#include <cstdint>
#include <limits>
#include <string>

#include <fmt/format.h>

namespace metawall::wall {

namespace {

// Smallest s with s·tile >= extent: ceil(extent / tile) for positive sizes.
int scaleCovering(int extent, int tile) {
  return (extent + tile - 1) / tile;
}

// Gaze in [0, 1] with NaN as the centre, so that any double from the network gives a layout.
double sanitizeGaze(double gaze) {
  if (std::isnan(gaze)) return 0.5;
  return std::clamp(gaze, 0.0, 1.0);
}

// Origin of a viewport of `size` pixels along a wall of `extent` pixels, for gaze pixel `g`.
int placeAlong(int g, int size, int extent) {
  if (size > extent) return -((size - extent) / 2);  // centred on the wall
  return std::clamp(g - size / 2, 0, extent - size);
}

}  // namespace

std::vector<int> defaultScales(const WallGeometry& geometry) {
  const int last = std::max(scaleCovering(geometry.widthPx(), geometry.tile_width_px),
                            scaleCovering(geometry.heightPx(), geometry.tile_height_px));
  std::vector<int> scales(static_cast<size_t>(std::max(last, 1)));
  for (size_t i = 0; i < scales.size(); ++i) scales[i] = static_cast<int>(i) + 1;
  return scales;
}

core::Status validateScales(const WallGeometry& geometry, std::span<const int> scales) {
  auto bad = [](std::string what) { return core::Status(core::Error(std::move(what))); };
  if (scales.empty()) return bad("the pyramid needs at least one level");
  constexpr int64_t kMaxPx = std::numeric_limits<int>::max() / 2;
  for (size_t k = 0; k < scales.size(); ++k) {
    const int s = scales[k];
    if (s < 1) return bad(fmt::format("level {}: scale must be >= 1, got {}", k, s));
    if (k > 0 && s <= scales[k - 1])
      return bad(fmt::format("level {}: scale {} must be greater than the scale of level {} ({})",
                             k, s, k - 1, scales[k - 1]));
    if (int64_t{s} * geometry.tile_width_px > kMaxPx ||
        int64_t{s} * geometry.tile_height_px > kMaxPx)
      return bad(
          fmt::format("level {}: scale {} makes a viewport larger than {} pixels", k, s, kMaxPx));
  }
  const int last = scales.back();
  if (int64_t{last} * geometry.tile_width_px < geometry.widthPx() ||
      int64_t{last} * geometry.tile_height_px < geometry.heightPx())
    return bad(fmt::format(
        "level {}: the last level must cover the wall ({} x {} pixels), but scale {} covers only "
        "{} x {}; use a scale of at least {}",
        scales.size() - 1, geometry.widthPx(), geometry.heightPx(), last,
        int64_t{last} * geometry.tile_width_px, int64_t{last} * geometry.tile_height_px,
        defaultScales(geometry).back()));
  return {};
}

std::vector<Viewport> layoutPyramid(const WallGeometry& geometry, std::span<const int> scales,
                                    double gaze_x, double gaze_y) {
  assert(validateScales(geometry, scales).ok());
  const int width = geometry.widthPx();
  const int height = geometry.heightPx();
  // round(gaze·W) is in [0, W] after the clamp, so it fits an int.
  const int gx = static_cast<int>(std::lround(sanitizeGaze(gaze_x) * width));
  const int gy = static_cast<int>(std::lround(sanitizeGaze(gaze_y) * height));

  std::vector<Viewport> viewports;
  viewports.reserve(scales.size());
  for (size_t k = 0; k < scales.size(); ++k) {
    const int s = scales[k];
    const int vw = s * geometry.tile_width_px;
    const int vh = s * geometry.tile_height_px;
    viewports.push_back(Viewport{
        .level = static_cast<int>(k),
        .scale = s,
        .rect = {placeAlong(gx, vw, width), placeAlong(gy, vh, height), vw, vh},
    });
  }
  return viewports;
}

}  // namespace metawall::wall

#include "metawall/pixels/overlay.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdint>
#include <vector>

namespace metawall::pixels {
namespace {

// Fills the part of wall rectangle `r` that lies on the tile.
void fill(TileBuffer& tile, const wall::Rect& tile_rect, const wall::Rect& r, uint32_t rgba) {
  const wall::Rect on = wall::intersect(r, tile_rect);
  if (on.empty()) return;
  for (int y = on.y; y < on.bottom(); ++y) {
    uint32_t* row = tile.rgbaRow(y - tile_rect.y);
    std::fill(row + (on.x - tile_rect.x), row + (on.right() - tile_rect.x), rgba);
  }
}

// The band of `line` pixels inside the edge of `r` (all of `r` when it is thinner than that).
void outline(TileBuffer& tile, const wall::Rect& tile_rect, const wall::Rect& r, int line,
             uint32_t rgba) {
  if (r.empty()) return;
  const int tx = std::min(line, r.width), ty = std::min(line, r.height);
  fill(tile, tile_rect, {r.x, r.y, r.width, ty}, rgba);              // top
  fill(tile, tile_rect, {r.x, r.bottom() - ty, r.width, ty}, rgba);  // bottom
  fill(tile, tile_rect, {r.x, r.y, tx, r.height}, rgba);             // left
  fill(tile, tile_rect, {r.right() - tx, r.y, tx, r.height}, rgba);  // right
}

// A "+" centred on pixel (cx, cy): arms of `arm` pixels, 2·half + 1 thick.
void cross(TileBuffer& tile, const wall::Rect& tile_rect, int cx, int cy, int arm, int half,
           uint32_t rgba) {
  fill(tile, tile_rect, {cx - arm, cy - half, 2 * arm + 1, 2 * half + 1}, rgba);
  fill(tile, tile_rect, {cx - half, cy - arm, 2 * half + 1, 2 * arm + 1}, rgba);
}

}  // namespace

uint32_t overlayLevelRgba(uint32_t level) {
  static constexpr std::array<uint32_t, 5> kColours = {packRgba(0, 255, 0), packRgba(255, 255, 0),
                                                       packRgba(0, 255, 255), packRgba(255, 128, 0),
                                                       packRgba(64, 128, 255)};
  return kColours[level % kColours.size()];
}

void drawOverlay(const FrameOverlay& overlay, const wall::Rect& plane, const wall::Rect& tile_rect,
                 TileBuffer& tile, const OverlayStyle& style) {
  if (tile.width() != tile_rect.width || tile.height() != tile_rect.height) return;
  const int line = std::max(1, style.line_px);
  // Coarsest first: a finer level's outline lies on top where two meet (the last level's edge is
  // the wall's).
  uint32_t max_level = 0;
  for (const auto& v : overlay.viewports) max_level = std::max(max_level, v.level);
  for (uint32_t level = max_level + 1; level-- > 0;) {
    for (const auto& v : overlay.viewports) {
      if (v.level != level) continue;
      outline(tile, tile_rect, wall::intersect(v.rect, plane), line, overlayLevelRgba(level));
    }
  }
  if (const OverlayImage* im = overlay.image;
      im != nullptr && im->width > 0 && im->height > 0 &&
      im->rgba.size() == static_cast<size_t>(im->width) * static_cast<size_t>(im->height)) {
    const wall::Rect shown = wall::intersect(
        wall::intersect({im->x_px, im->y_px, im->width, im->height}, plane), tile_rect);
    for (int y = shown.y; y < shown.y + shown.height; ++y) {
      const uint32_t* from = im->rgba.data() +
                             static_cast<size_t>(y - im->y_px) * static_cast<size_t>(im->width) +
                             static_cast<size_t>(shown.x - im->x_px);
      std::copy(from, from + shown.width, tile.rgbaRow(y - tile_rect.y) + (shown.x - tile_rect.x));
    }
  }
  const auto mark = [&](double x, double y) {
    if (!std::isfinite(x) || !std::isfinite(y)) return;
    // Far outside the plane there is nothing to mark (and the pixel would not fit an int).
    const double limit = 1e7;
    if (std::abs(x) > limit || std::abs(y) > limit) return;
    const int cx = static_cast<int>(std::floor(x));
    const int cy = static_cast<int>(std::floor(y));
    if (!plane.contains({cx, cy, 1, 1})) return;
    const int arm = std::max(0, style.marker_arm_px), half = std::max(0, style.marker_half_px);
    const int rim = std::max(0, style.marker_outline_px);
    if (rim > 0) cross(tile, tile_rect, cx, cy, arm + rim, half + rim, kOverlayOutlineRgba);
    cross(tile, tile_rect, cx, cy, arm, half, kOverlayGazeRgba);
  };
  if (overlay.has_gaze) mark(overlay.gaze_x_px, overlay.gaze_y_px);
  for (const auto& g : overlay.more_gazes) mark(g[0], g[1]);
}

}  // namespace metawall::pixels

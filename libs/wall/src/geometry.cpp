#include "metawall/wall/geometry.h"

#include <algorithm>
#include <cassert>
#include <cmath>
#include <cstdint>
#include <limits>
#include <string>

#include <fmt/format.h>

namespace metawall::wall {

bool Rect::contains(const Rect& other) const {
  if (other.empty()) return true;
  if (empty()) return false;
  return other.x >= x && other.y >= y && other.right() <= right() && other.bottom() <= bottom();
}

Rect intersect(const Rect& a, const Rect& b) {
  if (a.empty() || b.empty()) return {};
  const int x0 = std::max(a.x, b.x);
  const int y0 = std::max(a.y, b.y);
  const int x1 = std::min(a.right(), b.right());
  const int y1 = std::min(a.bottom(), b.bottom());
  if (x1 <= x0 || y1 <= y0) return {};
  return {x0, y0, x1 - x0, y1 - y0};
}

int WallGeometry::widthPx() const {
  return columns * tile_width_px + (columns - 1) * bezel_x_px;
}

int WallGeometry::heightPx() const {
  return rows * tile_height_px + (rows - 1) * bezel_y_px;
}

Rect WallGeometry::tileRect(int col, int row) const {
  assert(col >= 0 && col < columns && row >= 0 && row < rows);
  return {col * (tile_width_px + bezel_x_px), row * (tile_height_px + bezel_y_px), tile_width_px,
          tile_height_px};
}

double WallGeometry::pixelPitchXm() const {
  return width_m / widthPx();
}

double WallGeometry::pixelPitchYm() const {
  return height_m / heightPx();
}

namespace {

bool positiveFinite(double v) {
  return std::isfinite(v) && v > 0;
}

// Pixel extent n·tile + (n − 1)·bezel, computed wide so that an absurd wall file cannot overflow.
int64_t extentPx(int64_t n, int64_t tile, int64_t bezel) {
  return n * tile + (n - 1) * bezel;
}

}  // namespace

core::Status validateGeometry(const WallGeometry& g) {
  auto bad = [](std::string what) { return core::Status(core::Error(std::move(what))); };
  if (g.columns < 1) return bad(fmt::format("columns must be >= 1, got {}", g.columns));
  if (g.rows < 1) return bad(fmt::format("rows must be >= 1, got {}", g.rows));
  if (g.tile_width_px < 1)
    return bad(fmt::format("tile_width_px must be > 0, got {}", g.tile_width_px));
  if (g.tile_height_px < 1)
    return bad(fmt::format("tile_height_px must be > 0, got {}", g.tile_height_px));
  if (g.bezel_x_px < 0) return bad(fmt::format("bezel_x_px must be >= 0, got {}", g.bezel_x_px));
  if (g.bezel_y_px < 0) return bad(fmt::format("bezel_y_px must be >= 0, got {}", g.bezel_y_px));
  // The pyramid's largest viewport can be about twice the plane (a scale just above the wall's
  // size in tiles), so keep the plane well inside int.
  constexpr int64_t kMaxPx = std::numeric_limits<int>::max() / 4;
  const int64_t w = extentPx(g.columns, g.tile_width_px, g.bezel_x_px);
  const int64_t h = extentPx(g.rows, g.tile_height_px, g.bezel_y_px);
  if (w > kMaxPx || h > kMaxPx)
    return bad(
        fmt::format("the wall's pixel plane ({} x {}) is larger than {} pixels", w, h, kMaxPx));
  if (!positiveFinite(g.width_m))
    return bad(fmt::format("width_m must be a positive number of metres, got {}", g.width_m));
  if (!positiveFinite(g.height_m))
    return bad(fmt::format("height_m must be a positive number of metres, got {}", g.height_m));
  if (!positiveFinite(g.viewer_distance_m))
    return bad(fmt::format("viewer_distance_m must be a positive number of metres, got {}",
                           g.viewer_distance_m));
  return {};
}

}  // namespace metawall::wall

#include "metawall/scanout/wall_canvas.h"

#include <algorithm>
#include <cassert>
#include <cstring>

#include <fmt/format.h>

namespace metawall::scanout {

wall::Rect boundingRect(const wall::WallGeometry& geometry, std::span<const TileCoord> tiles) {
  if (tiles.empty()) return {};
  wall::Rect box = geometry.tileRect(tiles[0].column, tiles[0].row);
  for (const TileCoord& t : tiles.subspan(1)) {
    const wall::Rect r = geometry.tileRect(t.column, t.row);
    const int right = std::max(box.right(), r.right());
    const int bottom = std::max(box.bottom(), r.bottom());
    box.x = std::min(box.x, r.x);
    box.y = std::min(box.y, r.y);
    box.width = right - box.x;
    box.height = bottom - box.y;
  }
  return box;
}

WallCanvas::WallCanvas(const wall::WallGeometry& geometry, wall::Rect region, uint32_t bezel_rgba)
    : geometry_(geometry), region_(region), bezel_rgba_(bezel_rgba) {
  assert(!region.empty());
  pixels_.assign(static_cast<size_t>(region.width) * static_cast<size_t>(region.height),
                 bezel_rgba_);
}

void WallCanvas::clear() {
  std::fill(pixels_.begin(), pixels_.end(), bezel_rgba_);
}

core::Status WallCanvas::check(int column, int row, int width, int height) const {
  if (column < 0 || column >= geometry_.columns || row < 0 || row >= geometry_.rows) {
    return core::Error(fmt::format("tile c{}_r{} is outside the wall's {}x{} tiles", column, row,
                                   geometry_.columns, geometry_.rows));
  }
  if (width != geometry_.tile_width_px || height != geometry_.tile_height_px) {
    return core::Error(fmt::format("tile c{}_r{} is {}x{}, the wall's tiles are {}x{}", column, row,
                                   width, height, geometry_.tile_width_px,
                                   geometry_.tile_height_px));
  }
  return {};
}

core::Status WallCanvas::place(int column, int row, const pixels::TileBuffer& tile) {
  const auto bytes = tile.rgbaBytes();
  return place(column, row, tile.width(), tile.height(),
               {reinterpret_cast<const uint8_t*>(bytes.data()), bytes.size()},
               static_cast<size_t>(tile.width()) * 4);
}

core::Status WallCanvas::place(int column, int row, int width, int height,
                               std::span<const uint8_t> rgba, size_t stride) {
  if (core::Status ok = check(column, row, width, height); !ok) return ok;
  if (stride < static_cast<size_t>(width) * 4 ||
      rgba.size() < stride * static_cast<size_t>(height - 1) + static_cast<size_t>(width) * 4) {
    return core::Error(fmt::format("tile c{}_r{}: pixel buffer of {} bytes is too small", column,
                                   row, rgba.size()));
  }
  const wall::Rect tile_rect = geometry_.tileRect(column, row);
  const wall::Rect visible = wall::intersect(tile_rect, region_);
  if (visible.empty()) return {};
  const size_t row_bytes = static_cast<size_t>(visible.width) * 4;
  for (int y = visible.y; y < visible.bottom(); ++y) {
    const uint8_t* src = rgba.data() + static_cast<size_t>(y - tile_rect.y) * stride +
                         static_cast<size_t>(visible.x - tile_rect.x) * 4;
    uint32_t* dst = pixels_.data() +
                    static_cast<size_t>(y - region_.y) * static_cast<size_t>(region_.width) +
                    static_cast<size_t>(visible.x - region_.x);
    std::memcpy(dst, src, row_bytes);
  }
  return {};
}

}  // namespace metawall::scanout

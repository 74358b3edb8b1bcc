// WallCanvas: an RGBA8 picture of a rectangle of the wall plane, into which display tiles are
// copied at their place; the pixels between tiles (bezels, docs/ARCHITECTURE.md "Vocabulary") show
// a bezel colour. The stitched sinks (PNG, movie, window) draw into one.
#pragma once

#include <cstddef>
#include <cstdint>
#include <span>
#include <vector>

#include "metawall/core/result.h"
#include "metawall/pixels/image.h"
#include "metawall/wall/geometry.h"

namespace metawall::scanout {

// The colour value (memory bytes R, G, B, 255) of a 0xRRGGBB number, e.g. 0x202020.
constexpr uint32_t opaqueFromRgb(uint32_t rgb) {
  return pixels::packRgba(static_cast<uint8_t>(rgb >> 16), static_cast<uint8_t>(rgb >> 8),
                          static_cast<uint8_t>(rgb));
}

// A tile of the wall's grid: column and row, (0, 0) top-left.
struct TileCoord {
  int column = 0, row = 0;
  bool operator==(const TileCoord&) const = default;
};

// The smallest rectangle of the wall plane that holds every given tile (and so the bezels
// between them); an empty Rect for no tiles. Precondition: each (column, row) lies in the grid.
wall::Rect boundingRect(const wall::WallGeometry& geometry, std::span<const TileCoord> tiles);

// Owns region.width × region.height pixels (memory bytes R, G, B, A, row-major, no row padding),
// which show wall pixels region.x… and region.y…. Not thread-safe; a plain value.
class WallCanvas {
 public:
  // Preconditions: wall::validateGeometry(geometry) is ok; region is not empty. The canvas starts
  // filled with `bezel_rgba` (see opaqueFromRgb).
  WallCanvas(const wall::WallGeometry& geometry, wall::Rect region, uint32_t bezel_rgba);

  const wall::WallGeometry& geometry() const { return geometry_; }
  wall::Rect region() const { return region_; }
  int width() const { return region_.width; }
  int height() const { return region_.height; }

  // Fills every pixel with the bezel colour.
  void clear();

  // Copies a tile into the place of tile (column, row), clipped to the region. Errors, with
  // nothing copied: (column, row) outside the wall's grid, or a tile whose size is not the wall's
  // tile size ("tile c1_r0 is 64×48, the wall's tiles are 64×40").
  core::Status place(int column, int row, const pixels::TileBuffer& tile);
  // The same for `width × height` RGBA8 pixels, rows `stride` bytes apart (e.g. a decoded PNG).
  core::Status place(int column, int row, int width, int height, std::span<const uint8_t> rgba,
                     size_t stride);

  // The pixels: width()·height() values, row-major.
  std::span<const uint32_t> pixels() const { return pixels_; }
  // The same as bytes R, G, B, A; rows strideBytes() = 4·width() apart.
  std::span<const uint8_t> bytes() const {
    return {reinterpret_cast<const uint8_t*>(pixels_.data()), pixels_.size() * 4};
  }
  size_t strideBytes() const { return static_cast<size_t>(region_.width) * 4; }
  uint32_t pixelAt(int x, int y) const {
    return pixels_[static_cast<size_t>(y) * static_cast<size_t>(region_.width) +
                   static_cast<size_t>(x)];
  }

 private:
  core::Status check(int column, int row, int width, int height) const;

  wall::WallGeometry geometry_;
  wall::Rect region_;
  uint32_t bezel_rgba_;
  std::vector<uint32_t> pixels_;
};

}  // namespace metawall::scanout

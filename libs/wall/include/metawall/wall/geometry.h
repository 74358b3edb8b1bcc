// The wall as one virtual pixel plane: tiles, bezels, physical size and the viewer's distance.
// All rectangles are in wall pixels, origin at the top-left of the plane, y pointing down.
#pragma once

#include "metawall/core/result.h"

namespace metawall::wall {

// A half-open pixel rectangle [x, x + width) × [y, y + height). Empty when width or height <= 0.
struct Rect {
  int x = 0, y = 0, width = 0, height = 0;  // wall pixels, origin top-left, y down

  // One past the last column / row: x + width, y + height.
  int right() const { return x + width; }
  int bottom() const { return y + height; }
  // True when the rectangle covers no pixel (width <= 0 or height <= 0).
  bool empty() const { return width <= 0 || height <= 0; }
  // True when every pixel of `other` lies in this rectangle. As sets: an empty `other` is contained
  // in every rectangle, and an empty rectangle contains only empty ones.
  bool contains(const Rect& other) const;

  bool operator==(const Rect&) const = default;
};

// The pixels common to `a` and `b`; the empty Rect{} when they share none (disjoint, touching
// only at an edge, or either one empty).
Rect intersect(const Rect& a, const Rect& b);

// A wall of `columns × rows` tiles of `tile_width_px × tile_height_px` pixels. Between adjacent
// columns (rows) lie `bezel_x_px` (`bezel_y_px`) pixels that are rendered, so that lines stay
// straight across a bezel, but shown on no tile. The physical size covers the whole plane including
// bezels; the viewer's eye lies on the normal through the plane's centre.
//
// Preconditions of the methods below (see validateGeometry): columns, rows, tile sizes >= 1,
// bezels >= 0, the plane's pixel size fits an int; physical sizes and distance > 0 and finite.
struct WallGeometry {
  int columns = 1, rows = 1;  // tiles
  int tile_width_px = 0, tile_height_px = 0;
  int bezel_x_px = 0, bezel_y_px = 0;  // hidden pixels between adjacent columns / rows
  double width_m = 0, height_m = 0;  // physical size of the whole pixel plane incl. bezels, metres
  double viewer_distance_m = 0;      // eye to wall plane, eye on the normal through its centre

  // Width of the plane in pixels: columns·tile_width_px + (columns − 1)·bezel_x_px.
  int widthPx() const;
  // Height of the plane in pixels: rows·tile_height_px + (rows − 1)·bezel_y_px.
  int heightPx() const;
  // Where tile (col, row) lies on the plane; col in [0, columns), row in [0, rows), (0, 0) is the
  // top-left tile. Its size is tile_width_px × tile_height_px.
  Rect tileRect(int col, int row) const;
  // The whole plane: {0, 0, widthPx(), heightPx()}.
  Rect planeRect() const { return {0, 0, widthPx(), heightPx()}; }
  // Physical size of one pixel in metres: width_m / widthPx(), height_m / heightPx().
  double pixelPitchXm() const;
  double pixelPitchYm() const;
};

// Ok when `geometry` meets the preconditions above; otherwise an Error naming the first bad field,
// e.g. "tile_width_px must be > 0, got 0". For geometry read from a wall file: check it before
// handing it to any other function of this library.
core::Status validateGeometry(const WallGeometry& geometry);

}  // namespace metawall::wall

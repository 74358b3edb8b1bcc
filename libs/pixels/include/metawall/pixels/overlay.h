// The overlay: where the viewer looks and what each level of the foveated pyramid covers, drawn
// over a composited tile (docs/ARCHITECTURE.md "Data flow" steps 4 and 7), as the paper's figures
// show a frame: a marker at the gaze and the outline of each level's viewport on the wall, each
// level in its own colour. The compositor draws it into its tiles after compositing and before
// scan-out, so every output (window, files, movie, thumbnail) shows the same picture.
//
// Pure: plain values in, pixels of one tile out; no allocation. Thread-safe on distinct tiles.
#pragma once

#include <array>
#include <cstdint>
#include <span>

#include "metawall/pixels/image.h"
#include "metawall/wall/geometry.h"

namespace metawall::pixels {

// One level's viewport on the wall plane, in wall pixels (it may reach past the plane: the
// outermost level's origin is often negative).
struct OverlayViewport {
  uint32_t level = 0;
  wall::Rect rect;
};

// A picture the overlay shows on the wall, e.g. the web handheld's pairing QR code: width ×
// height pixels (memory bytes R, G, B, A, row-major) with its top-left corner at wall pixel
// (x_px, y_px), drawn opaque.
struct OverlayImage {
  int x_px = 0, y_px = 0;
  int width = 0, height = 0;
  std::span<const uint32_t> rgba;  // width · height values
};

// What one frame's overlay shows.
struct FrameOverlay {
  bool has_gaze = false;
  double gaze_x_px = 0, gaze_y_px = 0;  // wall pixels, origin top-left
  // Any order; the same rectangle twice (several renderers share a level's viewport) draws once
  // as well as twice.
  std::span<const OverlayViewport> viewports;
  const OverlayImage* image = nullptr;  // none when null, or when its pixels are not width·height
  // Several viewers: the other viewers' gazes, [x, y] wall pixels, each marked like the gaze.
  std::span<const std::array<double, 2>> more_gazes = {};
};

struct OverlayStyle {
  int line_px = 2;         // an outline's thickness, inside the viewport's edge
  int marker_arm_px = 9;   // the gaze cross: from its centre to the end of each arm
  int marker_half_px = 1;  // the cross' arms are 2·marker_half_px + 1 pixels thick
  // The cross sits on a black outline this much wider on every side, so that it shows on any
  // picture.
  int marker_outline_px = 1;
};

// The gaze marker's colour (memory bytes R, G, B, A): magenta, a colour no shading of the demo
// data sets makes.
inline constexpr uint32_t kOverlayGazeRgba = packRgba(255, 0, 255);
inline constexpr uint32_t kOverlayOutlineRgba = packRgba(0, 0, 0);

// The outline colour of `level`: green (the fovea), yellow, cyan, orange, blue, then again from
// green.
uint32_t overlayLevelRgba(uint32_t level);

// Draws `overlay` into `tile`, which shows the rectangle `tile_rect` of the wall plane `plane`
// (tile.width() × tile.height() == tile_rect's size; tile_rect inside plane). Each viewport's
// outline is its rectangle clipped to the plane, the coarsest level first so that a finer one lies
// on top; then the image, clipped to the plane; the gaze marker is drawn last, centred on the
// pixel holding the gaze. Only pixels of the
// tile that the overlay covers change (colour only; depth is left alone). A gaze that is not
// finite draws no marker; an empty viewport no outline. A tile whose size is not tile_rect's is
// left unchanged.
void drawOverlay(const FrameOverlay& overlay, const wall::Rect& plane, const wall::Rect& tile_rect,
                 TileBuffer& tile, const OverlayStyle& style = {});

}  // namespace metawall::pixels

// The Metabuffer's crossbar in software (docs/ARCHITECTURE.md data flow step 6, "Route"): a
// renderer cuts its viewport along tile lines into one v1::Fragment per compositor, holding only
// the rows and spans of non-vacant pixels that land on that compositor's tiles; the compositor
// checks every fragment before it composites it (step 7), because it comes from the network.
//
// Coordinates. The wall plane is in wall pixels (origin top-left, y down; see wall/geometry.h).
// A viewport of scale s (integer >= 1) with origin (ox, oy) maps renderer pixel (i, j) of its
// w × h image to the s × s wall pixels [ox + s·i, ox + s·(i+1)) × [oy + s·j, oy + s·(j+1)): its
// footprint. The origin may be negative (the last level may overhang the wall).
//
// Wire layout of a Fragment (proto/metawall/v1/stream.proto): scale, viewport_x/y = the origin,
// (x, y, width, height) = the fragment's rectangle in renderer pixels, and runs. A Run holds n >= 1
// consecutive pixels of renderer row `y` from column `x`: `rgba` is 4·n bytes R, G, B, A and
// `depth` is 4·n bytes, n little-endian uint32 each <= kFarDepth. Runs lie inside the rectangle,
// in row-major order (y ascending, then x ascending) and do not overlap. `empty` is true exactly
// when there are no runs.
#pragma once

#include <cstddef>
#include <cstdint>
#include <span>
#include <vector>

#include "metawall/core/result.h"
#include "metawall/pixels/image.h"
#include "metawall/v1/stream.pb.h"
#include "metawall/wall/geometry.h"

namespace metawall::pixels {

// Largest magnification a fragment may carry; the pyramid's levels stay far below it.
inline constexpr uint32_t kMaxScale = 64;
// Largest |viewport_x|, |viewport_y| accepted, in wall pixels: far beyond any wall, and small
// enough that every wall coordinate of a valid fragment fits an int with room to spare.
inline constexpr int kMaxViewportOffset = 1 << 24;
// Largest viewport (tile) width or height in pixels.
inline constexpr int kMaxViewportSize = 1 << 15;
// Most clip rectangles a fragment may carry (Fragment.clips): several viewers' pyramids give a
// renderer's viewport at most a dozen winners.
inline constexpr int kMaxFragmentClips = 16;

// Where a renderer's viewport lies on the wall: origin in wall pixels (may be negative) and
// magnification, as the pyramid planner gives them (docs/ARCHITECTURE.md step 4).
struct ViewportPlacement {
  int x = 0, y = 0;  // wall pixels of renderer pixel (0, 0)'s top-left corner
  int scale = 1;     // s: one renderer pixel covers s × s wall pixels; 1 <= s <= kMaxScale
};

// The renderer pixels of a w × h viewport at `placement` whose footprint intersects `tile`
// (wall pixels), as a rectangle in the renderer's pixel grid inside [0, w) × [0, h); the empty
// Rect{} when there are none. Pure. Preconditions: 0 <= w, h <= kMaxViewportSize,
// |placement.x|, |placement.y| <= kMaxViewportOffset, 1 <= placement.scale <= kMaxScale.
wall::Rect fragmentRectFor(const ViewportPlacement& placement, int w, int h,
                           const wall::Rect& tile);

// Builds the fragments a renderer sends, one compositor at a time, and keeps the scratch that
// needs between calls, so that encoding a frame allocates nothing once the first frames have
// grown the buffers (the output Fragment too reuses its runs and byte strings across Clear()).
// One encoder per thread; encode() is not re-entrant.
class FragmentEncoder {
 public:
  // Clears `out` and fills in scale, viewport_x/y, the rectangle, the runs and `empty` for the
  // compositor that scans out `tiles` (wall pixels; any number, in any order, overlapping or
  // not). The rectangle is the bounding box of fragmentRectFor over the tiles. A run covers
  // non-vacant pixels only (ViewportImage::vacant), and only pixels whose footprint intersects
  // at least one tile: vacant spans, and the columns between two tiles of the compositor (a
  // bezel, or a tile it does not own), are skipped. The caller sets frame, renderer_id, level,
  // render_us and triangles_drawn afterwards. Returns the number of pixels in the runs.
  // Preconditions: image sizes and placement as for fragmentRectFor; `image` and `tiles` are
  // only read during the call. `all_vacant` says the caller knows that no pixel of `image` was
  // drawn (a renderer whose cut left nothing in its viewport): the rows are then not scanned,
  // and `out` is what a scan would give (the rectangle, no runs, empty set).
  size_t encode(const ViewportImage& image, const ViewportPlacement& placement,
                std::span<const wall::Rect> tiles, v1::Fragment& out, bool all_vacant = false);

 private:
  struct Span {
    int begin, end;  // renderer columns [begin, end)
  };
  std::vector<wall::Rect> rects_;  // fragmentRectFor of each tile, empty ones dropped
  std::vector<Span> spans_;        // one row's column spans, merged
};

// What a compositor accepts: every renderer of the wall draws viewport_width × viewport_height
// pixels (one tile's size, from the wall file).
struct FragmentLimits {
  int viewport_width = 0;          // 1 ..= kMaxViewportSize
  int viewport_height = 0;         // 1 ..= kMaxViewportSize
  uint32_t max_scale = kMaxScale;  // 1 ..= kMaxScale
};

// Ok when `fragment` obeys the wire layout above within `limits`, so that compositeFragment may
// use it; otherwise an Error whose message names the first problem in a form fit for a log line,
// e.g. "run 12 at y=900 past the viewport height 768". Refuses: a scale of 0 or above max_scale;
// an origin beyond ±kMaxViewportOffset; a rectangle outside the viewport; `empty` set with runs;
// a run outside the rectangle, with no pixels, with rgba.size() not 4·n or depth.size() not
// rgba.size(), out of row-major order or overlapping the run before it, or with a depth value
// above kFarDepth; more than kMaxFragmentClips clips, or one with a negative size or a corner
// beyond ±kMaxViewportOffset; limits themselves out of range. Reads every depth value once,
// O(pixels); never allocates except for the error message. Thread-safe (pure).
core::Status validateFragment(const v1::Fragment& fragment, const FragmentLimits& limits);

}  // namespace metawall::pixels

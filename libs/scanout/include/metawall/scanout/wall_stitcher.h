// WallStitcher: gathers the tiles of one frame of the whole wall, which may arrive in several
// present() calls (the master compositor receives the other compositors' tiles), into one
// wall-sized canvas, and says when the frame is complete.
#pragma once

#include <cstdint>
#include <span>
#include <vector>

#include "metawall/scanout/sink.h"
#include "metawall/scanout/wall_canvas.h"

namespace metawall::scanout {

// Holds one frame at a time: the newest one that has tiles. Not thread-safe; a plain value.
//
// Rules, for a stack that goes on when a renderer or compositor misses a frame
// (docs/ARCHITECTURE.md): a tile of a newer frame while the current one lacks tiles abandons the
// current one (logged, counted in framesDropped()); tiles of a frame older than the current one, or
// of one already complete, are ignored (logged, counted in tilesIgnored()). Bezels keep their
// colour throughout.
class WallStitcher {
 public:
  // Precondition: wall::validateGeometry(geometry) is ok. The canvas covers the whole plane.
  WallStitcher(const wall::WallGeometry& geometry, uint32_t bezel_rgba);
  // The same, but a frame is complete once it has every tile of `expected` (a compositor that
  // scans out only some tiles of the wall); empty means every tile. Other tiles are placed but
  // not waited for. Precondition: each of `expected` lies in the grid.
  WallStitcher(const wall::WallGeometry& geometry, uint32_t bezel_rgba,
               std::span<const TileCoord> expected);

  // Places `tiles` of frame `frame` on the canvas. Returns true when frame `frame` now has every
  // tile of the wall; canvas() then shows exactly that frame until the next add(). Errors, with
  // nothing placed: a tile outside the grid, of the wrong size, or a null tile pointer.
  core::Result<bool> add(uint64_t frame, std::span<const TileView> tiles);

  const WallCanvas& canvas() const { return canvas_; }
  // The frame being assembled and how many of its tiles have arrived (0 when none is pending).
  uint64_t pendingFrame() const { return pending_frame_; }
  int pendingTiles() const { return received_count_; }
  // The tiles a frame needs to be complete.
  int tileCount() const { return expected_count_; }

  uint64_t framesCompleted() const { return frames_completed_; }
  uint64_t framesDropped() const { return frames_dropped_; }
  uint64_t tilesIgnored() const { return tiles_ignored_; }

 private:
  WallCanvas canvas_;
  std::vector<bool> received_;  // per tile, row-major, of pending_frame_
  std::vector<bool> expected_;  // per tile, row-major: a frame waits for it
  int expected_count_ = 0;
  int received_count_ = 0;
  uint64_t pending_frame_ = 0;
  uint64_t last_complete_ = 0;
  uint64_t frames_completed_ = 0, frames_dropped_ = 0, tiles_ignored_ = 0;
};

}  // namespace metawall::scanout

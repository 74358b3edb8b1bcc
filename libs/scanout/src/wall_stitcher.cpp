#include "metawall/scanout/wall_stitcher.h"

#include <algorithm>

#include <fmt/format.h>

#include "metawall/core/log.h"

namespace metawall::scanout {

WallStitcher::WallStitcher(const wall::WallGeometry& geometry, uint32_t bezel_rgba)
    : WallStitcher(geometry, bezel_rgba, {}) {}

WallStitcher::WallStitcher(const wall::WallGeometry& geometry, uint32_t bezel_rgba,
                           std::span<const TileCoord> expected)
    : canvas_(geometry, geometry.planeRect(), bezel_rgba),
      received_(static_cast<size_t>(geometry.columns) * static_cast<size_t>(geometry.rows)),
      expected_(received_.size(), expected.empty()) {
  for (const TileCoord& t : expected) {
    expected_[static_cast<size_t>(t.row) * static_cast<size_t>(geometry.columns) +
              static_cast<size_t>(t.column)] = true;
  }
  expected_count_ = static_cast<int>(std::count(expected_.begin(), expected_.end(), true));
}

core::Result<bool> WallStitcher::add(uint64_t frame, std::span<const TileView> tiles) {
  const wall::WallGeometry& g = canvas_.geometry();
  // Check everything first, so that an error places nothing.
  for (const TileView& view : tiles) {
    if (view.tile == nullptr) {
      return core::Error(
          fmt::format("frame {}: tile c{}_r{} is null", frame, view.column, view.row));
    }
    if (view.column < 0 || view.column >= g.columns || view.row < 0 || view.row >= g.rows ||
        view.tile->width() != g.tile_width_px || view.tile->height() != g.tile_height_px) {
      return core::Error(
          fmt::format("frame {}: tile c{}_r{} is {}x{}; the wall has {}x{} tiles of "
                      "{}x{}",
                      frame, view.column, view.row, view.tile->width(), view.tile->height(),
                      g.columns, g.rows, g.tile_width_px, g.tile_height_px));
    }
  }
  if (frame == 0) return core::Error("frame numbers start at 1, got frame 0");
  if (tiles.empty()) return false;
  if (frame <= last_complete_ || (received_count_ > 0 && frame < pending_frame_)) {
    tiles_ignored_ += tiles.size();
    MW_WARN("stitch: ignoring {} tile(s) of frame {}, which came after frame {}", tiles.size(),
            frame, std::max(last_complete_, pending_frame_));
    return false;
  }
  if (received_count_ > 0 && frame > pending_frame_) {
    ++frames_dropped_;
    MW_WARN("stitch: frame {} had {} of {} tiles when frame {} began; dropping it", pending_frame_,
            received_count_, tileCount(), frame);
    std::fill(received_.begin(), received_.end(), false);
    received_count_ = 0;
  }
  pending_frame_ = frame;
  for (const TileView& view : tiles) {
    core::Status placed = canvas_.place(view.column, view.row, *view.tile);
    if (!placed) return placed.error();  // checked above; cannot happen
    const size_t index = static_cast<size_t>(view.row) * static_cast<size_t>(g.columns) +
                         static_cast<size_t>(view.column);
    if (expected_[index] && !received_[index]) {
      received_[index] = true;
      ++received_count_;
    }
  }
  if (received_count_ < tileCount()) return false;
  std::fill(received_.begin(), received_.end(), false);
  received_count_ = 0;
  last_complete_ = frame;
  ++frames_completed_;
  return true;
}

}  // namespace metawall::scanout

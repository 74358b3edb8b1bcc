// What a frame's overlay shows (libs/pixels overlay.h), from what the compositor learnt of the
// frame with its fragments: each renderer's viewport (origin, scale; the size is the scale times
// the viewport size of the mode) and level, and the frame's gaze (FrameStats). Renderers of one
// level share their viewport, so each (level, rectangle) appears once. Pure.
#pragma once

#include <cstdint>
#include <filesystem>
#include <optional>
#include <string>
#include <vector>

#include "frame_stats_log.h"
#include "metawall/core/result.h"
#include "metawall/pixels/overlay.h"

namespace metawall::compositord {

// The distinct viewports of `stats.renderers`, by level then position: each one's rectangle is
// (viewport_x, viewport_y) and scale × (viewport_width × viewport_height) wall pixels, clamped to
// what an int holds (a fragment's numbers come from the network).
std::vector<pixels::OverlayViewport> overlayViewports(const FrameStats& stats, int viewport_width,
                                                      int viewport_height);

// A PNG the overlay shows on the wall (--overlay-image: a live run's pairing QR code), read again
// whenever its modification time changes, since the file may be written after the compositor
// starts (or rewritten for a new token). The picture stays as it was while the file is missing
// or does not read as a PNG of at most kMaxPixels.
class OverlayImageFile {
 public:
  static constexpr int64_t kMaxPixels = int64_t{4096} * 4096;

  explicit OverlayImageFile(std::filesystem::path path) : path_(std::move(path)) {}

  // Checks the file: true when it holds a new picture now. An unreadable or oversized file is an
  // error, once per modification.
  core::Result<bool> poll();
  // The picture (empty until a poll read one), its top-left corner at wall pixel (x_px, y_px).
  pixels::OverlayImage image(int x_px, int y_px) const;

 private:
  std::filesystem::path path_;
  std::optional<std::filesystem::file_time_type> seen_;
  int width_ = 0, height_ = 0;
  std::vector<uint32_t> pixels_;
};

}  // namespace metawall::compositord

// What a frame's overlay shows (libs/pixels overlay.h), from what the compositor learnt of the
// frame with its fragments: each renderer's viewport (origin, scale; the size is the scale times
// the viewport size of the mode) and level, and the frame's gaze (FrameStats). Renderers of one
// level share their viewport, so each (level, rectangle) appears once. Pure.
#pragma once

#include <vector>

#include "frame_stats_log.h"
#include "metawall/pixels/overlay.h"

namespace metawall::compositord {

// The distinct viewports of `stats.renderers`, by level then position: each one's rectangle is
// (viewport_x, viewport_y) and scale × (viewport_width × viewport_height) wall pixels, clamped to
// what an int holds (a fragment's numbers come from the network).
std::vector<pixels::OverlayViewport> overlayViewports(const FrameStats& stats, int viewport_width,
                                                      int viewport_height);

}  // namespace metawall::compositord

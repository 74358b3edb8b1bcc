// The foveated pyramid (docs/ARCHITECTURE.md "Vocabulary", data flow step 4): one viewport per
// level, each w·s × h·s wall pixels (w × h the tile size, s the level's integer scale), centred on
// the gaze and clamped to the wall. Every renderer draws w × h pixels; the compositor replicates
// each s × s.
#pragma once

#include <span>
#include <vector>

#include "metawall/core/result.h"
#include "metawall/wall/geometry.h"

namespace metawall::wall {

// Default level scales 1, 2, …, s_last, where s_last is the smallest integer with
// s·tile_width_px >= widthPx() and s·tile_height_px >= heightPx(), so the last level covers the
// wall (a 1x1 wall has one level; a 3x3 wall without bezels has scales 1, 2, 3).
// Precondition: validateGeometry(geometry) is ok.
std::vector<int> defaultScales(const WallGeometry& geometry);

// Ok when `scales` can drive layoutPyramid on `geometry`: at least one scale, scales[0] >= 1,
// strictly increasing, the last one covering the wall (scale·tile >= plane size in both
// dimensions), and every viewport's pixel size fitting an int. Otherwise an Error naming the level,
// e.g. "level 2: scale 2 must be greater than the scale of level 1 (3)". For scales read from a
// wall file. Precondition: validateGeometry(geometry) is ok.
core::Status validateScales(const WallGeometry& geometry, std::span<const int> scales);

// One level's viewport: rect.width = scale·tile_width_px, rect.height = scale·tile_height_px (wall
// pixels). rect may extend beyond the wall only in a dimension where it is larger than the wall.
struct Viewport {
  int level = 0;
  int scale = 1;
  Rect rect;

  bool operator==(const Viewport&) const = default;
};

// The viewports of all levels, level k at index k with scales[k], for a gaze point in normalized
// wall coordinates (origin top-left, [0, 1] spans the whole plane including bezels). Gaze values
// outside [0, 1] are clamped to it; NaN is treated as 0.5 (the centre), so no packet can break the
// layout.
//
// In integer pixels, per dimension, with W the plane's size and v the viewport's size:
// g = round(gaze·W) and x = clamp(g − v/2, 0, W − v) (v/2 rounded down) when v <= W; a viewport
// larger than the wall is centred on it instead, x = −((v − W)/2) (the odd pixel on the right /
// bottom). Hence each level contains the level inside it, level 0 is centred on the gaze unless it
// touches a wall edge, and the last level contains the whole wall.
//
// Preconditions: validateGeometry(geometry) and validateScales(geometry, scales) are ok (checked
// by assert only).
std::vector<Viewport> layoutPyramid(const WallGeometry& geometry, std::span<const int> scales,
                                    double gaze_x, double gaze_y);

}  // namespace metawall::wall

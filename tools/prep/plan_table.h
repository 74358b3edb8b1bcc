// The plan as a table for a terminal: levels, their viewports for a gaze, LOD fractions,
// renderers per level and triangles per renderer, and the full-resolution baseline.
#pragma once

#include <string>

#include "metawall/v1/wall.pb.h"
#include "metawall/wall/planner.h"

namespace metawall::prep {

// `gaze_x`, `gaze_y`: normalized wall coordinates of the gaze the viewports are shown for.
std::string formatPlanTable(const v1::WallFile& wall, const wall::Plan& plan, double gaze_x,
                            double gaze_y);

}  // namespace metawall::prep

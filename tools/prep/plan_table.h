// The plan as a table for a terminal: levels, their viewports for a gaze, LOD fractions,
// renderers per level and triangles per renderer, and the full-resolution baseline.
#pragma once

#include <string>
#include <utility>
#include <vector>

#include "metawall/core/result.h"

#include "metawall/v1/wall.pb.h"
#include "metawall/wall/planner.h"

namespace metawall::prep {

// `gaze_x`, `gaze_y`: normalized wall coordinates of the gaze the viewports are shown for.
std::string formatPlanTable(const v1::WallFile& wall, const wall::Plan& plan, double gaze_x,
                            double gaze_y);

// Several viewers (metawall-prep plan --viewer X,Y ...): how the wall's renderers are split
// between the pyramids of viewers at `gazes` (normalized, viewer 0 first), as every renderer
// splits them for a frame with those gazes (wall::splitViewers): per viewport drawn, its viewer,
// level, rectangle and renderers; the viewers left unserved and the viewports left out. An
// Error when the split is impossible (more viewers than kMaxViewers).
core::Result<std::string> formatViewerSplit(const v1::WallFile& wall,
                                            const std::vector<std::pair<double, double>>& gazes);

// What metawall-prep --node HOST writes for each of `nodes` (all of the wall's renderer hosts,
// in the wall file's order, when empty): the host's renderers, their partition files in both
// layouts and the LOD triangles those hold (before the cluster hierarchy). Precondition: every
// node runs a renderer (prep::nodeRenderers).
std::string formatNodePlan(const v1::WallFile& wall, const wall::Plan& plan,
                           const std::vector<std::string>& nodes);

}  // namespace metawall::prep

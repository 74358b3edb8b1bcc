// The libs/wall types of a validated wall file (wall::loadWallFile): geometry, acuity model and
// level specs. Every program that plans or lays out the pyramid starts here, so that all of them
// read the file the same way.
#pragma once

#include <vector>

#include "metawall/v1/wall.pb.h"
#include "metawall/wall/acuity.h"
#include "metawall/wall/geometry.h"
#include "metawall/wall/planner.h"

namespace metawall::wall {

// Preconditions: `wall` passed wall::parseWallFile's validation.
WallGeometry geometryOf(const v1::WallFile& wall);
AcuityModel acuityOf(const v1::WallFile& wall);
// The file's levels, or the default pyramid's scales with no overrides.
std::vector<LevelSpec> levelSpecsOf(const v1::WallFile& wall);
std::vector<int> scalesOf(const std::vector<LevelSpec>& levels);

}  // namespace metawall::wall

// The pure libs/wall types of a validated wall file: geometry, acuity model, level specs.
#pragma once

#include <vector>

#include "metawall/v1/wall.pb.h"
#include "metawall/wall/acuity.h"
#include "metawall/wall/geometry.h"
#include "metawall/wall/planner.h"

namespace metawall::prep {

// Preconditions: `wall` passed core::parseWallFile's validation.
wall::WallGeometry geometryOf(const v1::WallFile& wall);
wall::AcuityModel acuityOf(const v1::WallFile& wall);
// The file's levels, or the default pyramid's scales with no overrides.
std::vector<wall::LevelSpec> levelSpecsOf(const v1::WallFile& wall);
std::vector<int> scalesOf(const std::vector<wall::LevelSpec>& levels);

}  // namespace metawall::prep

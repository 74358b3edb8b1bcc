// What a valid wall file may still get wrong: things that run, but not as well as the machines
// allow. Unlike wall_file.h's errors these refuse nothing; a launcher or planner prints them
// ("<file>: warning: <text>") before it starts anything.
#pragma once

#include <string>
#include <vector>

#include "metawall/v1/wall.pb.h"

namespace metawall::wall {

// How much more than an even share the busiest renderer of a plan may draw before the plan is
// worth a warning: at 1.5 the frame takes half as long again as the renderers could manage.
inline constexpr double kPlanImbalanceWarning = 1.5;

// Warnings for a validated wall, each one line starting with the field it concerns. Today one
// kind: a pyramid with more levels than its renderers can serve well. The planner gives every
// level at least one renderer (planner.h renderersPerLevel), so with few renderers for many
// levels the outer levels' renderers idle while the fovea's are overloaded. The measure is the
// busiest renderer's share of the model, max(f_k / n_k) over levels k with LOD fraction f_k and
// n_k renderers, against the even split sum(f_k) / n; above kPlanImbalanceWarning times that,
// the warning gives the plan and the fewest renderers (at most kMaxRenderers) that would bring
// it within. Pure. Precondition: `wall` passed wall::parseWallFile's validation.
std::vector<std::string> wallWarnings(const v1::WallFile& wall);

}  // namespace metawall::wall

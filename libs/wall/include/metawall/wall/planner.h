// The renderer planner (docs/ARCHITECTURE.md "Algorithms"): the LOD fraction of each pyramid level,
// how many renderers each level gets, and how a level's triangles are dealt among them. Pure and
// deterministic: every daemon and metawall-prep compute the same plan from the same wall file.
#pragma once

#include <cstdint>
#include <optional>
#include <span>
#include <vector>

#include "metawall/core/result.h"
#include "metawall/wall/acuity.h"
#include "metawall/wall/geometry.h"

namespace metawall::wall {

// One level as the wall file gives it: its viewport scale and, optionally, a LOD fraction in
// (0, 1] that replaces the one computed from acuity.
struct LevelSpec {
  int scale = 1;
  std::optional<double> lod_fraction;  // override from the wall file
};

// Ok when `levels` describe a pyramid on `geometry`: scales as validateScales requires, and every
// override a finite number in (0, 1], and 1 on level 0 (the fovea always draws the full model).
// Otherwise an Error naming the level, e.g. "level 1: lod_fraction must be in (0, 1], got 1.5".
// Precondition: validateGeometry(geometry) is ok.
core::Status validateLevels(const WallGeometry& geometry, std::span<const LevelSpec> levels);

// The LOD fraction of each level, level k at index k: the highest acuity the level's area holds,
// i.e. A(e) at its inner edge, which is the outer edge of level k − 1, taken at that edge's point
// nearest the gaze. With the gaze at the wall's centre (the planner's convention), that point lies
// min(half physical width, half physical height) of level k − 1's viewport (scale·tile pixels times
// the pixel pitch) from the gaze, so e = eccentricityDeg(geometry, that distance, 0). Level 0 gets
// 1.0. An override replaces the computed value of its level. The result is
// non-increasing: a value larger than the level inside it is lowered to that level's value, since
// a coarser, outer level never needs more detail than a finer one. A 3x3 wall of 1024x768 tiles,
// 2.6 m × 1.95 m, seen from 2 m gives about 1.0 / 0.20 / 0.11 with the Coren model (the paper's
// example: about 100% / 20% / 10%). Empty `levels` give an empty result.
// Preconditions: validateGeometry(geometry) and validateLevels(geometry, levels) are ok,
// acuity.e2_deg > 0.
std::vector<double> lodFractions(const WallGeometry& geometry, const AcuityModel& acuity,
                                 std::span<const LevelSpec> levels);

// How many of `renderer_count` renderers each level gets, in proportion to its work `work[k]` (any
// positive unit: triangles or LOD fractions), at least one per level, summing to renderer_count.
// Rounded by largest remainder measured as work per renderer, so that the slowest renderer, which
// sets the frame time, is as fast as the rounding allows (see planner.cpp for the rule and the
// paper's 7/2/1). Deterministic: ties go to the lower level.
// Errors: no levels, renderer_count smaller than the number of levels, any work <= 0 or not finite.
core::Result<std::vector<int>> renderersPerLevel(std::span<const double> work, int renderer_count);

// One level of a plan: `triangles` of the level's LOD dealt to `renderer_ids.size()` renderers.
struct LevelPlan {
  int level = 0;
  int scale = 1;
  double lod_fraction = 1.0;
  uint64_t triangles = 0;
  // Global renderer ids, consecutive, level 0 first: 0..n0−1, then n0..n0+n1−1 for level 1, …
  std::vector<int> renderer_ids;
  // Partition sizes when the triangles are dealt as evenly as possible:
  // floor(triangles / n) and ceil(triangles / n) with n = renderer_ids.size().
  uint64_t min_triangles_per_renderer = 0, max_triangles_per_renderer = 0;
};

struct Plan {
  std::vector<LevelPlan> levels;
  int renderer_count = 0;
  uint64_t full_triangles = 0;  // level 0's triangle count: the full-resolution model
};

// The plan for a model of `full_triangles` triangles: fractions from lodFractions; the triangles of
// level k are llround(fraction_k · full_triangles), at least 1 and at most full_triangles (level 0
// with fraction 1 gets full_triangles); renderers as makePlanForCounts deals them.
// Errors: the geometry or the levels fail validateGeometry / validateLevels, full_triangles is 0,
// or renderersPerLevel fails (fewer renderers than levels).
core::Result<Plan> makePlan(const WallGeometry& geometry, const AcuityModel& acuity,
                            std::span<const LevelSpec> levels, int renderer_count,
                            uint64_t full_triangles);

// The plan for levels whose LODs already exist (metawall-prep, after simplification):
// `fractions[k]` is level k's planned LOD fraction (as lodFractions gives it;
// levels[k].lod_fraction is not consulted) and `level_triangles[k]` the real triangle count of its
// LOD.
//
// Renderers are dealt in proportion to the planned fractions, i.e. to the planned work
// fraction_k · N, not to the counts the simplifier happened to reach: the renderer assignment is
// then a property of the wall, the same for every data set, as in the paper, whose Table 1 deals
// Visible Human 9,124,090 / 1,060,106 / 241,988 triangles over the 7/2/1 renderers that 100/20/10%
// give (1,303,441–1,303,442 / 530,053 / 241,988 per renderer). Dealing by those counts instead
// would give 8/1/1. Each level's triangles are then dealt as evenly as possible. Errors: no levels;
// sizes of levels, fractions and level_triangles differ; scales not >= 1 and strictly increasing; a
// fraction not a finite number in (0, 1]; a level with 0 triangles; renderersPerLevel fails.
core::Result<Plan> makePlanForCounts(std::span<const LevelSpec> levels,
                                     std::span<const double> fractions,
                                     std::span<const uint64_t> level_triangles, int renderer_count);

}  // namespace metawall::wall

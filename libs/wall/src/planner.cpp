#include "metawall/wall/planner.h"

#include <algorithm>
#include <cassert>
#include <cmath>
#include <numeric>
#include <string>

#include <fmt/format.h>

#include "metawall/wall/pyramid.h"

namespace metawall::wall {

namespace {

core::Error fail(std::string what) {
  return core::Error(std::move(what));
}

bool isFraction(double f) {
  return std::isfinite(f) && f > 0 && f <= 1;
}

std::vector<int> scalesOf(std::span<const LevelSpec> levels) {
  std::vector<int> scales;
  scales.reserve(levels.size());
  for (const LevelSpec& level : levels) scales.push_back(level.scale);
  return scales;
}

// Scales >= 1 and strictly increasing: what a plan needs even without a wall to cover.
core::Status checkScaleOrder(std::span<const LevelSpec> levels) {
  for (size_t k = 0; k < levels.size(); ++k) {
    if (levels[k].scale < 1)
      return fail(fmt::format("level {}: scale must be >= 1, got {}", k, levels[k].scale));
    if (k > 0 && levels[k].scale <= levels[k - 1].scale)
      return fail(fmt::format("level {}: scale {} must be greater than the scale of level {} ({})",
                              k, levels[k].scale, k - 1, levels[k - 1].scale));
  }
  return {};
}

// True when level a carries strictly more work per renderer than level b: w_a/n_a > w_b/n_b,
// cross-multiplied so that no division rounds.
bool heavier(double w_a, int n_a, double w_b, int n_b) {
  return w_a * n_b > w_b * n_a;
}

}  // namespace

core::Status validateLevels(const WallGeometry& geometry, std::span<const LevelSpec> levels) {
  const std::vector<int> scales = scalesOf(levels);
  if (core::Status s = validateScales(geometry, scales); !s) return s;
  for (size_t k = 0; k < levels.size(); ++k) {
    if (!levels[k].lod_fraction) continue;
    const double f = *levels[k].lod_fraction;
    if (!isFraction(f))
      return fail(fmt::format("level {}: lod_fraction must be in (0, 1], got {}", k, f));
    if (k == 0 && f != 1.0)
      return fail(fmt::format(
          "level 0: lod_fraction must be 1 (the fovea draws the full model), got {}", f));
  }
  return {};
}

std::vector<double> lodFractions(const WallGeometry& geometry, const AcuityModel& acuity,
                                 std::span<const LevelSpec> levels) {
  std::vector<double> fractions;
  fractions.reserve(levels.size());
  const double pitch_x = geometry.pixelPitchXm();
  const double pitch_y = geometry.pixelPitchYm();
  for (size_t k = 0; k < levels.size(); ++k) {
    double f = 1.0;
    if (k > 0) {
      // The inner edge of level k is the outer edge of level k - 1; its nearest point to the gaze
      // (the wall's centre) is the nearer of the half width and the half height.
      const int inner = levels[k - 1].scale;
      const double half_w = 0.5 * inner * geometry.tile_width_px * pitch_x;
      const double half_h = 0.5 * inner * geometry.tile_height_px * pitch_y;
      f = acuity.relativeAcuity(eccentricityDeg(geometry, std::min(half_w, half_h), 0.0));
      if (levels[k].lod_fraction) f = *levels[k].lod_fraction;
      // An outer, coarser level never needs more detail than the one inside it.
      f = std::min(f, fractions.back());
    }
    fractions.push_back(f);
  }
  return fractions;
}

core::Result<std::vector<int>> renderersPerLevel(std::span<const double> work, int renderer_count) {
  if (work.empty()) return fail("the plan needs at least one level");
  if (renderer_count < static_cast<int>(work.size()))
    return fail(fmt::format("{} renderers cannot cover {} levels: each level needs at least one",
                            renderer_count, work.size()));
  for (size_t k = 0; k < work.size(); ++k)
    if (!(std::isfinite(work[k]) && work[k] > 0))
      return fail(
          fmt::format("level {}: work must be a positive finite number, got {}", k, work[k]));

  // Normalize by the largest work so that the sum cannot overflow whatever the unit.
  const double w_max = *std::max_element(work.begin(), work.end());
  std::vector<double> w(work.size());
  std::transform(work.begin(), work.end(), w.begin(), [&](double x) { return x / w_max; });
  const double w_sum = std::accumulate(w.begin(), w.end(), 0.0);
  const int m = renderer_count;
  const size_t levels = w.size();

  // Largest remainder measured as work per renderer. Start from n_k = max(1, floor(q_k)) with the
  // quota q_k = m·w_k/Σw. Then, while Σn > m (the "at least one" raised some level), take one from
  // the level, among those with n_k > 1, whose load w_k/(n_k − 1) after the removal is smallest;
  // while Σn < m, give one to the level with the largest load w_k/n_k (ties: the lower level).
  // The frame time is the slowest renderer's, so a leftover renderer goes where it shortens the
  // slowest level most, not to the largest fractional remainder of the quota.
  //
  // The paper's Figure 3: 10 renderers, fractions 100/20/10% (Σw = 1.3). The quotas are
  // 7.69 / 1.54 / 0.77. Plain Hamilton takes the floors 7/1/0 and hands the two left over to the
  // largest fractional remainders, 0.77 (level 2) and 0.69 (level 0): 8/1/1. Here the floors with
  // at least one are 7/1/1 and the one left over goes to the largest load, level 1 at 0.2/1 = 0.2
  // (level 0: 1.0/7 = 0.143, level 2: 0.1/1 = 0.1): 7/2/1, the paper's answer (77%/15%/8%), with
  // loads 0.143 / 0.1 / 0.1. 8/1/1 would leave level 1's single renderer at 0.2, 40% slower.
  std::vector<int> n(levels);
  int total = 0;
  for (size_t k = 0; k < levels; ++k) {
    const double quota = m * w[k] / w_sum;
    n[k] = std::max(1, static_cast<int>(std::floor(quota)));
    total += n[k];
  }
  while (total > m) {
    size_t best = levels;
    for (size_t k = 0; k < levels; ++k) {
      if (n[k] <= 1) continue;
      // Strictly lighter after removal wins; on a tie the lower level keeps `best`.
      if (best == levels || heavier(w[best], n[best] - 1, w[k], n[k] - 1)) best = k;
    }
    assert(best < levels);  // Σn > m >= levels means some level has more than one
    --n[best];
    --total;
  }
  while (total < m) {
    size_t best = 0;
    for (size_t k = 1; k < levels; ++k)
      if (heavier(w[k], n[k], w[best], n[best])) best = k;
    ++n[best];
    ++total;
  }
  return n;
}

core::Result<Plan> makePlanForCounts(std::span<const LevelSpec> levels,
                                     std::span<const double> fractions,
                                     std::span<const uint64_t> level_triangles,
                                     int renderer_count) {
  if (levels.empty()) return fail("the plan needs at least one level");
  if (fractions.size() != levels.size() || level_triangles.size() != levels.size())
    return fail(fmt::format("{} levels need as many fractions and triangle counts, got {} and {}",
                            levels.size(), fractions.size(), level_triangles.size()));
  if (core::Status s = checkScaleOrder(levels); !s) return s.error();
  for (size_t k = 0; k < levels.size(); ++k) {
    if (!isFraction(fractions[k]))
      return fail(fmt::format("level {}: lod fraction must be in (0, 1], got {}", k, fractions[k]));
    if (level_triangles[k] == 0) return fail(fmt::format("level {}: the LOD has no triangles", k));
  }

  // Work is the planned share fraction_k·N; N is common to all levels and cancels.
  auto counts = renderersPerLevel(fractions, renderer_count);
  if (!counts) return counts.error();

  Plan plan;
  plan.renderer_count = renderer_count;
  plan.full_triangles = level_triangles[0];
  plan.levels.reserve(levels.size());
  int next_id = 0;
  for (size_t k = 0; k < levels.size(); ++k) {
    const auto n = static_cast<uint64_t>((*counts)[k]);
    const uint64_t t = level_triangles[k];
    LevelPlan level{
        .level = static_cast<int>(k),
        .scale = levels[k].scale,
        .lod_fraction = fractions[k],
        .triangles = t,
        .renderer_ids = std::vector<int>(n),
        .min_triangles_per_renderer = t / n,
        .max_triangles_per_renderer = t / n + (t % n != 0 ? 1 : 0),
    };
    std::iota(level.renderer_ids.begin(), level.renderer_ids.end(), next_id);
    next_id += static_cast<int>(n);
    plan.levels.push_back(std::move(level));
  }
  return plan;
}

core::Result<Plan> makePlan(const WallGeometry& geometry, const AcuityModel& acuity,
                            std::span<const LevelSpec> levels, int renderer_count,
                            uint64_t full_triangles) {
  if (core::Status s = validateGeometry(geometry); !s) return s.error().context("wall");
  if (core::Status s = validateLevels(geometry, levels); !s) return s.error().context("levels");
  if (full_triangles == 0) return fail("the model has no triangles");

  const std::vector<double> fractions = lodFractions(geometry, acuity, levels);
  std::vector<uint64_t> triangles(levels.size());
  const auto full = static_cast<double>(full_triangles);
  for (size_t k = 0; k < levels.size(); ++k) {
    const double t = std::round(fractions[k] * full);
    if (fractions[k] >= 1.0 || t >= full)
      triangles[k] = full_triangles;  // also keeps counts near 2^64 from overflowing
    else
      triangles[k] = std::max<uint64_t>(1, static_cast<uint64_t>(t));
  }
  return makePlanForCounts(levels, fractions, triangles, renderer_count);
}

}  // namespace metawall::wall

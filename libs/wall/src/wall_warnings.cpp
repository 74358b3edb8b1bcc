#include "metawall/wall/wall_warnings.h"

#include <algorithm>
#include <numeric>
#include <optional>

#include <fmt/format.h>
#include <fmt/ranges.h>

#include "metawall/wall/from_wall_file.h"
#include "metawall/wall/planner.h"
#include "metawall/wall/wall_file.h"

namespace metawall::wall {
namespace {

// The busiest renderer's work over the even split's, for `fractions` dealt as the planner deals
// them to `renderers`; nullopt when the planner refuses (fewer renderers than levels).
std::optional<double> imbalance(const std::vector<double>& fractions, int renderers,
                                std::vector<int>* counts = nullptr) {
  auto per_level = renderersPerLevel(fractions, renderers);
  if (!per_level) return std::nullopt;
  double busiest = 0.0;
  for (size_t k = 0; k < fractions.size(); ++k) {
    busiest = std::max(busiest, fractions[k] / (*per_level)[k]);
  }
  const double even = std::accumulate(fractions.begin(), fractions.end(), 0.0) / renderers;
  if (counts != nullptr) *counts = std::move(*per_level);
  return busiest / even;
}

std::optional<std::string> planWarning(const v1::WallFile& wall) {
  const std::vector<LevelSpec> levels = levelSpecsOf(wall);
  if (levels.size() < 2) return std::nullopt;  // one level gets every renderer
  const std::vector<double> fractions = lodFractions(geometryOf(wall), acuityOf(wall), levels);
  const int renderers = wall.renderers_size();
  std::vector<int> counts;
  const auto ratio = imbalance(fractions, renderers, &counts);
  if (!ratio || *ratio <= kPlanImbalanceWarning) return std::nullopt;

  std::vector<std::string> percents;
  for (double f : fractions) percents.push_back(fmt::format("{:.0f}", 100.0 * f));
  std::string advice = "use fewer levels";
  for (int more = renderers + 1; more <= static_cast<int>(kMaxRenderers); ++more) {
    if (auto r = imbalance(fractions, more); r && *r <= kPlanImbalanceWarning) {
      advice += fmt::format(" or at least {} renderers", more);
      break;
    }
  }
  return fmt::format(
      "levels: {} levels (scales {}, LOD {} %) on {} renderers are planned {}: the busiest "
      "renderer draws {:.1f}x an even share of the work, and it sets the frame time; {}",
      levels.size(), fmt::join(scalesOf(levels), "/"), fmt::join(percents, "/"), renderers,
      fmt::join(counts, "/"), *ratio, advice);
}

}  // namespace

std::vector<std::string> wallWarnings(const v1::WallFile& wall) {
  std::vector<std::string> warnings;
  if (auto w = planWarning(wall)) warnings.push_back(std::move(*w));
  return warnings;
}

}  // namespace metawall::wall

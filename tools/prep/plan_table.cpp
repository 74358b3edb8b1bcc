#include "plan_table.h"

#include <algorithm>
#include <cmath>

#include <fmt/format.h>

#include "metawall/dataset/dataset.h"
#include "metawall/wall/from_wall_file.h"
#include "metawall/wall/pyramid.h"
#include "metawall/wall/viewers.h"
#include "metawall/wall/wall_file.h"
#include "progress.h"

namespace metawall::prep {
namespace {

std::string idRange(const std::vector<int>& ids) {
  if (ids.empty()) return "-";
  if (ids.size() == 1) return std::to_string(ids.front());
  return fmt::format("{}-{}", ids.front(), ids.back());
}

std::string perRenderer(uint64_t lo, uint64_t hi) {
  return lo == hi ? withCommas(lo) : fmt::format("{}-{}", withCommas(lo), withCommas(hi));
}

}  // namespace

std::string formatPlanTable(const v1::WallFile& w, const wall::Plan& plan, double gaze_x,
                            double gaze_y) {
  const wall::WallGeometry g = wall::geometryOf(w);
  std::vector<int> scales;
  for (const auto& level : plan.levels) scales.push_back(level.scale);
  const auto viewports = wall::layoutPyramid(g, scales, gaze_x, gaze_y);

  std::string out = fmt::format(
      "wall {}: {}x{} tiles of {}x{} px = {}x{} px, {:.2f} x {:.2f} m seen from {:.2f} m\n"
      "plan for {} triangles over {} renderers; viewports for the gaze at ({:.2f}, {:.2f})\n\n",
      w.name(), g.columns, g.rows, g.tile_width_px, g.tile_height_px, g.widthPx(), g.heightPx(),
      g.width_m, g.height_m, g.viewer_distance_m, withCommas(plan.full_triangles),
      plan.renderer_count, gaze_x, gaze_y);
  out += fmt::format("{:<6} {:>5}  {:<24} {:>8} {:>12} {:>9}  {:<6} {:>23}\n", "level", "scale",
                     "viewport (wall px)", "LOD", "triangles", "renderers", "ids",
                     "triangles/renderer");
  for (size_t i = 0; i < plan.levels.size(); ++i) {
    const auto& level = plan.levels[i];
    const auto& r = viewports[i].rect;
    const std::string vp = fmt::format("{}x{} at ({},{})", r.width, r.height, r.x, r.y);
    out += fmt::format(
        "{:<6} {:>5}  {:<24} {:>7.1f}% {:>12} {:>9}  {:<6} {:>23}\n", level.level, level.scale, vp,
        100.0 * level.lod_fraction, withCommas(level.triangles), level.renderer_ids.size(),
        idRange(level.renderer_ids),
        perRenderer(level.min_triangles_per_renderer, level.max_triangles_per_renderer));
  }
  const uint64_t m = static_cast<uint64_t>(plan.renderer_count);
  const uint64_t lo = plan.full_triangles / m;
  const uint64_t hi = lo + (plan.full_triangles % m != 0 ? 1 : 0);
  out += fmt::format("\nfullres baseline: {} triangles over all {} renderers: {} each\n",
                     withCommas(plan.full_triangles), plan.renderer_count, perRenderer(lo, hi));
  return out;
}

core::Result<std::string> formatViewerSplit(const v1::WallFile& w,
                                            const std::vector<std::pair<double, double>>& gazes) {
  const wall::WallGeometry g = wall::geometryOf(w);
  const auto levels = wall::levelSpecsOf(w);
  const std::vector<int> scales = wall::scalesOf(levels);
  std::vector<wall::ViewerGaze> viewers;
  for (size_t v = 0; v < gazes.size(); ++v) {
    viewers.push_back(wall::ViewerGaze{
        .device = static_cast<uint32_t>(v), .gaze_x = gazes[v].first, .gaze_y = gazes[v].second});
  }
  auto split =
      wall::splitViewers(g, scales, wall::lodFractions(g, wall::acuityOf(w), levels), viewers,
                         w.renderers_size(), static_cast<int>(w.border_band_px()));
  if (!split) return split.error();
  std::string out =
      fmt::format("{} viewers: the renderers split between their pyramids", gazes.size());
  if (w.max_viewers() < gazes.size()) {
    out += fmt::format(" (this wall serves {}: max_viewers)", w.max_viewers());
  }
  out += fmt::format("\n{:<7} {:<14} {:<6} {:<24} {:>9}  {:<6}\n", "viewer", "gaze", "level",
                     "viewport (wall px)", "renderers", "ids");
  for (const wall::ViewerGroup& group : split->groups) {
    const auto& r = group.viewport.rect;
    const auto& gz = gazes[static_cast<size_t>(group.viewer)];
    out += fmt::format("{:<7} {:<14} {:<6} {:<24} {:>9}  {:<6}\n", group.viewer,
                       fmt::format("({:.2f}, {:.2f})", gz.first, gz.second), group.level,
                       fmt::format("{}x{} at ({},{})", r.width, r.height, r.x, r.y),
                       group.renderer_ids.size(), idRange(group.renderer_ids));
  }
  for (size_t v = 0; v < split->served.size(); ++v) {
    if (!split->served[v]) out += fmt::format("viewer {}: no renderer left for its fovea\n", v);
  }
  if (split->dropped_viewports > 0) {
    out += fmt::format("{} viewports left out for want of renderers: a coarser level shows there\n",
                       split->dropped_viewports);
  }
  return out;
}

std::string formatNodePlan(const v1::WallFile& w, const wall::Plan& plan,
                           const std::vector<std::string>& nodes) {
  std::vector<std::string> hosts = nodes;
  if (hosts.empty()) {
    for (const auto& r : w.renderers()) {
      const std::string host = dataset::rendererHost(r);
      if (std::find(hosts.begin(), hosts.end(), host) == hosts.end()) hosts.push_back(host);
    }
  }
  // A renderer's share of its level's LOD, and of the full mesh in the fullres layout: the
  // triangles are dealt as evenly as possible, so the mean is within one of every share.
  auto share = [](uint64_t triangles, size_t renderers) {
    return static_cast<double>(triangles) / static_cast<double>(std::max<size_t>(renderers, 1));
  };
  std::string out =
      "per node (metawall-prep --node HOST writes only these partitions, in both layouts, and a "
      "manifest that lists them):\n";
  for (const std::string& host : hosts) {
    std::vector<uint32_t> ids;
    for (const auto& r : w.renderers()) {
      if (dataset::rendererHost(r) == host) ids.push_back(r.id());
    }
    std::sort(ids.begin(), ids.end());
    double foveated = 0;
    std::vector<std::string> levels;
    for (const auto& level : plan.levels) {
      int here = 0;
      for (int id : level.renderer_ids) {
        here += std::find(ids.begin(), ids.end(), static_cast<uint32_t>(id)) != ids.end() ? 1 : 0;
      }
      if (here == 0) continue;
      foveated += here * share(level.triangles, level.renderer_ids.size());
      levels.push_back(fmt::format("{} of level {}", here, level.level));
    }
    const double fullres = static_cast<double>(ids.size()) *
                           share(plan.full_triangles, static_cast<size_t>(plan.renderer_count));
    out += fmt::format(
        "  node {}: renderers {} ({}); {} files: foveated/ and fullres/renderer_NN.mwpart; about "
        "{} + {} LOD triangles\n",
        host, fmt::join(ids, ", "), fmt::join(levels, ", "), 2 * ids.size(),
        withCommas(static_cast<uint64_t>(std::llround(foveated))),
        withCommas(static_cast<uint64_t>(std::llround(fullres))));
  }
  return out;
}

}  // namespace metawall::prep

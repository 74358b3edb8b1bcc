#include "metawall/wall/viewers.h"

#include <algorithm>
#include <cmath>
#include <limits>

#include <fmt/format.h>

#include "metawall/wall/planner.h"
#include "metawall/wall/roles.h"

namespace metawall::wall {
namespace {

// The gaze the frame is drawn for: the prediction where stated made one, else the packet's.
ViewerGaze gazeOf(const v1::Snapshot& snapshot, const v1::DeviceState& device) {
  ViewerGaze v;
  v.device = device.device_id();
  v.gaze_x = device.packet().gaze_x();
  v.gaze_y = device.packet().gaze_y();
  for (const auto& predicted : snapshot.predicted()) {
    if (predicted.device_id() != device.device_id()) continue;
    v.gaze_x = predicted.gaze_x();
    v.gaze_y = predicted.gaze_y();
    break;
  }
  return v;
}

// `r` less `band` pixels on every side: what a viewport's band leaves (empty when nothing).
Rect interiorOf(const Rect& r, int band) {
  return Rect{r.x + band, r.y + band, r.width - 2 * band, r.height - 2 * band};
}

}  // namespace

std::vector<ViewerGaze> viewersOf(const v1::Snapshot& snapshot, const v1::Roles& roles,
                                  int max_viewers) {
  std::vector<ViewerGaze> viewers;
  const v1::DeviceState* first = driversOf(snapshot, roles).gaze;
  viewers.push_back(first != nullptr ? gazeOf(snapshot, *first) : ViewerGaze{});
  const auto limit = static_cast<size_t>(std::clamp(max_viewers, 1, kMaxViewers));
  const auto consider = [&](const v1::DeviceState& d) {
    if (viewers.size() >= limit || d.stale() || !carriesRole(d.packet(), Role::kGaze)) return;
    if (first != nullptr && d.device_id() == first->device_id()) return;
    for (const ViewerGaze& v : viewers) {
      if (v.device == d.device_id()) return;  // listed twice: the wall file refuses that
    }
    viewers.push_back(gazeOf(snapshot, d));
  };
  if (roles.viewers().empty()) {
    for (const auto& d : snapshot.devices()) consider(d);
  } else {
    for (const uint32_t id : roles.viewers()) {
      for (const auto& d : snapshot.devices()) {
        if (d.device_id() == id) consider(d);
      }
    }
  }
  return viewers;
}

core::Result<ViewerSplit> splitViewers(const WallGeometry& geometry, std::span<const int> scales,
                                       std::span<const double> fractions,
                                       std::span<const ViewerGaze> viewers, int renderer_count,
                                       int border_band_px, const ViewportWork& work) {
  if (viewers.empty()) return core::Error("no viewers");
  if (viewers.size() > static_cast<size_t>(kMaxViewers)) {
    return core::Error(fmt::format("{} viewers, at most {}", viewers.size(), kMaxViewers));
  }
  if (scales.size() != fractions.size() || scales.empty()) {
    return core::Error(
        fmt::format("{} levels but {} LOD fractions", scales.size(), fractions.size()));
  }
  const int levels = static_cast<int>(scales.size());
  if (renderer_count < levels) {
    return core::Error(
        fmt::format("{} renderers for {} levels: at least one per level", renderer_count, levels));
  }
  std::vector<std::vector<Viewport>> pyramids;
  for (const ViewerGaze& v : viewers) {
    pyramids.push_back(layoutPyramid(geometry, scales, v.gaze_x, v.gaze_y));
  }

  // Candidates in priority order (see ViewerSplit::groups).
  std::vector<std::pair<int, int>> candidates;  // (viewer, level)
  for (int k = 0; k < levels; ++k) candidates.emplace_back(0, k);
  for (int k = 0; k + 1 < levels; ++k) {
    for (int v = 1; v < static_cast<int>(viewers.size()); ++v) candidates.emplace_back(v, k);
  }

  ViewerSplit split;
  split.served.assign(viewers.size(), false);
  split.plane = geometry.planeRect();
  split.border_band_px = border_band_px;
  for (const auto& [v, k] : candidates) {
    const Viewport& vp = pyramids[static_cast<size_t>(v)][static_cast<size_t>(k)];
    const bool covered = std::any_of(split.groups.begin(), split.groups.end(), [&](auto& g) {
      return g.level <= k && interiorOf(g.viewport.rect, border_band_px * g.viewport.scale)
                                 .contains(interiorOf(vp.rect, border_band_px * vp.scale));
    });
    if (covered) {
      if (k == 0) split.served[static_cast<size_t>(v)] = true;
      continue;
    }
    if (static_cast<int>(split.groups.size()) >= renderer_count) {
      ++split.dropped_viewports;
      continue;
    }
    if (k == 0) split.served[static_cast<size_t>(v)] = true;
    split.groups.push_back(
        ViewerGroup{.viewer = v, .level = k, .viewport = vp, .renderer_ids = {}});
  }

  std::vector<double> loads;
  for (const ViewerGroup& g : split.groups) {
    const Rect finer =
        g.level > 0 ? pyramids[static_cast<size_t>(g.viewer)][static_cast<size_t>(g.level - 1)].rect
                    : Rect{};
    double w =
        work ? work(g.level, g.viewport.rect, finer) : fractions[static_cast<size_t>(g.level)];
    if (!(w > 0) || !std::isfinite(w)) w = std::numeric_limits<double>::min();
    loads.push_back(w);
  }
  auto counts = renderersPerLevel(loads, renderer_count);
  if (!counts) return counts.error();
  int next = 0;
  for (size_t i = 0; i < split.groups.size(); ++i) {
    for (int n = 0; n < (*counts)[i]; ++n) split.groups[i].renderer_ids.push_back(next++);
  }
  return split;
}

std::optional<ViewerAssignment> assignmentOf(const ViewerSplit& split, int renderer_id) {
  for (size_t i = 0; i < split.groups.size(); ++i) {
    const std::vector<int>& ids = split.groups[i].renderer_ids;
    if (ids.empty() || renderer_id < ids.front() || renderer_id > ids.back()) continue;
    return ViewerAssignment{.group = i,
                            .rank = static_cast<uint32_t>(renderer_id - ids.front()),
                            .count = static_cast<uint32_t>(ids.size())};
  }
  return std::nullopt;
}

std::vector<WinningViewport> winnersOver(const ViewerSplit& split, size_t group) {
  std::vector<WinningViewport> winners;
  const ViewerGroup& self = split.groups.at(group);
  for (size_t i = 0; i < split.groups.size(); ++i) {
    const ViewerGroup& g = split.groups[i];
    const bool finer = g.level < self.level;
    const bool earlier_same = g.level == self.level && i < group;
    if (!finer && !earlier_same) continue;
    if (intersect(g.viewport.rect, self.viewport.rect).empty()) continue;
    const Rect& r = g.viewport.rect;
    const Rect& p = split.plane;
    const int b = split.border_band_px * g.viewport.scale;
    const int x0 = r.x <= p.x ? r.x : r.x + b, y0 = r.y <= p.y ? r.y : r.y + b;
    const int x1 = r.right() >= p.right() ? r.right() : r.right() - b;
    const int y1 = r.bottom() >= p.bottom() ? r.bottom() : r.bottom() - b;
    winners.push_back(WinningViewport{r, g.viewport.scale, finer, {x0, y0, x1 - x0, y1 - y0}});
  }
  return winners;
}

ModelWork::ModelWork(std::vector<Probe> probes, std::vector<double> fractions)
    : probes_(std::move(probes)), fractions_(std::move(fractions)) {
  for (const Probe& p : probes_) total_ += p.triangles;
}

void ModelWork::project(const glm::dmat4& clip_from_model, const Rect& plane) {
  projected_.resize(probes_.size());
  for (size_t i = 0; i < probes_.size(); ++i) {
    const glm::dvec4 c = clip_from_model * glm::dvec4(probes_[i].centre, 1.0);
    if (!(c.w > 0)) {
      projected_[i] = glm::dvec2(std::numeric_limits<double>::quiet_NaN());
      continue;
    }
    // NDC to wall pixels: x right from the plane's left, y down from its top.
    projected_[i] = glm::dvec2(plane.x + (c.x / c.w + 1.0) * 0.5 * plane.width,
                               plane.y + (1.0 - c.y / c.w) * 0.5 * plane.height);
  }
}

double ModelWork::trianglesIn(const Rect& r) const {
  double sum = 0;
  for (size_t i = 0; i < projected_.size(); ++i) {
    const glm::dvec2 p = projected_[i];
    if (p.x >= r.x && p.x < r.right() && p.y >= r.y && p.y < r.bottom()) {
      sum += probes_[i].triangles;
    }
  }
  return sum;
}

ViewportWork ModelWork::viewportWork() const {
  if (probes_.empty()) return {};
  return [this](int level, const Rect& viewport, const Rect& finer) {
    const double ring = trianglesIn(viewport) - (finer.empty() ? 0.0 : trianglesIn(finer));
    return fractions_.at(static_cast<size_t>(level)) * (std::max(ring, 0.0) + 0.01 * total_);
  };
}

}  // namespace metawall::wall

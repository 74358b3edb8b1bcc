#include "metawall/wall/frame_view.h"

#include <algorithm>
#include <cassert>
#include <cmath>

#include <glm/geometric.hpp>
#include <glm/vec4.hpp>

#include "metawall/core/int_math.h"
#include "metawall/wall/roles.h"

namespace metawall::wall {
namespace {

// The margin around the bounding sphere, as a share of its radius: vertices lie inside the
// sphere, but float positions and the matrix product round, and a triangle clipped by a hair at
// the far plane would show as a hole.
constexpr double kDepthMargin = 0.01;
// The nearest near plane as a share of the far one: 1000:1 keeps a 24-bit depth buffer's
// resolution at the far plane to about 1e-4 of the distance, enough for a model that holds the
// eye (zoomed in far).
constexpr double kMinNearOverFar = 1e-3;

double sanitizeGaze(double gaze) {
  if (std::isnan(gaze)) return 0.5;
  return std::clamp(gaze, 0.0, 1.0);
}

bool finite(const glm::dvec3& v) {
  return std::isfinite(v.x) && std::isfinite(v.y) && std::isfinite(v.z);
}

}  // namespace

std::string_view viewModeName(ViewMode mode) {
  return mode == ViewMode::kFullres ? "fullres" : "foveated";
}

std::optional<ViewMode> parseViewMode(std::string_view name) {
  if (name == "foveated") return ViewMode::kFoveated;
  if (name == "fullres") return ViewMode::kFullres;
  return std::nullopt;
}

std::vector<std::string> viewModeNames() {
  return {std::string(viewModeName(ViewMode::kFoveated)),
          std::string(viewModeName(ViewMode::kFullres))};
}

ViewInput viewInputOf(const v1::Snapshot& snapshot, const v1::Roles& roles) {
  ViewInput in;
  const RoleDrivers drivers = driversOf(snapshot, roles);
  if (const v1::DeviceState* device = drivers.gaze) {
    const auto& p = device->packet();
    in.gaze_x = p.gaze_x();
    in.gaze_y = p.gaze_y();
    in.has_device = true;
    in.arrival_time_us = device->arrival_time_us();
    in.state_frame = p.frame();
    if (p.send_time_us() != 0) {
      in.send_time_us = core::addSaturating(p.send_time_us(), device->clock_offset_us());
    }
    // Where stated predicts the gaze device's gaze at the frame's swap, the frame is drawn there.
    for (const auto& predicted : snapshot.predicted()) {
      if (predicted.device_id() != device->device_id()) continue;
      in.gaze_x = predicted.gaze_x();
      in.gaze_y = predicted.gaze_y();
      break;
    }
  }
  if (const v1::DeviceState* device = drivers.orientation) {
    const auto& p = device->packet();
    in.axes.reserve(static_cast<size_t>(p.axes_size()));
    for (const auto& a : p.axes()) in.axes.push_back(Axis2{a.x(), a.y()});
    in.zoom = p.zoom();
  }
  if (const v1::DeviceState* device = drivers.head) {
    const auto& h = device->packet().head();
    const glm::dvec3 eye(h.x_m(), h.y_m(), h.z_m());
    if (finite(eye) && eye.z >= kMinEyeDistanceM && eye.z <= kMaxEyeDistanceM &&
        std::abs(eye.x) <= kMaxEyeDistanceM && std::abs(eye.y) <= kMaxEyeDistanceM) {
      in.eye_m = eye;
    }
  }
  return in;
}

ViewInput viewInputOf(const v1::Snapshot& snapshot) {
  return viewInputOf(snapshot, v1::Roles::default_instance());
}

FrameView computeFrameView(const FrameViewConfig& config, const ViewInput& input) {
  const WallGeometry& g = config.geometry;
  FrameView view;
  view.gaze_x_px = sanitizeGaze(input.gaze_x) * g.widthPx();
  view.gaze_y_px = sanitizeGaze(input.gaze_y) * g.heightPx();
  if (config.mode == ViewMode::kFullres) {
    view.viewports.push_back(Viewport{.level = 0, .scale = 1, .rect = g.planeRect()});
  } else {
    view.viewports = layoutPyramid(g, config.scales, input.gaze_x, input.gaze_y);
  }

  // The model's bounding sphere; a data set whose bounds are unusable still gets a view.
  glm::dvec3 lo = config.bounds.min, hi = config.bounds.max;
  if (!finite(lo) || !finite(hi) || lo.x > hi.x || lo.y > hi.y || lo.z > hi.z) {
    lo = glm::dvec3(-1.0);
    hi = glm::dvec3(1.0);
  }
  const glm::dvec3 centre = 0.5 * (lo + hi);
  double radius = 0.5 * glm::length(hi - lo);
  if (!(radius > 0.0) || !std::isfinite(radius)) radius = 1.0;

  if (input.axes.empty()) {
    view.hypervolume = HypervolumeView{};
  } else {
    view.hypervolume = hypervolumeView(input.axes);
  }
  // The eye moves, the model stays: eye coordinates are the wall's less the eye, so the model's
  // place for the default eye is moved by that eye less this one.
  view.eye_m = input.eye_m.value_or(defaultEye(g));
  const glm::dvec3 offset = view.eye_m - defaultEye(g);
  view.model_view = modelViewMatrix(view.hypervolume, input.zoom, centre, radius, g);
  view.model_view[3] -= glm::dvec4(offset, 0.0);

  // The sphere after the model-view: its centre maps by the matrix, its radius by the largest
  // column scale of the linear part (a rotation times a uniform scale: all three are equal).
  const glm::dvec4 c = view.model_view * glm::dvec4(centre, 1.0);
  const double s = std::max({glm::length(glm::dvec3(view.model_view[0])),
                             glm::length(glm::dvec3(view.model_view[1])),
                             glm::length(glm::dvec3(view.model_view[2]))});
  double eye_radius = radius * s;
  double distance = -c.z;  // along −z
  if (!std::isfinite(eye_radius) || !(eye_radius > 0.0)) eye_radius = 0.4 * g.height_m;
  if (!std::isfinite(distance)) distance = g.viewer_distance_m;
  double far_plane = distance + eye_radius * (1.0 + kDepthMargin);
  if (!(far_plane > 0.0)) far_plane = g.viewer_distance_m;  // behind the eye: nothing to see
  const double near_plane =
      std::max(distance - eye_radius * (1.0 + kDepthMargin), far_plane * kMinNearOverFar);
  view.near_plane = near_plane;
  view.far_plane = far_plane;
  return view;
}

LevelView levelView(const FrameViewConfig& config, const FrameView& view, int level) {
  assert(level >= 0 && static_cast<size_t>(level) < view.viewports.size());
  const WallGeometry& g = config.geometry;
  const Viewport& vp = view.viewports[static_cast<size_t>(level)];
  LevelView lv;
  lv.level = vp.level;
  lv.scale = vp.scale;
  lv.viewport_px = vp.rect;
  lv.frustum = subFrustum(g, vp.rect, view.near_plane, view.far_plane, view.eye_m);
  lv.wall_px = Rect{0, 0, g.widthPx(), g.heightPx()};
  if (vp.scale == 1) {
    lv.plane_frustum = wallFrustum(g, view.near_plane, view.far_plane, view.eye_m);
    lv.plane_width = g.widthPx();
    lv.plane_height = g.heightPx();
  }
  if (config.mode == ViewMode::kFullres) {
    lv.width = g.widthPx();
    lv.height = g.heightPx();
    return lv;
  }
  lv.width = g.tile_width_px;
  lv.height = g.tile_height_px;
  if (level > 0) {
    const Viewport& finer = view.viewports[static_cast<size_t>(level) - 1];
    lv.higher_level_px = finer.rect;
    lv.higher_scale = finer.scale;
    lv.border_band_px = std::max(0, config.border_band_px);
  }
  if (static_cast<size_t>(level) + 1 < view.viewports.size()) {
    lv.own_border_band_px = std::max(0, config.border_band_px);
  }
  return lv;
}

}  // namespace metawall::wall

#include "metawall/wall/head_frame.h"

#include <cmath>
#include <string>

#include <fmt/format.h>

#include "metawall/core/text.h"

namespace metawall::wall {

core::Result<HeadAxes> parseHeadAxes(std::string_view text) {
  HeadAxes axes;
  std::array<bool, 3> used{false, false, false};
  size_t at = 0;
  for (int i = 0; i < 3; ++i) {
    const size_t comma = text.find(',', at);
    if ((comma == std::string_view::npos) != (i == 2)) {
      return core::Error(fmt::format("\"{}\" is not three axes separated by commas", text));
    }
    std::string_view part =
        core::trim(text.substr(at, comma == std::string_view::npos ? text.npos : comma - at));
    at = comma + 1;
    double sign = 1.0;
    if (part.starts_with('-')) {
      sign = -1.0;
      part.remove_prefix(1);
    }
    const int axis = part == "x" ? 0 : part == "y" ? 1 : part == "z" ? 2 : -1;
    if (axis < 0) {
      return core::Error(
          fmt::format("axis {} is \"{}\": each is x, y or z, with an optional -", i + 1, part));
    }
    if (used[static_cast<size_t>(axis)]) {
      return core::Error(fmt::format("wall axis {} is named twice in \"{}\"", part, text));
    }
    used[static_cast<size_t>(axis)] = true;
    axes.wall_axis[static_cast<size_t>(i)] = axis;
    axes.sign[static_cast<size_t>(i)] = sign;
  }
  return axes;
}

core::Result<HeadTransform> headTransformOf(const v1::HeadFrame& frame) {
  HeadTransform t;
  const std::array<std::pair<double, const char*>, 3> origin{{{frame.origin_x_m(), "origin_x_m"},
                                                              {frame.origin_y_m(), "origin_y_m"},
                                                              {frame.origin_z_m(), "origin_z_m"}}};
  for (size_t i = 0; i < origin.size(); ++i) {
    if (!std::isfinite(origin[i].first) || std::abs(origin[i].first) > 1000.0) {
      return core::Error(fmt::format("head_frame.{}: {} is not a distance in metres (at most 1000)",
                                     origin[i].second, origin[i].first));
    }
    t.origin_m[static_cast<glm::length_t>(i)] = origin[i].first;
  }
  if (!frame.axes().empty()) {
    auto axes = parseHeadAxes(frame.axes());
    if (!axes) return core::Error("head_frame.axes: " + axes.error().message());
    t.axes = *axes;
  }
  return t;
}

glm::dvec3 toWallFrame(const HeadTransform& transform, const glm::dvec3& tracker_m) {
  glm::dvec3 wall = transform.origin_m;
  for (int i = 0; i < 3; ++i) {
    const auto k = static_cast<size_t>(i);
    wall[transform.axes.wall_axis[k]] += transform.axes.sign[k] * tracker_m[i];
  }
  return wall;
}

}  // namespace metawall::wall

// A head tracker's frame tied to the wall's (WallFile.head_frame): a tracker measures the head in
// its own axes and from its own origin; the wall's frame (HeadPose) has its origin at the centre
// of the pixel plane, x right, y up and z out of the wall towards the viewer, in metres. Pure.
#pragma once

#include <array>
#include <string_view>

#include <glm/vec3.hpp>

#include "metawall/core/result.h"
#include "metawall/v1/wall.pb.h"

namespace metawall::wall {

// Which wall axis (0 x, 1 y, 2 z) each tracker axis points along, and in which direction.
struct HeadAxes {
  std::array<int, 3> wall_axis{0, 1, 2};
  std::array<double, 3> sign{1.0, 1.0, 1.0};
};

// "x,y,z" (the same axes), "-x,z,y", ...: the wall axis of the tracker's x, y and z in turn, each
// "x", "y" or "z" with an optional "-", every wall axis once; spaces around the commas allowed.
// An error says what is wrong ("axis 2 is \"w\": each is x, y or z, with an optional -").
core::Result<HeadAxes> parseHeadAxes(std::string_view text);

struct HeadTransform {
  glm::dvec3 origin_m{0.0};  // the tracker's origin in the wall's frame
  HeadAxes axes;
};

// The transform of a wall file's head_frame (an empty axes string reads as "x,y,z"). An error
// names the field: "head_frame.axes: ..." or "head_frame.origin_x_m: nan is not a number".
core::Result<HeadTransform> headTransformOf(const v1::HeadFrame& frame);

// A point the tracker measured, in metres in its own frame, in the wall's frame.
glm::dvec3 toWallFrame(const HeadTransform& transform, const glm::dvec3& tracker_m);

}  // namespace metawall::wall

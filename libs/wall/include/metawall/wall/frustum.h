// Off-axis projection for a wall (docs/ARCHITECTURE.md "Projection"): one frustum spans the whole
// pixel plane, seen from the eye (on the normal through the plane's centre at viewer_distance_m,
// or where a head tracker puts it); a viewport uses the sub-frustum of its rectangle. Bezel
// pixels are part of the plane, so lines stay straight across bezels. Eye coordinates are
// OpenGL's: x right, y up, looking down −z, axes parallel to the wall's.
#pragma once

#include <glm/mat4x4.hpp>
#include <glm/vec3.hpp>

#include "metawall/wall/geometry.h"

namespace metawall::wall {

// The six glFrustum parameters: left/right/bottom/top are the edges of the window at the near
// plane in eye coordinates (the same unit as near_plane, typically metres); near_plane and
// far_plane are positive distances along −z.
struct Frustum {
  double left = 0, right = 0, bottom = 0, top = 0, near_plane = 0, far_plane = 0;

  // The perspective matrix glFrustum(left, right, bottom, top, near, far) multiplies by (clip z
  // from −w to w), column-major as GLM stores it. Precondition: left != right, bottom != top,
  // 0 < near_plane < far_plane.
  glm::dmat4 projection() const;

  bool operator==(const Frustum&) const = default;
};

// The frustum of the whole plane: the wall's physical rectangle scaled to the near plane by
// near_plane / viewer_distance_m; symmetric (left = −right, bottom = −top).
// Preconditions: validateGeometry(geometry) is ok, 0 < near_plane < far_plane.
Frustum wallFrustum(const WallGeometry& geometry, double near_plane, double far_plane);
// The same seen from `eye_m` (below); no longer symmetric where the eye is off the normal.
Frustum wallFrustum(const WallGeometry& geometry, double near_plane, double far_plane,
                    const glm::dvec3& eye_m);

// The off-axis sub-frustum of `viewport_px` (wall pixels, origin top-left, y down; it may extend
// beyond the wall, as the last levels' viewports do). Edges are computed from integer pixel
// columns and rows alone, so rectangles that share a pixel edge get bit-identical frustum edges,
// and the whole-plane rectangle gives exactly wallFrustum. Preconditions: as wallFrustum, and
// viewport_px not empty.
Frustum subFrustum(const WallGeometry& geometry, const Rect& viewport_px, double near_plane,
                   double far_plane);

// The same seen from `eye_m`, in the wall's frame (metres from the plane's centre, x right, y up,
// z towards the viewer; HeadPose): the plane's rectangle less the eye's x and y, scaled to the
// near plane by near_plane / eye_m.z. Edges stay functions of the integer pixel edges and the
// eye alone, so renderers with the same eye agree bit for bit; the eye (0, 0,
// viewer_distance_m) gives exactly subFrustum above. Precondition: as above, eye_m.z > 0.
Frustum subFrustum(const WallGeometry& geometry, const Rect& viewport_px, double near_plane,
                   double far_plane, const glm::dvec3& eye_m);

// The eye on the normal through the plane's centre at viewer_distance_m: (0, 0, distance).
glm::dvec3 defaultEye(const WallGeometry& geometry);

}  // namespace metawall::wall

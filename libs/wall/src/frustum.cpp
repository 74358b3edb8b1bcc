#include "metawall/wall/frustum.h"

#include <cassert>
#include <cstdint>

namespace metawall::wall {

glm::dmat4 Frustum::projection() const {
  assert(left != right && bottom != top && 0 < near_plane && near_plane < far_plane);
  const double w = right - left;
  const double h = top - bottom;
  const double d = far_plane - near_plane;
  glm::dmat4 m(0.0);  // m[column][row]
  m[0][0] = 2.0 * near_plane / w;
  m[1][1] = 2.0 * near_plane / h;
  m[2][0] = (right + left) / w;
  m[2][1] = (top + bottom) / h;
  m[2][2] = -(far_plane + near_plane) / d;
  m[2][3] = -1.0;
  m[3][2] = -2.0 * far_plane * near_plane / d;
  return m;
}

namespace {

// Near-plane coordinate of a pixel edge. `twice_offset` = 2·edge − extent is the edge's distance
// from the plane's centre in half pixels, an exact integer, so equal edges give equal doubles and,
// for an eye on the normal (eye_m = 0), the plane's two edges give exactly opposite ones.
double nearPlaneEdge(int64_t twice_offset, double pitch_m, double eye_m,
                     double near_over_distance) {
  return (static_cast<double>(twice_offset) * (0.5 * pitch_m) - eye_m) * near_over_distance;
}

}  // namespace

glm::dvec3 defaultEye(const WallGeometry& geometry) {
  return {0.0, 0.0, geometry.viewer_distance_m};
}

Frustum subFrustum(const WallGeometry& geometry, const Rect& viewport_px, double near_plane,
                   double far_plane) {
  return subFrustum(geometry, viewport_px, near_plane, far_plane, defaultEye(geometry));
}

Frustum subFrustum(const WallGeometry& geometry, const Rect& viewport_px, double near_plane,
                   double far_plane, const glm::dvec3& eye_m) {
  assert(!viewport_px.empty() && 0 < near_plane && near_plane < far_plane && eye_m.z > 0);
  const double k = near_plane / eye_m.z;
  const int64_t w = geometry.widthPx();
  const int64_t h = geometry.heightPx();
  const double px = geometry.pixelPitchXm();
  const double py = geometry.pixelPitchYm();
  const int64_t x0 = viewport_px.x, x1 = int64_t{viewport_px.x} + viewport_px.width;
  const int64_t y0 = viewport_px.y, y1 = int64_t{viewport_px.y} + viewport_px.height;
  // Wall rows grow downwards, eye y upwards: row y0 is the top edge.
  return Frustum{
      .left = nearPlaneEdge(2 * x0 - w, px, eye_m.x, k),
      .right = nearPlaneEdge(2 * x1 - w, px, eye_m.x, k),
      .bottom = nearPlaneEdge(h - 2 * y1, py, eye_m.y, k),
      .top = nearPlaneEdge(h - 2 * y0, py, eye_m.y, k),
      .near_plane = near_plane,
      .far_plane = far_plane,
  };
}

Frustum wallFrustum(const WallGeometry& geometry, double near_plane, double far_plane) {
  return subFrustum(geometry, geometry.planeRect(), near_plane, far_plane);
}

Frustum wallFrustum(const WallGeometry& geometry, double near_plane, double far_plane,
                    const glm::dvec3& eye_m) {
  return subFrustum(geometry, geometry.planeRect(), near_plane, far_plane, eye_m);
}

}  // namespace metawall::wall

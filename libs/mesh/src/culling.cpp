#include "metawall/mesh/culling.h"

#include <algorithm>
#include <cmath>

#include <glm/geometric.hpp>
#include <glm/matrix.hpp>

namespace metawall::mesh {

FrustumPlanes frustumPlanes(const glm::dmat4& m) {
  // Rows of the matrix (GLM is column-major: m[col][row]).
  auto row = [&](int r) { return glm::dvec4(m[0][r], m[1][r], m[2][r], m[3][r]); };
  const glm::dvec4 r0 = row(0), r1 = row(1), r2 = row(2), r3 = row(3);
  FrustumPlanes f;
  f.planes = {r3 + r0, r3 - r0, r3 + r1, r3 - r1, r3 + r2, r3 - r2};
  for (glm::dvec4& p : f.planes) {
    const double len = glm::length(glm::dvec3(p));
    if (len > 0) p /= len;
  }
  return f;
}

bool sphereOutside(const FrustumPlanes& frustum, const glm::dvec3& center, double radius) {
  for (const glm::dvec4& p : frustum.planes) {
    if (glm::dot(glm::dvec3(p), center) + p.w < -radius) return true;
  }
  return false;
}

bool boxOutside(const FrustumPlanes& frustum, const glm::dvec3& lo, const glm::dvec3& hi) {
  for (const glm::dvec4& p : frustum.planes) {
    // The box corner furthest along the plane's normal: if even that is outside, all are.
    const glm::dvec3 corner(p.x >= 0 ? hi.x : lo.x, p.y >= 0 ? hi.y : lo.y, p.z >= 0 ? hi.z : lo.z);
    if (glm::dot(glm::dvec3(p), corner) + p.w < 0) return true;
  }
  return false;
}

bool coneBackfacing(const glm::dvec3& apex, const glm::dvec3& axis, double cutoff,
                    const glm::dvec3& eye) {
  if (!(cutoff + kConeCullMargin < 1.0)) return false;  // also false for NaN
  const glm::dvec3 to_apex = apex - eye;
  const double dist = glm::length(to_apex);
  const double axis_len = glm::length(axis);
  if (!(dist > 0) || !(axis_len > 0)) return false;
  return glm::dot(to_apex, axis) / (dist * axis_len) >= cutoff + kConeCullMargin;
}

bool boxProjectsInside(const glm::dmat4& clip_from_model, const glm::dvec3& lo,
                       const glm::dvec3& hi, const NdcRect& rect) {
  for (int corner = 0; corner < 8; ++corner) {
    const glm::dvec4 p(corner & 1 ? hi.x : lo.x, corner & 2 ? hi.y : lo.y, corner & 4 ? hi.z : lo.z,
                       1.0);
    const glm::dvec4 c = clip_from_model * p;
    if (!(c.w > 0)) return false;
    const double x = c.x / c.w, y = c.y / c.w;
    if (!(x >= rect.x0 && x <= rect.x1 && y >= rect.y0 && y <= rect.y1)) return false;
  }
  return true;
}

bool clusterMasked(const ClusterRecord& c, const glm::dmat4& clip_from_model,
                   std::span<const NdcRect> masked) {
  return std::any_of(masked.begin(), masked.end(), [&](const NdcRect& r) {
    return boxProjectsInside(clip_from_model, glm::dvec3(c.bounds_min), glm::dvec3(c.bounds_max),
                             r);
  });
}

CullView makeCullView(const glm::dmat4& projection, const glm::dmat4& model_view) {
  CullView v;
  v.frustum = frustumPlanes(projection * model_view);
  v.eye = glm::dvec3(glm::inverse(model_view) * glm::dvec4(0.0, 0.0, 0.0, 1.0));
  return v;
}

bool clusterVisible(const ClusterRecord& c, const CullView& view) {
  if (sphereOutside(view.frustum, glm::dvec3(c.sphere_center), c.sphere_radius)) return false;
  if (boxOutside(view.frustum, glm::dvec3(c.bounds_min), glm::dvec3(c.bounds_max))) return false;
  if (view.cone_culling &&
      coneBackfacing(glm::dvec3(c.cone_apex), glm::dvec3(c.cone_axis), c.cone_cutoff, view.eye)) {
    return false;
  }
  return true;
}

CullResult cullClusters(std::span<const ClusterRecord> clusters, const CullView* view,
                        std::vector<TriangleRange>& ranges) {
  ranges.clear();
  CullResult result;
  for (const ClusterRecord& c : clusters) {
    if (c.triangle_count == 0) continue;
    if (view != nullptr && !clusterVisible(c, *view)) continue;
    ++result.clusters_visible;
    result.triangles_visible += c.triangle_count;
    if (!ranges.empty() &&
        ranges.back().first_triangle + ranges.back().triangle_count == c.first_triangle) {
      ranges.back().triangle_count += c.triangle_count;
    } else {
      ranges.push_back({c.first_triangle, c.triangle_count});
    }
  }
  return result;
}

}  // namespace metawall::mesh

// Cluster culling (docs/ARCHITECTURE.md "Culling"): which clusters of a partition can show in a
// viewport. A cluster is skipped when its bounds lie outside the viewport's sub-frustum or when its
// normal cone says every triangle faces away from the eye. Every test is conservative: a cluster
// that could put a front-facing fragment inside the frustum is always kept, so drawing only the
// kept clusters (with back faces culled by the rasterizer) gives the same image as drawing them
// all.
//
// Spaces: everything is in model units; the planes come from clip_from_model = projection ·
// model_view, so they are the frustum seen in model space. model_view must be a rigid motion times
// a uniform scale (what the hypervolume control yields) for the cone test to be meaningful.
// Pure; thread-safe.
#pragma once

#include <array>
#include <cstdint>
#include <span>
#include <vector>

#include <glm/mat4x4.hpp>
#include <glm/vec3.hpp>
#include <glm/vec4.hpp>

#include "metawall/mesh/partition_file.h"

namespace metawall::mesh {

// Six planes (a, b, c, d), normalized so that (a, b, c) has length 1; a point p is inside plane i
// when a·x + b·y + c·z + d >= 0. Order: left, right, bottom, top, near, far.
struct FrustumPlanes {
  std::array<glm::dvec4, 6> planes{};
};

// The planes of the clip volume −w <= x, y, z <= w of `clip_from_model` (Gribb & Hartmann),
// expressed in model space. Precondition: a perspective or orthographic matrix times an invertible
// model-view (no plane's normal is zero).
FrustumPlanes frustumPlanes(const glm::dmat4& clip_from_model);

// True when the sphere lies entirely outside at least one plane (so it cannot be visible).
bool sphereOutside(const FrustumPlanes& frustum, const glm::dvec3& center, double radius);

// True when the axis-aligned box [lo, hi] lies entirely outside at least one plane.
bool boxOutside(const FrustumPlanes& frustum, const glm::dvec3& lo, const glm::dvec3& hi);

// True when every triangle of a cluster with this normal cone faces away from `eye` (model
// space): dot(normalize(apex − eye), axis) >= cutoff + kConeCullMargin (meshoptimizer's apex test,
// with a margin against float rounding in the cone and in the rasterizer's facing). A cutoff of 1
// or more, a zero axis or an eye on the apex never culls.
inline constexpr double kConeCullMargin = 1e-3;
bool coneBackfacing(const glm::dvec3& apex, const glm::dvec3& axis, double cutoff,
                    const glm::dvec3& eye);

// A rectangle of normalized device coordinates: [x0, x1] x [y0, y1], y up.
struct NdcRect {
  double x0 = -1, y0 = -1, x1 = 1, y1 = 1;
};

// True when every corner of the box [lo, hi] lies in front of the eye (clip w > 0) and projects
// inside `rect`: then whatever the box holds can only cover pixels inside the rectangle (a
// projection maps the box's convex hull into the convex hull of its corners' images). A
// renderer skips such a cluster when the rectangle's pixels are stencilled out.
bool boxProjectsInside(const glm::dmat4& clip_from_model, const glm::dvec3& lo,
                       const glm::dvec3& hi, const NdcRect& rect);

// True when the cluster's box projects inside one of `masked` (boxProjectsInside): it can only
// cover stencilled-out pixels.
bool clusterMasked(const ClusterRecord& cluster, const glm::dmat4& clip_from_model,
                   std::span<const NdcRect> masked);

// The view a partition is culled for.
struct CullView {
  FrustumPlanes frustum;     // frustumPlanes(projection · model_view)
  glm::dvec3 eye{0.0};       // the eye in model space: inverse(model_view) · (0, 0, 0, 1)
  bool cone_culling = true;  // false: frustum tests only (e.g. when back faces are drawn)
};

// The view for `projection` and `model_view`. Precondition: model_view is invertible.
CullView makeCullView(const glm::dmat4& projection, const glm::dmat4& model_view);

// True when `cluster` can show in `view` (not outside the frustum by its sphere or its box, and
// not back-facing by its cone).
bool clusterVisible(const ClusterRecord& cluster, const CullView& view);

// A run of consecutive visible triangles: triangles [first_triangle, first_triangle + count).
struct TriangleRange {
  uint32_t first_triangle = 0;
  uint32_t triangle_count = 0;
};

struct CullResult {
  uint64_t clusters_visible = 0;
  uint64_t triangles_visible = 0;
};

// Tests every cluster and appends the visible clusters' triangles to `ranges` (cleared first),
// merging clusters that are adjacent in triangle order into one range, so a renderer draws them
// with one glMultiDrawElements. With a null view (cull == false) every cluster is kept.
// Allocates only when `ranges` must grow.
CullResult cullClusters(std::span<const ClusterRecord> clusters, const CullView* view,
                        std::vector<TriangleRange>& ranges);

}  // namespace metawall::mesh

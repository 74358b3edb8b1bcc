// The cluster LOD hierarchy (docs/ARCHITECTURE.md, "Cluster LOD"): a level-of-detail mesh whose
// detail is chosen per cluster and per frame, so that a renderer's cost follows the pixels it
// covers rather than the triangles of a fixed LOD.
//
// Built once by metawall-prep from a level's LOD mesh:
//   1. the mesh is cut into clusters of at most `cluster_triangles` connected triangles (depth 0,
//      error 0: the LOD's own triangles, so a cut of depth 0 alone is the exact LOD);
//   2. neighbouring clusters (those sharing the most vertices) are grouped, up to
//      kLodGroupClusters at a time; each group is simplified to about half its triangles with
//      its border locked (meshopt_simplify with meshopt_SimplifyLockBorder), so the simplified
//      group meets its neighbours along exactly the same edges as before;
//   3. the simplified group is cut into new clusters (depth + 1), and 2-3 repeat until one
//      cluster is left or no group can be simplified further.
// Every cluster carries two LodBounds: `self`, the group it came out of (its own error), and
// `parent`, the group it went into (the error of what replaces it). Group bounds enclose their
// members' and group errors are at least their members', so errors grow towards the root.
//
// The cut for a view: a cluster is drawn when its own projected error is at most tau pixels and
// its parent's is above. Both sides of a group test the same stored bound, so a group is drawn
// either before or after its simplification, never both or neither: the cut covers the surface
// once, and locked borders make it crack-free. The test needs nothing but the cluster itself, so
// renderers holding disjoint shares agree on the cut without talking to each other.
//
// Pure, deterministic (the same mesh gives the same hierarchy for any thread count).
#pragma once

#include <cstdint>
#include <span>
#include <vector>

#include <glm/vec3.hpp>

#include "metawall/core/result.h"
#include "metawall/mesh/culling.h"
#include "metawall/mesh/marching_cubes.h"
#include "metawall/mesh/partition_file.h"
#include "metawall/mesh/partitioner.h"
#include "metawall/mesh/triangle_mesh.h"

namespace metawall::mesh {

// The largest cluster of a hierarchy, in triangles.
inline constexpr uint32_t kMaxLodClusterTriangles = 128;
// Clusters per group that is simplified as one.
inline constexpr uint32_t kLodGroupClusters = 8;

// One cluster of a hierarchy: triangles [first_triangle, first_triangle + triangle_count) of
// ClusterHierarchy::indices.
struct HierarchyCluster {
  uint32_t first_triangle = 0;
  uint32_t triangle_count = 0;
  uint32_t depth = 0;
  LodBound self;
  LodBound parent{glm::vec3(0.0f), 0.0f, kRootLodError};
};

struct ClusterHierarchy {
  // 3 per triangle, cluster after cluster, indices into the vertices of the mesh the hierarchy
  // was built from (simplification only picks among them).
  std::vector<uint32_t> indices;
  // Depth-major: every cluster of depth d comes before those of depth d + 1.
  std::vector<HierarchyCluster> clusters;
  // Triangles per depth; depth 0 is the mesh itself.
  std::vector<uint64_t> depth_triangles;

  uint64_t triangleCount() const { return indices.size() / 3; }
};

struct HierarchyOptions {
  // Triangles per cluster, 1..kMaxLodClusterTriangles. A multiple of 4 cuts the mesh into
  // connected clusters (meshopt_buildMeshlets); any other size takes runs of that many
  // triangles in Morton order, the partitioner's clusters (1 is the paper's per-triangle rule;
  // its groups of 8 neighbouring triangles simplify little, so the hierarchy has many small
  // clusters).
  uint32_t cluster_triangles = kMaxLodClusterTriangles;
  // Also count shading in a group's error: where a simplification removes a vertex whose normal
  // turns visibly from its nearest kept vertex's, the distance between them (the size of the
  // lit detail that went), times this weight, bounds the error too, so the cut keeps such detail
  // until it is below tau / weight on the screen. Geometric error alone lets the terraces of a
  // marching-cubes surface, far less than a pixel high but clearly lit, vanish at tau 0.5 (a
  // close-up then differs from the exact mesh by up to 30 dB of PSNR); the weight trades that
  // against triangles (1 keeps lit detail down to half a pixel at tau 0.5, about four times the
  // triangles of 0.25, which keeps it down to two pixels). metawall-prep uses it for level 0 (the
  // fovea, and the fullres layout), where the eye sees every pixel, and not for the periphery.
  // 0: geometric error only. Needs one normal per vertex (nothing is added without).
  float shading_weight = 0.25f;
  // Worker threads; 0: one per hardware thread.
  unsigned threads = 0;
  // Called from the calling thread with the share of the passes done (non-decreasing, ends at 1).
  ProgressFn progress;
};

// Builds the hierarchy of `mesh` (positions and indices are read; normals are not needed).
// Memory: about twice the mesh's index buffer for the result, plus per-pass scratch of a few
// tens of bytes per triangle. Errors: an empty mesh, an index out of range, a cluster size
// outside 1..kMaxLodClusterTriangles, 2^32 or more triangles. Throws std::bad_alloc when memory
// runs out.
core::Result<ClusterHierarchy> buildClusterHierarchy(const TriangleMesh& mesh,
                                                     const HierarchyOptions& options);

// Deals the hierarchy over `renderer_count` renderers and returns exactly that many partitions:
// the clusters of each depth, in Morton order of their centres, are dealt round-robin (the
// paper's "cluster i goes to renderer i mod m", per depth, the count carrying on from one depth
// to the next), so every renderer's share of any cut is spread over the whole model. Each
// partition's mesh holds only the vertices its triangles use (positions and normals from `mesh`,
// which must have one normal per vertex); its clusters keep their depth and bounds, and culling
// bounds (box, sphere, normal cone) are computed on the partition's own triangles.
// source_triangles is left empty (triangles above depth 0 are not the mesh's).
// Errors: renderer_count 0, a mesh without normals, a hierarchy whose indices do not fit `mesh`.
core::Result<std::vector<Partition>> dealHierarchy(const TriangleMesh& mesh,
                                                   const ClusterHierarchy& hierarchy,
                                                   uint32_t renderer_count);

// What the cut needs to know about a view, in model space.
struct LodView {
  glm::dvec3 eye{0.0};  // the eye in model space
  // Pixels of the level per unit of lateral extent at unit distance: width_px * near /
  // (right - left) of the viewport's frustum (the larger of the x and y figures). A model-view
  // with a uniform scale leaves error / distance unchanged, so no scale enters here.
  double projection_scale = 0;
  // Distances are clamped to at least this (the near plane in model units), so a sphere around
  // the eye projects to a finite error.
  double min_distance = 1e-6;
};

// The error of `bound` in pixels: error * projection_scale at the distance from the eye to the
// sphere's nearest point. Monotone: a sphere that encloses another with an error at least as
// large projects to at least as much.
double projectedErrorPx(const LodBound& bound, const LodView& view);
double projectedErrorPx(const glm::vec3& center, float radius, float error, const LodView& view);

// True when the cluster is part of the cut for tau_px (> 0): its own projected error is at
// most tau_px and its parent's is above it.
bool lodSelected(const ClusterRecord& cluster, const LodView& view, double tau_px);

// The triangle budget's tau ladder: tau_px · kBudgetTauStep^k for k = 0 .. kBudgetTauSteps, so
// each rung cuts a cut's triangles to about 0.71 of the last and the last to about 1/256.
inline constexpr double kBudgetTauStep = 1.189207115002721;  // 2^(1/4)
inline constexpr int kBudgetTauSteps = 32;

struct BudgetCut {
  double tau_px = 0;                // the rung chosen
  double estimated_triangles = 0;   // the sample's estimate of the level's cut at it, in view
  double unbudgeted_triangles = 0;  // the same at tau_px itself (rung 0)
};

// The finest rung of the ladder above whose cut, estimated from a level sample (LevelSample:
// `weight` times the triangles of the sampled clusters that are in the cut, visible in `cull`
// and not inside any of `masked`, projected with clip_from_model), has at most
// budget_triangles; the last rung when none has. A budget <= 0 or an empty sample: tau_px.
// Every renderer of a level holds the same sample, so for the same view and budget they all get
// the same rung, and their shares join into one crack-free cut. O(sample), pure.
BudgetCut budgetCut(std::span<const ClusterRecord> sample, uint32_t weight, const CullView& cull,
                    const LodView& lod, const glm::dmat4& clip_from_model,
                    std::span<const NdcRect> masked, double tau_px, double budget_triangles);

}  // namespace metawall::mesh

// Partitioning of one level's LOD over the level's renderers (docs/ARCHITECTURE.md,
// "Partitioning"): the triangles are sorted along the Morton curve, cut into clusters of
// consecutive triangles and the clusters are dealt round-robin, so every renderer's share is spread
// over the whole model (balanced wherever the viewer looks) while each cluster stays compact enough
// to cull
// ("Culling"). No node ever holds more than its partition.
#pragma once

#include <cstdint>
#include <vector>

#include <glm/vec3.hpp>

#include "metawall/core/result.h"
#include "metawall/mesh/triangle_mesh.h"

namespace metawall::mesh {

// meshoptimizer's limit on the triangles of one cluster (meshopt_computeClusterBounds).
inline constexpr uint32_t kMaxClusterTriangles = 512;

// The error bound of one node of a cluster LOD hierarchy (cluster_lod.h): a sphere and the
// geometric error, model units, of the group of clusters the node stands for. A renderer projects
// the error at the sphere's nearest point to the eye to get the error in pixels.
struct LodBound {
  glm::vec3 center{0.0f};
  float radius = 0.0f;
  float error = 0.0f;
};

// The error of a cluster that nothing replaces: larger than any projected threshold, and finite
// (every float of a partition file is).
inline constexpr float kRootLodError = 3.0e38f;

// A run of consecutive triangles of a Partition, with the bounds a renderer culls it by. All
// positions are in model units, in the same space as the partition's vertices.
struct Cluster {
  // Triangles [first_triangle, first_triangle + triangle_count) of Partition::mesh.
  uint32_t first_triangle = 0;
  uint32_t triangle_count = 0;
  // Axis-aligned box of the cluster's vertices.
  Bounds bounds;
  // Bounding sphere of the cluster's vertices (meshopt_computeClusterBounds).
  glm::vec3 sphere_center{0.0f};
  float sphere_radius = 0.0f;
  // Normal cone (meshopt_computeClusterBounds): with a perspective camera at `eye`, the whole
  // cluster faces away when dot(normalize(cone_apex - eye), cone_axis) >= cone_cutoff.
  // cone_cutoff 1 means no cone culling is possible (normals spread over more than a hemisphere,
  // or only degenerate triangles); cone_axis is then meaningless.
  glm::vec3 cone_apex{0.0f};
  glm::vec3 cone_axis{0.0f};
  float cone_cutoff = 1.0f;
  // Its place in the cluster LOD hierarchy (cluster_lod.h): depth 0 holds the LOD's own
  // triangles; `self` bounds the error of this cluster's simplification (error 0 at depth 0),
  // `parent` that of the group it was simplified into (kRootLodError when nothing replaces it).
  // A flat partition (dealPartitions) is all depth 0 with root parents: every cut draws it whole.
  uint32_t depth = 0;
  LodBound self;
  LodBound parent{glm::vec3(0.0f), 0.0f, kRootLodError};
};

// The share of one level's LOD that one renderer owns.
struct Partition {
  // Compact mesh: only the vertices this partition's triangles use, ordered by first use;
  // positions and normals copied from the LOD. Triangles are in Morton order, cluster by cluster.
  TriangleMesh mesh;
  // Clusters in triangle order; together they cover mesh's triangles exactly once.
  std::vector<Cluster> clusters;
  // source_triangles[i] is the index in the LOD of this partition's triangle i (its corners are
  // the LOD triangle's corners, in the same order).
  std::vector<uint32_t> source_triangles;
};

// Fills the culling bounds of `cluster` (box, sphere, normal cone) from its triangles of `mesh`,
// whose range is set: at most kMaxClusterTriangles, indices valid. Leaves its LOD fields alone.
void computeClusterBounds(const TriangleMesh& mesh, Cluster& cluster);

// Deals `lod` to `renderer_count` renderers and returns exactly renderer_count partitions;
// partition r belongs to renderer r of the level. The LOD's triangles are sorted with
// mortonOrderTriangles, cut into clusters of `cluster_size` consecutive triangles (the last may
// be shorter) and cluster i goes to renderer i mod renderer_count. cluster_size 1 is exactly the
// paper's "triangle i goes to renderer i mod m" (in Morton order). Renderers' triangle counts
// therefore differ by at most cluster_size; a renderer gets an empty partition when there are
// fewer clusters than renderers. The output is a deterministic function of the arguments.
//
// Errors (nothing is returned then): renderer_count 0; cluster_size 0 or above
// kMaxClusterTriangles; lod without one normal per vertex; an index count that is not a multiple
// of 3; an index >= lod.vertexCount(); 2^32 or more triangles. Positions must be finite (the
// TriangleMesh contract; not checked here, writePartitionFile refuses them).
//
// Uses up to core::hardwareThreads() threads: for the Morton sort, then one partition at a time
// per thread (core::parallelFor). Scratch memory is about 24 bytes per LOD triangle plus 4 bytes
// per LOD vertex per thread. About 3 s for 9M triangles over 10 renderers on 2 cores. The caller
// keeps ownership of lod, which is only read. Throws std::bad_alloc when memory runs out.
core::Result<std::vector<Partition>> dealPartitions(const TriangleMesh& lod,
                                                    uint32_t renderer_count, uint32_t cluster_size);

}  // namespace metawall::mesh

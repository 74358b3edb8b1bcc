#include "metawall/mesh/partitioner.h"

#include <algorithm>
#include <limits>
#include <optional>
#include <string>
#include <utility>

#include <fmt/format.h>
#include <meshoptimizer.h>
#include <glm/common.hpp>

#include "metawall/core/parallel_for.h"
#include "metawall/mesh/morton.h"

namespace metawall::mesh {
namespace {

core::Status validateArguments(const TriangleMesh& lod, uint32_t renderer_count,
                               uint32_t cluster_size) {
  if (renderer_count == 0) return core::Error("renderer_count must be >= 1, got 0");
  if (cluster_size == 0 || cluster_size > kMaxClusterTriangles) {
    return core::Error(
        fmt::format("cluster_size must be in 1..{} (meshoptimizer's cluster limit), got {}",
                    kMaxClusterTriangles, cluster_size));
  }
  if (lod.normals.empty() && !lod.positions.empty()) {
    return core::Error("mesh has no normals (computeVertexNormals fills them)");
  }
  if (lod.normals.size() != lod.positions.size()) {
    return core::Error(fmt::format("mesh has {} normals for {} vertices", lod.normals.size(),
                                   lod.positions.size()));
  }
  if (lod.hasColors() && lod.colors.size() != lod.positions.size()) {
    return core::Error(fmt::format("mesh has {} colours for {} vertices", lod.colors.size(),
                                   lod.positions.size()));
  }
  if (lod.indices.size() % 3 != 0) {
    return core::Error(fmt::format("mesh has {} indices, not a multiple of 3", lod.indices.size()));
  }
  if (lod.triangleCount() > std::numeric_limits<uint32_t>::max()) {
    return core::Error(fmt::format("mesh has {} triangles, at most 2^32 - 1 can be partitioned",
                                   lod.triangleCount()));
  }
  const size_t vertex_count = lod.positions.size();
  // Branch-free maximum first: the common case (all valid) costs one pass without a branch that
  // depends on the data; the slow search for the culprit runs only on failure.
  uint32_t max_index = 0;
  for (uint32_t index : lod.indices) max_index = std::max(max_index, index);
  if (!lod.indices.empty() && max_index >= vertex_count) {
    for (size_t i = 0; i < lod.indices.size(); ++i) {
      if (lod.indices[i] >= vertex_count) {
        return core::Error(fmt::format("triangle {} has vertex index {}, mesh has {} vertices",
                                       i / 3, lod.indices[i], vertex_count));
      }
    }
  }
  return {};
}

}  // namespace

void computeClusterBounds(const TriangleMesh& mesh, Cluster& cluster) {
  const uint32_t* indices = mesh.indices.data() + size_t{3} * cluster.first_triangle;
  const size_t index_count = size_t{3} * cluster.triangle_count;

  cluster.bounds.min = cluster.bounds.max = mesh.positions[indices[0]];
  for (size_t i = 1; i < index_count; ++i) {
    const glm::vec3 p = mesh.positions[indices[i]];
    cluster.bounds.min = glm::min(cluster.bounds.min, p);
    cluster.bounds.max = glm::max(cluster.bounds.max, p);
  }

  const meshopt_Bounds b = meshopt_computeClusterBounds(indices, index_count, &mesh.positions[0].x,
                                                        mesh.positions.size(), sizeof(glm::vec3));
  cluster.sphere_center = glm::vec3(b.center[0], b.center[1], b.center[2]);
  cluster.sphere_radius = b.radius;
  cluster.cone_apex = glm::vec3(b.cone_apex[0], b.cone_apex[1], b.cone_apex[2]);
  cluster.cone_axis = glm::vec3(b.cone_axis[0], b.cone_axis[1], b.cone_axis[2]);
  cluster.cone_cutoff = b.cone_cutoff;
}

namespace {

// Scratch of one worker thread, reused from partition to partition.
struct Scratch {
  explicit Scratch(size_t lod_vertices) : remap(lod_vertices, kUnused) {}
  static constexpr uint32_t kUnused = ~0u;
  std::vector<uint32_t> remap;  // LOD vertex -> partition vertex, kUnused outside a build
  std::vector<uint32_t> used;   // LOD vertices of the partition, in first-use order
};

// Builds renderer r's partition from the Morton order.
Partition buildPartition(const TriangleMesh& lod, const std::vector<uint32_t>& order,
                         uint32_t renderer, uint32_t renderer_count, uint32_t cluster_size,
                         Scratch& scratch) {
  const size_t triangle_count = order.size();
  const size_t cluster_count = (triangle_count + cluster_size - 1) / cluster_size;
  Partition part;
  if (renderer >= cluster_count) return part;

  // Clusters renderer, renderer + m, renderer + 2m, ...; all full except possibly the LOD's last.
  const size_t my_clusters = (cluster_count - 1 - renderer) / renderer_count + 1;
  const size_t last_cluster = renderer + (my_clusters - 1) * renderer_count;
  const size_t my_triangles =
      (my_clusters - 1) * cluster_size +
      std::min<size_t>(cluster_size, triangle_count - last_cluster * cluster_size);

  // Compact vertex buffer in first-use order: the order meshopt_optimizeVertexFetch gives, and
  // cache-friendly for the renderer since the triangles are in Morton order. Done by hand
  // because meshoptimizer's remap makes a pass over all LOD vertices for every partition.
  std::vector<uint32_t>& remap = scratch.remap;
  std::vector<uint32_t>& used = scratch.used;
  used.clear();
  part.source_triangles.reserve(my_triangles);
  part.mesh.indices.reserve(3 * my_triangles);
  part.clusters.reserve(my_clusters);
  for (size_t k = renderer; k < cluster_count; k += renderer_count) {
    const size_t begin = k * cluster_size;
    const size_t end = std::min(begin + cluster_size, triangle_count);
    Cluster cluster;
    cluster.first_triangle = static_cast<uint32_t>(part.source_triangles.size());
    cluster.triangle_count = static_cast<uint32_t>(end - begin);
    part.clusters.push_back(cluster);
    for (size_t i = begin; i < end; ++i) {
      const uint32_t t = order[i];
      part.source_triangles.push_back(t);
      for (size_t c = 0; c < 3; ++c) {
        const uint32_t global = lod.indices[size_t{3} * t + c];
        uint32_t& local = remap[global];
        if (local == Scratch::kUnused) {
          local = static_cast<uint32_t>(used.size());
          used.push_back(global);
        }
        part.mesh.indices.push_back(local);
      }
    }
  }
  part.mesh.positions.reserve(used.size());
  part.mesh.normals.reserve(used.size());
  for (uint32_t global : used) {
    part.mesh.positions.push_back(lod.positions[global]);
    part.mesh.normals.push_back(lod.normals[global]);
    if (lod.hasColors()) part.mesh.colors.push_back(lod.colors[global]);
    remap[global] = Scratch::kUnused;  // leave the scratch clean for the next partition
  }

  for (Cluster& cluster : part.clusters) computeClusterBounds(part.mesh, cluster);
  return part;
}

}  // namespace

core::Result<std::vector<Partition>> dealPartitions(const TriangleMesh& lod,
                                                    uint32_t renderer_count,
                                                    uint32_t cluster_size) {
  if (auto ok = validateArguments(lod, renderer_count, cluster_size); !ok) {
    return ok.error().context("dealPartitions");
  }
  const std::vector<uint32_t> order = mortonOrderTriangles(lod);

  std::vector<Partition> partitions(renderer_count);
  const unsigned threads = std::min(core::hardwareThreads(), renderer_count);
  // One scratch per thread, made by the thread on its first partition. std::bad_alloc in a
  // thread reaches the caller through parallelFor.
  std::vector<std::optional<Scratch>> scratch(threads);
  core::parallelFor(renderer_count, threads, [&](size_t r, unsigned worker) {
    if (!scratch[worker]) scratch[worker].emplace(lod.positions.size());
    partitions[r] = buildPartition(lod, order, static_cast<uint32_t>(r), renderer_count,
                                   cluster_size, *scratch[worker]);
  });
  return partitions;
}

}  // namespace metawall::mesh

#include "metawall/mesh/partitioner.h"

#include <algorithm>
#include <atomic>
#include <exception>
#include <limits>
#include <mutex>
#include <string>
#include <system_error>
#include <thread>
#include <utility>

#include <fmt/format.h>
#include <glm/common.hpp>
#include <meshoptimizer.h>

#include "metawall/mesh/morton.h"

namespace metawall::mesh {
namespace {

core::Status validateArguments(const TriangleMesh& lod, uint32_t renderer_count,
                               uint32_t cluster_size) {
  if (renderer_count == 0) return core::Error("renderer_count must be >= 1, got 0");
  if (cluster_size == 0 || cluster_size > kMaxClusterTriangles) {
    return core::Error(fmt::format("cluster_size must be in 1..{} (meshoptimizer's cluster limit), got {}",
                                   kMaxClusterTriangles, cluster_size));
  }
  if (lod.normals.empty() && !lod.positions.empty()) {
    return core::Error("mesh has no normals (computeVertexNormals fills them)");
  }
  if (lod.normals.size() != lod.positions.size()) {
    return core::Error(fmt::format("mesh has {} normals for {} vertices", lod.normals.size(),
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
        return core::Error(fmt::format("triangle {} has vertex index {}, mesh has {} vertices", i / 3,
                                       lod.indices[i], vertex_count));
      }
    }
  }
  return {};
}

Cluster makeCluster(const TriangleMesh& mesh, uint32_t first_triangle, uint32_t triangle_count) {
  Cluster cluster;
  cluster.first_triangle = first_triangle;
  cluster.triangle_count = triangle_count;
  const uint32_t* indices = mesh.indices.data() + size_t{3} * first_triangle;
  const size_t index_count = size_t{3} * triangle_count;

  cluster.bounds.min = cluster.bounds.max = mesh.positions[indices[0]];
  for (size_t i = 1; i < index_count; ++i) {
    const glm::vec3 p = mesh.positions[indices[i]];
    cluster.bounds.min = glm::min(cluster.bounds.min, p);
    cluster.bounds.max = glm::max(cluster.bounds.max, p);
  }

  const meshopt_Bounds b =
      meshopt_computeClusterBounds(indices, index_count, &mesh.positions[0].x,
                                   mesh.positions.size(), sizeof(glm::vec3));
  cluster.sphere_center = glm::vec3(b.center[0], b.center[1], b.center[2]);
  cluster.sphere_radius = b.radius;
  cluster.cone_apex = glm::vec3(b.cone_apex[0], b.cone_apex[1], b.cone_apex[2]);
  cluster.cone_axis = glm::vec3(b.cone_axis[0], b.cone_axis[1], b.cone_axis[2]);
  cluster.cone_cutoff = b.cone_cutoff;
  return cluster;
}

// Builds renderer r's partition from the Morton order. `remap` is scratch of lod.vertexCount()
// entries owned by the calling thread.
Partition buildPartition(const TriangleMesh& lod, const std::vector<uint32_t>& order,
                         uint32_t renderer, uint32_t renderer_count, uint32_t cluster_size,
                         std::vector<uint32_t>& remap) {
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

  part.source_triangles.resize(my_triangles);
  part.mesh.indices.resize(3 * my_triangles);
  part.clusters.reserve(my_clusters);
  std::vector<std::pair<uint32_t, uint32_t>> ranges;  // (first, count) in the partition
  ranges.reserve(my_clusters);
  size_t out = 0;
  for (size_t k = renderer; k < cluster_count; k += renderer_count) {
    const size_t begin = k * cluster_size;
    const size_t end = std::min(begin + cluster_size, triangle_count);
    ranges.emplace_back(static_cast<uint32_t>(out), static_cast<uint32_t>(end - begin));
    for (size_t i = begin; i < end; ++i, ++out) {
      const uint32_t t = order[i];
      part.source_triangles[out] = t;
      const uint32_t* corners = &lod.indices[size_t{3} * t];
      part.mesh.indices[3 * out] = corners[0];
      part.mesh.indices[3 * out + 1] = corners[1];
      part.mesh.indices[3 * out + 2] = corners[2];
    }
  }

  // Compact vertex buffer in first-use order (the partition's triangles are in Morton order, so
  // this is also a cache-friendly order for the renderer's vertex fetch).
  auto& indices = part.mesh.indices;
  const size_t vertex_count =
      meshopt_optimizeVertexFetchRemap(remap.data(), indices.data(), indices.size(), remap.size());
  meshopt_remapIndexBuffer(indices.data(), indices.data(), indices.size(), remap.data());
  part.mesh.positions.resize(vertex_count);
  part.mesh.normals.resize(vertex_count);
  meshopt_remapVertexBuffer(part.mesh.positions.data(), lod.positions.data(), lod.positions.size(),
                            sizeof(glm::vec3), remap.data());
  meshopt_remapVertexBuffer(part.mesh.normals.data(), lod.normals.data(), lod.normals.size(),
                            sizeof(glm::vec3), remap.data());

  for (const auto& [first, count] : ranges) part.clusters.push_back(makeCluster(part.mesh, first, count));
  return part;
}

}  // namespace

core::Result<std::vector<Partition>> dealPartitions(const TriangleMesh& lod, uint32_t renderer_count,
                                                    uint32_t cluster_size) {
  if (auto ok = validateArguments(lod, renderer_count, cluster_size); !ok) {
    return ok.error().context("dealPartitions");
  }
  const std::vector<uint32_t> order = mortonOrderTriangles(lod);

  std::vector<Partition> partitions(renderer_count);
  const unsigned threads = std::clamp(std::thread::hardware_concurrency(), 1u, renderer_count);
  std::atomic<uint32_t> next{0};
  std::exception_ptr failure;
  std::mutex failure_mutex;
  auto work = [&] {
    try {
      std::vector<uint32_t> remap(lod.positions.size());
      for (uint32_t r = next++; r < renderer_count; r = next++) {
        partitions[r] = buildPartition(lod, order, r, renderer_count, cluster_size, remap);
      }
    } catch (...) {  // std::bad_alloc: hand it to the caller's thread instead of terminating
      std::lock_guard lock(failure_mutex);
      if (!failure) failure = std::current_exception();
      next = renderer_count;
    }
  };
  std::vector<std::thread> pool;
  for (unsigned i = 1; i < threads; ++i) {
    try {
      pool.emplace_back(work);
    } catch (const std::system_error&) {
      break;  // no more threads to be had: the ones running (and this one) share the work
    }
  }
  work();
  for (auto& t : pool) t.join();
  if (failure) std::rethrow_exception(failure);
  return partitions;
}

}  // namespace metawall::mesh

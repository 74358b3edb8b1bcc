#include "metawall/mesh/cluster_lod.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <limits>
#include <utility>

#include <fmt/format.h>
#include <meshoptimizer.h>
#include <glm/common.hpp>
#include <glm/geometric.hpp>

#include "metawall/core/parallel_for.h"
#include "metawall/mesh/morton.h"

namespace metawall::mesh {
namespace {

// A group whose simplification keeps more than this share of its triangles is stuck (its
// border, or its topology, leaves nothing to collapse); its clusters get one more chance in the
// next pass's grouping and become roots after that.
constexpr double kStuckRatio = 0.85;
constexpr uint8_t kStuckPasses = 2;
// Triangles per chunk when the mesh is first cut into clusters: the meshlet builder works on a
// compact copy of each chunk (its cost grows with the vertex buffer it is given).
constexpr size_t kChunkTriangles = 1u << 14;

using core::parallelFor;

// A compact copy of some triangles: local vertices in first-use order and local indices.
struct LocalMesh {
  std::vector<uint32_t> global;  // local vertex -> mesh vertex
  std::vector<glm::vec3> positions;
  std::vector<uint32_t> indices;
};

// Fills `local` from `indices` (mesh vertex ids). `remap` has one entry per mesh vertex, all
// ~0u, and is left that way.
void makeLocal(std::span<const uint32_t> indices, const TriangleMesh& mesh,
               std::vector<uint32_t>& remap, LocalMesh& local) {
  local.global.clear();
  local.positions.clear();
  local.indices.clear();
  local.indices.reserve(indices.size());
  for (uint32_t v : indices) {
    uint32_t& l = remap[v];
    if (l == ~0u) {
      l = static_cast<uint32_t>(local.global.size());
      local.global.push_back(v);
      local.positions.push_back(mesh.positions[v]);
    }
    local.indices.push_back(l);
  }
  for (uint32_t v : local.global) remap[v] = ~0u;
}

// Cuts the local triangles into connected clusters of at most max_triangles (runs in their order
// for a size that is not a multiple of 4), appending each cluster's triangles (as mesh vertex
// ids) to `out` and its size to `sizes`.
void appendMeshlets(const LocalMesh& local, uint32_t max_triangles, std::vector<uint32_t>& out,
                    std::vector<uint32_t>& sizes) {
  if (local.indices.empty()) return;
  if (max_triangles % 4 != 0) {
    // The meshlet builder takes multiples of 4 only: runs of the triangles in their order.
    const size_t triangles = local.indices.size() / 3;
    for (size_t t = 0; t < triangles; t += max_triangles) {
      const size_t n = std::min<size_t>(max_triangles, triangles - t);
      for (size_t i = 3 * t; i < 3 * (t + n); ++i) out.push_back(local.global[local.indices[i]]);
      sizes.push_back(static_cast<uint32_t>(n));
    }
    return;
  }
  const size_t max_vertices = std::min<size_t>(255, max_triangles + 2);
  const size_t bound =
      meshopt_buildMeshletsBound(local.indices.size(), max_vertices, max_triangles);
  std::vector<meshopt_Meshlet> meshlets(bound);
  std::vector<unsigned int> meshlet_vertices(bound * max_vertices);
  std::vector<unsigned char> meshlet_triangles(bound * max_triangles * 3);
  const size_t count = meshopt_buildMeshlets(
      meshlets.data(), meshlet_vertices.data(), meshlet_triangles.data(), local.indices.data(),
      local.indices.size(), &local.positions[0].x, local.positions.size(), sizeof(glm::vec3),
      max_vertices, max_triangles, 0.0f);
  for (size_t m = 0; m < count; ++m) {
    const meshopt_Meshlet& ml = meshlets[m];
    for (size_t i = 0; i < size_t{ml.triangle_count} * 3; ++i) {
      const unsigned int lv =
          meshlet_vertices[ml.vertex_offset + meshlet_triangles[ml.triangle_offset + i]];
      out.push_back(local.global[lv]);
    }
    sizes.push_back(ml.triangle_count);
  }
}

// The smallest sphere found by a simple rule that encloses every sphere of `spheres`: the
// centre of their box, the radius to the farthest surface. Enclosing is what the cut needs.
LodBound enclosingBound(std::span<const LodBound> spheres) {
  glm::vec3 lo = spheres[0].center - spheres[0].radius;
  glm::vec3 hi = spheres[0].center + spheres[0].radius;
  for (const LodBound& s : spheres) {
    lo = glm::min(lo, s.center - s.radius);
    hi = glm::max(hi, s.center + s.radius);
  }
  LodBound b;
  b.center = (lo + hi) * 0.5f;
  float radius = 0.0f;
  for (const LodBound& s : spheres) {
    radius = std::max(radius, glm::length(s.center - b.center) + s.radius);
  }
  // Float rounding of the centre must not leave a member poking out.
  b.radius = radius * (1.0f + 1e-6f) + 1e-7f;
  return b;
}

// The bounding sphere of a cluster's vertices (meshoptimizer's cluster sphere; clusters are
// within its limit of 512 triangles).
LodBound sphereOf(std::span<const uint32_t> indices, const TriangleMesh& mesh) {
  const meshopt_Bounds b =
      meshopt_computeClusterBounds(indices.data(), indices.size(), &mesh.positions[0].x,
                                   mesh.positions.size(), sizeof(glm::vec3));
  LodBound s;
  s.center = glm::vec3(b.center[0], b.center[1], b.center[2]);
  s.radius = b.radius;
  s.error = 0.0f;
  return s;
}

// Groups of up to kLodGroupClusters clusters of `pool` (ids into h.clusters) that share the most
// vertices: seeds in Morton order of the clusters' centres, each group grown greedily by the
// unassigned neighbour that shares the most vertices with the group so far.
std::vector<std::vector<uint32_t>> groupClusters(const ClusterHierarchy& h,
                                                 const std::vector<uint32_t>& pool) {
  const size_t n = pool.size();
  // (vertex, pool index) for every distinct vertex of every cluster.
  std::vector<uint64_t> pairs;
  std::vector<uint32_t> verts;
  for (size_t i = 0; i < n; ++i) {
    const HierarchyCluster& c = h.clusters[pool[i]];
    verts.assign(h.indices.begin() + size_t{3} * c.first_triangle,
                 h.indices.begin() + size_t{3} * (c.first_triangle + c.triangle_count));
    std::sort(verts.begin(), verts.end());
    verts.erase(std::unique(verts.begin(), verts.end()), verts.end());
    for (uint32_t v : verts) pairs.push_back(uint64_t{v} << 32 | i);
  }
  std::sort(pairs.begin(), pairs.end());
  // Cluster pairs sharing a vertex, once per shared vertex.
  std::vector<uint64_t> links;
  for (size_t a = 0; a < pairs.size();) {
    size_t b = a + 1;
    while (b < pairs.size() && (pairs[b] >> 32) == (pairs[a] >> 32)) ++b;
    // A vertex shared by very many clusters (a fan's centre) says little about adjacency.
    if (b - a <= 16) {
      for (size_t x = a; x < b; ++x)
        for (size_t y = x + 1; y < b; ++y) {
          const auto cx = static_cast<uint32_t>(pairs[x]), cy = static_cast<uint32_t>(pairs[y]);
          if (cx != cy) links.push_back(uint64_t{std::min(cx, cy)} << 32 | std::max(cx, cy));
        }
    }
    a = b;
  }
  pairs.clear();
  pairs.shrink_to_fit();
  std::sort(links.begin(), links.end());
  // Adjacency lists (CSR) with weights = shared vertices.
  struct Edge {
    uint32_t to;
    uint32_t weight;
  };
  std::vector<uint32_t> degree(n + 1, 0);
  std::vector<std::pair<uint64_t, uint32_t>> weighted;  // (pair, weight)
  for (size_t a = 0; a < links.size();) {
    size_t b = a + 1;
    while (b < links.size() && links[b] == links[a]) ++b;
    weighted.emplace_back(links[a], static_cast<uint32_t>(b - a));
    ++degree[links[a] >> 32];
    ++degree[static_cast<uint32_t>(links[a])];
    a = b;
  }
  links.clear();
  links.shrink_to_fit();
  std::vector<uint32_t> start(n + 1, 0);
  for (size_t i = 0; i < n; ++i) start[i + 1] = start[i] + degree[i];
  std::vector<Edge> edges(start[n]);
  std::vector<uint32_t> fill(start.begin(), start.end() - 1);
  for (const auto& [link, w] : weighted) {
    const auto x = static_cast<uint32_t>(link >> 32), y = static_cast<uint32_t>(link);
    edges[fill[x]++] = {y, w};
    edges[fill[y]++] = {x, w};
  }

  // Seeds in Morton order of the clusters' sphere centres.
  TriangleMesh centres;
  centres.positions.reserve(n);
  for (uint32_t id : pool) centres.positions.push_back(h.clusters[id].self.center);
  const Bounds box = computeBounds(centres);
  std::vector<std::pair<uint64_t, uint32_t>> order(n);
  for (size_t i = 0; i < n; ++i) order[i] = {mortonCode3(centres.positions[i], box), uint32_t(i)};
  std::sort(order.begin(), order.end());

  std::vector<std::vector<uint32_t>> groups;
  std::vector<uint8_t> assigned(n, 0);
  std::vector<std::pair<uint32_t, uint32_t>> candidates;  // (pool index, weight to the group)
  for (const auto& [code, seed] : order) {
    if (assigned[seed]) continue;
    std::vector<uint32_t> group{seed};
    assigned[seed] = 1;
    candidates.clear();
    auto addNeighbours = [&](uint32_t c) {
      for (uint32_t e = start[c]; e < start[c + 1]; ++e) {
        if (assigned[edges[e].to]) continue;
        auto it = std::find_if(candidates.begin(), candidates.end(),
                               [&](const auto& p) { return p.first == edges[e].to; });
        if (it == candidates.end()) {
          candidates.emplace_back(edges[e].to, edges[e].weight);
        } else {
          it->second += edges[e].weight;
        }
      }
    };
    addNeighbours(seed);
    while (group.size() < kLodGroupClusters) {
      std::erase_if(candidates, [&](const auto& p) { return assigned[p.first] != 0; });
      if (candidates.empty()) break;
      // The heaviest link; ties to the lower index, so the result does not depend on the order
      // the candidates were found in.
      auto best =
          std::max_element(candidates.begin(), candidates.end(), [](const auto& a, const auto& b) {
            return a.second < b.second || (a.second == b.second && a.first > b.first);
          });
      const uint32_t next = best->first;
      assigned[next] = 1;
      group.push_back(next);
      addNeighbours(next);
    }
    for (uint32_t& g : group) g = pool[g];
    groups.push_back(std::move(group));
  }
  return groups;
}

struct GroupResult {
  bool stuck = false;
  LodBound bound;
  std::vector<uint32_t> indices;  // the simplified group's clusters, mesh vertex ids
  std::vector<uint32_t> sizes;    // triangles per new cluster
};

// A normal that turns by this much (1 - cos of about 25 degrees) changes the shading visibly.
constexpr float kVisibleNormalChange = 0.094f;

// The simplifier's error is geometric: it does not see that a removed vertex may carry a normal
// the kept ones do not (the terraces of a marching-cubes surface are far less than a pixel high
// yet clearly lit). For each removed vertex whose normal differs visibly from its nearest kept
// vertex's, the distance between the two is the size of a shading feature the simplification
// erased; the largest such size (scaled down for smaller turns) is the group's shading error,
// so the cut keeps the finer clusters until that feature is below tau on the screen.
// Nothing without normals. O(removed x kept) per group, a few hundred each.
float shadingError(const LocalMesh& local, const std::vector<uint32_t>& simplified,
                   const TriangleMesh& mesh, float weight) {
  if (weight <= 0 || mesh.normals.size() != mesh.positions.size()) return 0.0f;
  std::vector<uint8_t> kept(local.positions.size(), 0);
  for (uint32_t v : simplified) kept[v] = 1;
  std::vector<uint32_t> kept_ids;
  for (uint32_t v = 0; v < kept.size(); ++v)
    if (kept[v]) kept_ids.push_back(v);
  float error = 0.0f;
  for (uint32_t v = 0; v < kept.size(); ++v) {
    if (kept[v]) continue;
    const glm::vec3 p = local.positions[v];
    float best = std::numeric_limits<float>::max();
    uint32_t nearest = 0;
    for (uint32_t k : kept_ids) {
      const glm::vec3 d = local.positions[k] - p;
      const float d2 = glm::dot(d, d);
      if (d2 < best) {
        best = d2;
        nearest = k;
      }
    }
    const float turn =
        1.0f - glm::dot(mesh.normals[local.global[v]], mesh.normals[local.global[nearest]]);
    error = std::max(error, weight * std::sqrt(best) * std::min(1.0f, turn / kVisibleNormalChange));
  }
  return error;
}

// Simplifies one group with its border locked and cuts the result into clusters.
void simplifyGroup(const ClusterHierarchy& h, const std::vector<uint32_t>& group,
                   const TriangleMesh& mesh, uint32_t cluster_triangles, float shading_weight,
                   std::vector<uint32_t>& remap, LocalMesh& local, GroupResult& out) {
  std::vector<uint32_t> merged;
  std::vector<LodBound> spheres;
  float member_error = 0.0f;
  for (uint32_t id : group) {
    const HierarchyCluster& c = h.clusters[id];
    merged.insert(merged.end(), h.indices.begin() + size_t{3} * c.first_triangle,
                  h.indices.begin() + size_t{3} * (c.first_triangle + c.triangle_count));
    spheres.push_back(c.self);
    member_error = std::max(member_error, c.self.error);
  }
  makeLocal(merged, mesh, remap, local);
  const size_t target = (merged.size() / 3) / 2 * 3;
  std::vector<uint32_t> simplified(local.indices.size());
  float relative_error = 0.0f;
  const size_t count = meshopt_simplify(
      simplified.data(), local.indices.data(), local.indices.size(), &local.positions[0].x,
      local.positions.size(), sizeof(glm::vec3), target, std::numeric_limits<float>::max(),
      meshopt_SimplifyLockBorder, &relative_error);
  simplified.resize(count);
  if (static_cast<double>(count) > kStuckRatio * static_cast<double>(merged.size()) || count == 0) {
    // An empty result would leave a hole where the group was (its clusters are kept instead).
    out.stuck = true;
    return;
  }
  const float scale =
      meshopt_simplifyScale(&local.positions[0].x, local.positions.size(), sizeof(glm::vec3));
  out.bound = enclosingBound(spheres);
  out.bound.error = std::max({member_error, relative_error * scale,
                              shadingError(local, simplified, mesh, shading_weight)});
  // Cut the simplified triangles into clusters: on their own compact vertices.
  for (uint32_t& v : simplified) v = local.global[v];
  LocalMesh part;
  makeLocal(simplified, mesh, remap, part);
  appendMeshlets(part, cluster_triangles, out.indices, out.sizes);
}

// Appends clusters to `h`: sizes[i] triangles each, taken in turn from `indices` (mesh vertex
// ids), at `depth` with `self`; their ids go to `ids` when given.
void appendClusters(ClusterHierarchy& h, const std::vector<uint32_t>& indices,
                    const std::vector<uint32_t>& sizes, uint32_t depth, const LodBound& self,
                    std::vector<uint32_t>* ids) {
  size_t offset = 0;
  for (uint32_t size : sizes) {
    HierarchyCluster c;
    c.first_triangle = static_cast<uint32_t>(h.indices.size() / 3);
    c.triangle_count = size;
    c.depth = depth;
    c.self = self;
    h.indices.insert(h.indices.end(), indices.begin() + offset,
                     indices.begin() + offset + size_t{3} * size);
    offset += size_t{3} * size;
    if (ids) ids->push_back(static_cast<uint32_t>(h.clusters.size()));
    h.clusters.push_back(c);
  }
}

core::Status validate(const TriangleMesh& mesh, uint32_t cluster_triangles) {
  if (cluster_triangles < 1 || cluster_triangles > kMaxLodClusterTriangles)
    return core::Error(fmt::format("cluster size {} is outside 1..{}", cluster_triangles,
                                   kMaxLodClusterTriangles));
  if (mesh.indices.empty() || mesh.indices.size() % 3 != 0)
    return core::Error(fmt::format("mesh has {} indices: no triangles, or not a multiple of 3",
                                   mesh.indices.size()));
  if (mesh.triangleCount() >= std::numeric_limits<uint32_t>::max())
    return core::Error(
        fmt::format("mesh has {} triangles, at most 2^32 - 2 are supported", mesh.triangleCount()));
  uint32_t max_index = 0;
  for (uint32_t i : mesh.indices) max_index = std::max(max_index, i);
  if (max_index >= mesh.positions.size())
    return core::Error(fmt::format("vertex index {} out of range ({} vertices)", max_index,
                                   mesh.positions.size()));
  return {};
}

}  // namespace

core::Result<ClusterHierarchy> buildClusterHierarchy(const TriangleMesh& mesh,
                                                     const HierarchyOptions& options) {
  if (auto s = validate(mesh, options.cluster_triangles); !s)
    return s.error().context("cluster hierarchy");
  const unsigned threads = options.threads > 0 ? options.threads : core::hardwareThreads();
  const uint32_t max_tris = options.cluster_triangles;
  ClusterHierarchy h;
  h.indices.reserve(mesh.indices.size() * 2);

  // Depth 0: the mesh in Morton order, cut into clusters chunk by chunk.
  const std::vector<uint32_t> order = mortonOrderTriangles(mesh);
  {
    const size_t chunks = (order.size() + kChunkTriangles - 1) / kChunkTriangles;
    std::vector<std::vector<uint32_t>> chunk_indices(chunks);
    std::vector<std::vector<uint32_t>> chunk_sizes(chunks);
    std::vector<std::vector<uint32_t>> remaps(threads);
    parallelFor(chunks, threads, [&](size_t k, unsigned worker) {
      std::vector<uint32_t>& remap = remaps[worker];
      if (remap.empty()) remap.assign(mesh.positions.size(), ~0u);
      const size_t begin = k * kChunkTriangles;
      const size_t end = std::min(order.size(), begin + kChunkTriangles);
      std::vector<uint32_t> tri;
      tri.reserve((end - begin) * 3);
      for (size_t i = begin; i < end; ++i)
        for (int c = 0; c < 3; ++c) tri.push_back(mesh.indices[size_t{3} * order[i] + c]);
      LocalMesh local;
      makeLocal(tri, mesh, remap, local);
      appendMeshlets(local, max_tris, chunk_indices[k], chunk_sizes[k]);
    });
    for (size_t k = 0; k < chunks; ++k) {
      appendClusters(h, chunk_indices[k], chunk_sizes[k], 0, LodBound{}, nullptr);
    }
  }
  parallelFor(h.clusters.size(), threads, [&](size_t i, unsigned) {
    HierarchyCluster& c = h.clusters[i];
    c.self = sphereOf(
        {h.indices.data() + size_t{3} * c.first_triangle, size_t{3} * c.triangle_count}, mesh);
  });
  h.depth_triangles.push_back(h.triangleCount());

  // Passes: group, simplify, re-cluster.
  std::vector<uint32_t> pool(h.clusters.size());
  for (size_t i = 0; i < pool.size(); ++i) pool[i] = static_cast<uint32_t>(i);
  std::vector<uint8_t> stuck(h.clusters.size(), 0);
  // The passes halve the triangles: about log2(clusters) of them; progress counts triangles.
  const double total = static_cast<double>(h.triangleCount());
  std::vector<std::vector<uint32_t>> remaps(threads);
  std::vector<LocalMesh> locals(threads);
  for (uint32_t depth = 1; pool.size() > 1; ++depth) {
    const auto groups = groupClusters(h, pool);
    std::vector<GroupResult> results(groups.size());
    parallelFor(groups.size(), threads, [&](size_t g, unsigned worker) {
      if (remaps[worker].empty()) remaps[worker].assign(mesh.positions.size(), ~0u);
      simplifyGroup(h, groups[g], mesh, max_tris, options.shading_weight, remaps[worker],
                    locals[worker], results[g]);
    });
    std::vector<uint32_t> next_pool;
    uint64_t depth_triangles = 0;
    bool progressed = false;
    for (size_t g = 0; g < groups.size(); ++g) {
      GroupResult& r = results[g];
      if (r.stuck) {
        for (uint32_t id : groups[g]) {
          if (++stuck[id] < kStuckPasses) next_pool.push_back(id);
        }
        continue;
      }
      progressed = true;
      for (uint32_t id : groups[g]) h.clusters[id].parent = r.bound;
      appendClusters(h, r.indices, r.sizes, depth, r.bound, &next_pool);
      for (uint32_t size : r.sizes) depth_triangles += size;
    }
    stuck.resize(h.clusters.size(), 0);
    if (!progressed) break;
    h.depth_triangles.push_back(depth_triangles);
    pool = std::move(next_pool);
    if (options.progress) {
      options.progress(std::min(0.99, 1.0 - static_cast<double>(depth_triangles) / total));
    }
  }
  if (options.progress) options.progress(1.0);
  return h;
}

core::Result<std::vector<Partition>> dealHierarchy(const TriangleMesh& mesh,
                                                   const ClusterHierarchy& h,
                                                   uint32_t renderer_count) {
  if (renderer_count == 0) return core::Error("dealHierarchy: renderer_count must be >= 1");
  if (mesh.normals.size() != mesh.positions.size())
    return core::Error(fmt::format("dealHierarchy: mesh has {} normals for {} vertices",
                                   mesh.normals.size(), mesh.positions.size()));
  if (mesh.hasColors() && mesh.colors.size() != mesh.positions.size())
    return core::Error(fmt::format("dealHierarchy: mesh has {} colours for {} vertices",
                                   mesh.colors.size(), mesh.positions.size()));
  for (uint32_t v : h.indices)
    if (v >= mesh.positions.size())
      return core::Error(fmt::format("dealHierarchy: vertex index {} out of range ({} vertices)", v,
                                     mesh.positions.size()));
  for (const HierarchyCluster& c : h.clusters)
    if (uint64_t{c.first_triangle} + c.triangle_count > h.triangleCount())
      return core::Error("dealHierarchy: a cluster lies outside the hierarchy's triangles");

  // Deal: per depth, clusters in Morton order of their centres; the g-th cluster of that order
  // (counting on from one depth to the next) goes to renderer g mod renderer_count. So a
  // partition's m-th cluster is the level's cluster m * renderer_count + r, and the level merged
  // back (partition_merge.h) can be dealt again to any count at run time.
  std::vector<std::vector<uint32_t>> owned(renderer_count);
  const Bounds box = computeBounds(mesh);
  uint64_t dealt = 0;
  for (size_t a = 0; a < h.clusters.size();) {
    size_t b = a;
    while (b < h.clusters.size() && h.clusters[b].depth == h.clusters[a].depth) ++b;
    std::vector<std::pair<uint64_t, uint32_t>> order;
    order.reserve(b - a);
    for (size_t i = a; i < b; ++i) {
      const HierarchyCluster& c = h.clusters[i];
      // The cluster's first vertex: as good as its centre for ordering, and cheaper.
      const glm::vec3 p = mesh.positions[h.indices[size_t{3} * c.first_triangle]];
      order.emplace_back(mortonCode3(p, box), static_cast<uint32_t>(i));
    }
    std::sort(order.begin(), order.end());
    for (const auto& [code, i] : order) owned[dealt++ % renderer_count].push_back(i);
    a = b;
  }

  std::vector<Partition> parts(renderer_count);
  const unsigned threads = std::min(core::hardwareThreads(), renderer_count);
  std::vector<std::vector<uint32_t>> remaps(threads);
  parallelFor(renderer_count, threads, [&](size_t r, unsigned worker) {
    std::vector<uint32_t>& remap = remaps[worker];
    if (remap.empty()) remap.assign(mesh.positions.size(), ~0u);
    Partition& part = parts[r];
    std::vector<uint32_t> used;
    for (uint32_t id : owned[r]) {
      const HierarchyCluster& hc = h.clusters[id];
      Cluster c;
      c.first_triangle = static_cast<uint32_t>(part.mesh.indices.size() / 3);
      c.triangle_count = hc.triangle_count;
      c.depth = hc.depth;
      c.self = hc.self;
      c.parent = hc.parent;
      for (size_t i = size_t{3} * hc.first_triangle;
           i < size_t{3} * (hc.first_triangle + hc.triangle_count); ++i) {
        uint32_t& l = remap[h.indices[i]];
        if (l == ~0u) {
          l = static_cast<uint32_t>(used.size());
          used.push_back(h.indices[i]);
        }
        part.mesh.indices.push_back(l);
      }
      part.clusters.push_back(c);
    }
    part.mesh.positions.reserve(used.size());
    part.mesh.normals.reserve(used.size());
    for (uint32_t v : used) {
      part.mesh.positions.push_back(mesh.positions[v]);
      part.mesh.normals.push_back(mesh.normals[v]);
      if (mesh.hasColors()) part.mesh.colors.push_back(mesh.colors[v]);
      remap[v] = ~0u;
    }
    for (Cluster& c : part.clusters) computeClusterBounds(part.mesh, c);
  });
  return parts;
}

double projectedErrorPx(const glm::vec3& center, float radius, float error, const LodView& view) {
  const double distance = glm::length(glm::dvec3(center) - view.eye) - static_cast<double>(radius);
  return static_cast<double>(error) * view.projection_scale / std::max(distance, view.min_distance);
}

double projectedErrorPx(const LodBound& bound, const LodView& view) {
  return projectedErrorPx(bound.center, bound.radius, bound.error, view);
}

bool lodSelected(const ClusterRecord& c, const LodView& view, double tau_px) {
  return projectedErrorPx(c.self_center, c.self_radius, c.self_error, view) <= tau_px &&
         projectedErrorPx(c.parent_center, c.parent_radius, c.parent_error, view) > tau_px;
}

BudgetCut budgetCut(std::span<const ClusterRecord> sample, uint32_t weight, const CullView& cull,
                    const LodView& lod, const glm::dmat4& clip_from_model,
                    std::span<const NdcRect> masked, double tau_px, double budget_triangles) {
  BudgetCut cut{.tau_px = tau_px};
  if (sample.empty() || weight == 0 || !(budget_triangles > 0) || !(tau_px > 0)) return cut;
  // A cluster is in the cut for the rungs k with self <= tau_k < parent: one interval of k,
  // added to a difference array, so the estimate of every rung takes one pass.
  std::array<double, kBudgetTauSteps + 2> delta{};
  std::array<double, kBudgetTauSteps + 1> rung{};
  for (int k = 0; k <= kBudgetTauSteps; ++k) rung[k] = tau_px * std::pow(kBudgetTauStep, k);
  for (const ClusterRecord& c : sample) {
    if (c.triangle_count == 0 || !clusterVisible(c, cull) ||
        clusterMasked(c, clip_from_model, masked))
      continue;
    const double self = projectedErrorPx(c.self_center, c.self_radius, c.self_error, lod);
    const double parent = projectedErrorPx(c.parent_center, c.parent_radius, c.parent_error, lod);
    const auto lo = std::lower_bound(rung.begin(), rung.end(), self) - rung.begin();
    const auto hi = std::lower_bound(rung.begin(), rung.end(), parent) - rung.begin();
    // rung[lo] is the first >= self; rung[hi] the first >= parent (the cut needs tau < parent).
    if (lo >= hi) continue;
    delta[static_cast<size_t>(lo)] += c.triangle_count;
    delta[static_cast<size_t>(hi)] -= c.triangle_count;
  }
  double running = 0;
  for (int k = 0; k <= kBudgetTauSteps; ++k) {
    running += delta[static_cast<size_t>(k)];
    const double estimate = running * weight;
    if (k == 0) cut.unbudgeted_triangles = estimate;
    cut.tau_px = rung[static_cast<size_t>(k)];
    cut.estimated_triangles = estimate;
    if (estimate <= budget_triangles) break;
  }
  return cut;
}

}  // namespace metawall::mesh

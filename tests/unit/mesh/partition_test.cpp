// Tests of Morton ordering and dealPartitions (docs/ARCHITECTURE.md, "Partitioning").
#include "metawall/mesh/partitioner.h"

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <random>
#include <vector>

#include <gtest/gtest.h>
#include <glm/common.hpp>
#include <glm/geometric.hpp>
#include <glm/vec3.hpp>

#include "metawall/mesh/morton.h"

namespace metawall::mesh {
namespace {

// UV sphere of radius 1 with `stacks` rings and `slices` segments: 2·slices·(stacks−1) triangles,
// unit normals. Built here so that the test needs nothing else of libs/mesh.
TriangleMesh makeSphere(uint32_t stacks, uint32_t slices) {
  TriangleMesh mesh;
  const float pi = 3.14159265358979f;
  for (uint32_t i = 0; i <= stacks; ++i) {
    const float theta = pi * static_cast<float>(i) / static_cast<float>(stacks);
    for (uint32_t j = 0; j <= slices; ++j) {
      const float phi = 2.0f * pi * static_cast<float>(j) / static_cast<float>(slices);
      const glm::vec3 p(std::sin(theta) * std::cos(phi), std::sin(theta) * std::sin(phi),
                        std::cos(theta));
      mesh.positions.push_back(p);
      mesh.normals.push_back(p);
    }
  }
  auto at = [&](uint32_t i, uint32_t j) { return i * (slices + 1) + j; };
  for (uint32_t i = 0; i < stacks; ++i) {
    for (uint32_t j = 0; j < slices; ++j) {
      if (i != 0) mesh.indices.insert(mesh.indices.end(), {at(i, j), at(i + 1, j), at(i, j + 1)});
      if (i + 1 != stacks) {
        mesh.indices.insert(mesh.indices.end(), {at(i, j + 1), at(i + 1, j), at(i + 1, j + 1)});
      }
    }
  }
  return mesh;
}

// Flat grid of nx × ny quads in z = 0 (2·nx·ny triangles), normals +z.
TriangleMesh makeGrid(uint32_t nx, uint32_t ny) {
  TriangleMesh mesh;
  for (uint32_t y = 0; y <= ny; ++y) {
    for (uint32_t x = 0; x <= nx; ++x) {
      mesh.positions.emplace_back(static_cast<float>(x), static_cast<float>(y), 0.0f);
      mesh.normals.emplace_back(0.0f, 0.0f, 1.0f);
    }
  }
  for (uint32_t y = 0; y < ny; ++y) {
    for (uint32_t x = 0; x < nx; ++x) {
      const uint32_t v = y * (nx + 1) + x;
      mesh.indices.insert(mesh.indices.end(),
                          {v, v + 1, v + nx + 1, v + 1, v + nx + 2, v + nx + 1});
    }
  }
  return mesh;
}

Bounds boundsOf(const std::vector<glm::vec3>& points) {
  Bounds b{points.at(0), points.at(0)};
  for (const glm::vec3& p : points) {
    b.min = glm::min(b.min, p);
    b.max = glm::max(b.max, p);
  }
  return b;
}

std::vector<Partition> deal(const TriangleMesh& mesh, uint32_t renderers, uint32_t cluster_size) {
  auto partitions = dealPartitions(mesh, renderers, cluster_size);
  EXPECT_TRUE(partitions.ok()) << partitions.error().message();
  return partitions.ok() ? std::move(partitions).value() : std::vector<Partition>{};
}

// --- Morton codes ---------------------------------------------------------------------------

// Bit-by-bit reference for the interleaving.
uint64_t referenceInterleave(uint32_t x, uint32_t y, uint32_t z) {
  uint64_t code = 0;
  for (int i = 0; i < kMortonBitsPerAxis; ++i) {
    code |= uint64_t{(x >> i) & 1u} << (3 * i);
    code |= uint64_t{(y >> i) & 1u} << (3 * i + 1);
    code |= uint64_t{(z >> i) & 1u} << (3 * i + 2);
  }
  return code;
}

TEST(MortonCode3, MapsBoundsCornersToFirstAndLastCode) {
  const Bounds b{glm::vec3(-1.0f, 2.0f, 10.0f), glm::vec3(1.0f, 4.0f, 20.0f)};
  EXPECT_EQ(mortonCode3(b.min, b), 0u);
  EXPECT_EQ(mortonCode3(b.max, b), (uint64_t{1} << 63) - 1);
}

TEST(MortonCode3, PutsXInTheLowestBitOfEachTriple) {
  const Bounds b{glm::vec3(0.0f), glm::vec3(1.0f)};
  const uint64_t all = referenceInterleave((1u << 21) - 1, 0, 0);
  EXPECT_EQ(mortonCode3(glm::vec3(1.0f, 0.0f, 0.0f), b), all);
  EXPECT_EQ(mortonCode3(glm::vec3(0.0f, 1.0f, 0.0f), b), all << 1);
  EXPECT_EQ(mortonCode3(glm::vec3(0.0f, 0.0f, 1.0f), b), all << 2);
}

TEST(MortonCode3, InterleavesQuantizedAxesLikeTheBitByBitReference) {
  const Bounds b{glm::vec3(0.0f), glm::vec3(1.0f)};
  std::mt19937 rng(7);
  std::uniform_real_distribution<float> u(0.0f, 1.0f);
  for (int i = 0; i < 1000; ++i) {
    const glm::vec3 p(u(rng), u(rng), u(rng));
    auto q = [](float v) {
      return static_cast<uint32_t>(static_cast<double>(v) * ((1u << 21) - 1));
    };
    EXPECT_EQ(mortonCode3(p, b), referenceInterleave(q(p.x), q(p.y), q(p.z)));
  }
}

TEST(MortonCode3, ClampsPointsOutsideTheBounds) {
  const Bounds b{glm::vec3(0.0f), glm::vec3(1.0f)};
  EXPECT_EQ(mortonCode3(glm::vec3(-5.0f), b), 0u);
  EXPECT_EQ(mortonCode3(glm::vec3(5.0f), b), mortonCode3(glm::vec3(1.0f), b));
  EXPECT_EQ(mortonCode3(glm::vec3(NAN, -1.0f, INFINITY), b), mortonCode3(glm::vec3(0, 0, 1), b));
}

TEST(MortonCode3, QuantizesDegenerateAxesToZero) {
  const Bounds flat{glm::vec3(0.0f, 0.0f, 3.0f), glm::vec3(1.0f, 1.0f, 3.0f)};
  EXPECT_EQ(mortonCode3(glm::vec3(0.0f, 0.0f, 3.0f), flat), 0u);
  EXPECT_EQ(mortonCode3(glm::vec3(0.0f, 0.0f, 100.0f), flat), 0u);
  const Bounds point{glm::vec3(2.0f), glm::vec3(2.0f)};
  EXPECT_EQ(mortonCode3(glm::vec3(7.0f), point), 0u);
  const Bounds inverted{glm::vec3(1.0f), glm::vec3(0.0f)};
  EXPECT_EQ(mortonCode3(glm::vec3(0.5f), inverted), 0u);
}

// --- Morton order of triangles --------------------------------------------------------------

// The order mortonOrderTriangles must produce, by a comparison sort.
std::vector<uint32_t> referenceMortonOrder(const TriangleMesh& mesh) {
  std::vector<glm::vec3> centroids;
  for (size_t t = 0; t < mesh.triangleCount(); ++t) {
    centroids.push_back((mesh.positions[mesh.indices[3 * t]] +
                         mesh.positions[mesh.indices[3 * t + 1]] +
                         mesh.positions[mesh.indices[3 * t + 2]]) *
                        (1.0f / 3.0f));
  }
  const Bounds b = boundsOf(centroids);
  std::vector<uint64_t> codes;
  for (const glm::vec3& c : centroids) codes.push_back(mortonCode3(c, b));
  std::vector<uint32_t> expected(mesh.triangleCount());
  for (uint32_t t = 0; t < expected.size(); ++t) expected[t] = t;
  std::sort(expected.begin(), expected.end(), [&](uint32_t a, uint32_t c) {
    return codes[a] != codes[c] ? codes[a] < codes[c] : a < c;
  });
  return expected;
}

TEST(MortonOrderTriangles, SortsByCentroidCodeWithTiesByIndex) {
  TriangleMesh mesh = makeSphere(20, 40);
  // Duplicate some triangles so that equal codes occur.
  const size_t original = mesh.indices.size();
  for (size_t i = 0; i < 60; ++i) mesh.indices.push_back(mesh.indices[i % original]);
  EXPECT_EQ(mortonOrderTriangles(mesh), referenceMortonOrder(mesh));
}

TEST(MortonOrderTriangles, SortsLargeMeshesOnSeveralThreadsLikeTheReference) {
  // Above the size where the sort goes parallel; the duplicates make ties across thread ranges.
  TriangleMesh mesh = makeSphere(300, 500);  // 299,000 triangles
  const size_t original = mesh.indices.size();
  for (size_t i = 0; i < 30000; ++i) mesh.indices.push_back(mesh.indices[(i * 97) % original]);
  EXPECT_EQ(mortonOrderTriangles(mesh), referenceMortonOrder(mesh));
}

TEST(MortonOrderTriangles, IsDeterministic) {
  const TriangleMesh mesh = makeSphere(30, 60);
  const std::vector<uint32_t> first = mortonOrderTriangles(mesh);
  EXPECT_EQ(first, mortonOrderTriangles(mesh));
  std::vector<uint32_t> sorted = first;
  std::sort(sorted.begin(), sorted.end());
  for (uint32_t t = 0; t < sorted.size(); ++t) ASSERT_EQ(sorted[t], t);
}

TEST(MortonOrderTriangles, HandlesEmptyAndSingleTriangleMeshes) {
  EXPECT_TRUE(mortonOrderTriangles(TriangleMesh{}).empty());
  const TriangleMesh one{{glm::vec3(0), glm::vec3(1, 0, 0), glm::vec3(0, 1, 0)}, {}, {0, 1, 2}, {}};
  EXPECT_EQ(mortonOrderTriangles(one), std::vector<uint32_t>{0});
}

TEST(MortonOrderTriangles, GivesTrianglesWithBadIndicesCodeZero) {
  TriangleMesh mesh = makeGrid(4, 4);
  mesh.indices.insert(mesh.indices.end(), {0, 1, 9999});
  const std::vector<uint32_t> order = mortonOrderTriangles(mesh);
  ASSERT_EQ(order.size(), mesh.triangleCount());
  // Code 0 ties with the triangle at the grid's min corner, which has the lower index.
  EXPECT_EQ(order[1], mesh.triangleCount() - 1);
}

// --- dealPartitions ---------------------------------------------------------------------------

TEST(DealPartitions, BalancesRendererTriangleCountsWithinOneCluster) {
  const TriangleMesh mesh = makeSphere(60, 120);  // 14,160 triangles
  for (uint32_t cluster_size : {1u, 7u, 128u}) {
    for (uint32_t renderers : {1u, 2u, 7u, 10u}) {
      SCOPED_TRACE(testing::Message()
                   << "cluster_size " << cluster_size << ", renderers " << renderers);
      const auto partitions = deal(mesh, renderers, cluster_size);
      ASSERT_EQ(partitions.size(), renderers);
      size_t total = 0, most = 0, least = SIZE_MAX;
      for (const Partition& p : partitions) {
        const size_t n = p.mesh.triangleCount();
        EXPECT_EQ(p.source_triangles.size(), n);
        total += n;
        most = std::max(most, n);
        least = std::min(least, n);
      }
      EXPECT_EQ(total, mesh.triangleCount());
      EXPECT_LE(most - least, cluster_size);
    }
  }
}

TEST(DealPartitions, ClusterSizeOneGivesFloorOrCeilingOfTheShare) {
  // The paper's arithmetic (Table 1): n triangles over m renderers gives floor(n/m) or ceil(n/m).
  const TriangleMesh mesh = makeGrid(37, 41);  // 3,034 triangles
  const auto partitions = deal(mesh, 7, 1);
  for (const Partition& p : partitions) {
    EXPECT_GE(p.mesh.triangleCount(), mesh.triangleCount() / 7);
    EXPECT_LE(p.mesh.triangleCount(), (mesh.triangleCount() + 6) / 7);
  }
}

TEST(DealPartitions, DealsClustersRoundRobinAlongTheMortonOrder) {
  const TriangleMesh mesh = makeGrid(30, 30);
  const std::vector<uint32_t> order = mortonOrderTriangles(mesh);
  const uint32_t renderers = 3, cluster_size = 7;
  const auto partitions = deal(mesh, renderers, cluster_size);
  std::vector<size_t> next(renderers, 0);
  for (size_t i = 0; i < order.size(); ++i) {
    const size_t r = (i / cluster_size) % renderers;
    ASSERT_EQ(partitions[r].source_triangles.at(next[r]++), order[i]) << "Morton position " << i;
  }
}

TEST(DealPartitions, UnionOfPartitionsIsTheLodWithEveryTriangleOnce) {
  const TriangleMesh mesh = makeSphere(50, 100);
  for (uint32_t cluster_size : {1u, 7u, 128u}) {
    for (uint32_t renderers : {1u, 2u, 7u, 10u}) {
      SCOPED_TRACE(testing::Message()
                   << "cluster_size " << cluster_size << ", renderers " << renderers);
      const auto partitions = deal(mesh, renderers, cluster_size);
      std::vector<int> seen(mesh.triangleCount(), 0);
      for (const Partition& p : partitions) {
        ASSERT_EQ(p.mesh.normals.size(), p.mesh.positions.size());
        for (size_t i = 0; i < p.source_triangles.size(); ++i) {
          const uint32_t t = p.source_triangles[i];
          ASSERT_LT(t, mesh.triangleCount());
          ++seen[t];
          for (int c = 0; c < 3; ++c) {
            const uint32_t local = p.mesh.indices[3 * i + c];
            const uint32_t global = mesh.indices[3 * t + c];
            ASSERT_LT(local, p.mesh.positions.size());
            ASSERT_EQ(p.mesh.positions[local], mesh.positions[global]);
            ASSERT_EQ(p.mesh.normals[local], mesh.normals[global]);
          }
        }
      }
      for (size_t t = 0; t < seen.size(); ++t) ASSERT_EQ(seen[t], 1) << "triangle " << t;
    }
  }
}

TEST(DealPartitions, KeepsOnlyTheVerticesAPartitionUses) {
  const TriangleMesh mesh = makeGrid(100, 100);
  const auto partitions = deal(mesh, 4, 64);
  for (const Partition& p : partitions) {
    std::vector<bool> used(p.mesh.positions.size(), false);
    for (uint32_t index : p.mesh.indices) used[index] = true;
    EXPECT_TRUE(std::all_of(used.begin(), used.end(), [](bool u) { return u; }));
    EXPECT_LT(p.mesh.positions.size(), mesh.positions.size());
  }
}

TEST(DealPartitions, SpreadsEachRendererOverTheWholeModel) {
  const TriangleMesh sphere = makeSphere(120, 240);  // 57,120 triangles
  const TriangleMesh grid = makeGrid(150, 120);      // 36,000 triangles
  for (const TriangleMesh* mesh : {&sphere, &grid}) {
    const Bounds model = boundsOf(mesh->positions);
    const glm::vec3 model_extent = model.max - model.min;
    for (uint32_t cluster_size : {1u, 7u, 128u}) {
      for (uint32_t renderers : {2u, 7u, 10u}) {
        SCOPED_TRACE(testing::Message()
                     << "cluster_size " << cluster_size << ", renderers " << renderers);
        for (const Partition& p : deal(*mesh, renderers, cluster_size)) {
          const Bounds share = boundsOf(p.mesh.positions);
          const glm::vec3 extent = share.max - share.min;
          for (int axis = 0; axis < 3; ++axis) {
            EXPECT_GE(extent[axis], 0.9f * model_extent[axis]) << "axis " << axis;
          }
        }
      }
    }
  }
}

TEST(DealPartitions, ClustersTileThePartitionAndTheirBoundsContainTheirTriangles) {
  const TriangleMesh mesh = makeSphere(40, 80);
  for (uint32_t cluster_size : {1u, 7u, 128u, 512u}) {
    SCOPED_TRACE(testing::Message() << "cluster_size " << cluster_size);
    for (const Partition& p : deal(mesh, 3, cluster_size)) {
      uint32_t next = 0;
      for (const Cluster& c : p.clusters) {
        EXPECT_EQ(c.first_triangle, next);
        EXPECT_GE(c.triangle_count, 1u);
        EXPECT_LE(c.triangle_count, cluster_size);
        next += c.triangle_count;
        EXPECT_GE(c.cone_cutoff, -1.0f);
        EXPECT_LE(c.cone_cutoff, 1.0f);
        const float eps = 1e-4f;
        for (uint32_t i = 3 * c.first_triangle; i < 3 * (c.first_triangle + c.triangle_count);
             ++i) {
          const glm::vec3 v = p.mesh.positions[p.mesh.indices[i]];
          for (int axis = 0; axis < 3; ++axis) {
            EXPECT_GE(v[axis], c.bounds.min[axis]);
            EXPECT_LE(v[axis], c.bounds.max[axis]);
          }
          EXPECT_LE(glm::distance(v, c.sphere_center), c.sphere_radius * (1.0f + eps) + eps);
        }
      }
      EXPECT_EQ(next, p.mesh.triangleCount());
    }
  }
}

TEST(DealPartitions, FlatClustersGetANarrowNormalCone) {
  const TriangleMesh mesh = makeGrid(40, 40);
  for (const Partition& p : deal(mesh, 2, 64)) {
    for (const Cluster& c : p.clusters) {
      EXPECT_NEAR(c.cone_axis.z, 1.0f, 1e-2f);
      EXPECT_LT(c.cone_cutoff, 0.5f);  // all normals equal: a cone that can cull (cos < 1)
    }
  }
}

TEST(DealPartitions, IsDeterministic) {
  const TriangleMesh mesh = makeSphere(40, 80);
  const auto a = deal(mesh, 7, 7);
  const auto b = deal(mesh, 7, 7);
  ASSERT_EQ(a.size(), b.size());
  for (size_t r = 0; r < a.size(); ++r) {
    EXPECT_EQ(a[r].source_triangles, b[r].source_triangles);
    EXPECT_EQ(a[r].mesh.indices, b[r].mesh.indices);
    EXPECT_EQ(a[r].mesh.positions, b[r].mesh.positions);
  }
}

TEST(DealPartitions, GivesEmptyPartitionsWhenThereAreFewerClustersThanRenderers) {
  const TriangleMesh mesh = makeGrid(2, 1);  // 4 triangles, 2 clusters of 3 and 1
  const auto partitions = deal(mesh, 5, 3);
  ASSERT_EQ(partitions.size(), 5u);
  EXPECT_EQ(partitions[0].mesh.triangleCount(), 3u);
  EXPECT_EQ(partitions[1].mesh.triangleCount(), 1u);
  for (size_t r = 2; r < 5; ++r) {
    EXPECT_EQ(partitions[r].mesh.triangleCount(), 0u);
    EXPECT_TRUE(partitions[r].mesh.positions.empty());
    EXPECT_TRUE(partitions[r].clusters.empty());
  }
  const auto none = deal(TriangleMesh{}, 3, 128);
  ASSERT_EQ(none.size(), 3u);
  EXPECT_EQ(none[0].mesh.triangleCount(), 0u);
}

TEST(DealPartitions, RejectsBadArguments) {
  const TriangleMesh mesh = makeGrid(4, 4);
  auto expectError = [](const core::Result<std::vector<Partition>>& r, const std::string& what) {
    ASSERT_FALSE(r.ok());
    EXPECT_NE(r.error().message().find(what), std::string::npos) << r.error().message();
  };
  expectError(dealPartitions(mesh, 0, 128), "renderer_count");
  expectError(dealPartitions(mesh, 2, 0), "cluster_size");
  expectError(dealPartitions(mesh, 2, kMaxClusterTriangles + 1), "cluster_size");
  EXPECT_TRUE(dealPartitions(mesh, 2, kMaxClusterTriangles).ok());

  TriangleMesh no_normals = mesh;
  no_normals.normals.clear();
  expectError(dealPartitions(no_normals, 2, 128), "no normals");
  TriangleMesh few_normals = mesh;
  few_normals.normals.pop_back();
  expectError(dealPartitions(few_normals, 2, 128), "normals");

  TriangleMesh bad_index = mesh;
  bad_index.indices[7] = static_cast<uint32_t>(mesh.positions.size());
  expectError(dealPartitions(bad_index, 2, 128), "triangle 2 has vertex index 25");

  TriangleMesh ragged = mesh;
  ragged.indices.push_back(0);
  expectError(dealPartitions(ragged, 2, 128), "multiple of 3");
}

}  // namespace
}  // namespace metawall::mesh

// Tests of the cluster LOD hierarchy (cluster_lod.h): its invariants, the cut, and the deal.
#include "metawall/mesh/cluster_lod.h"

#include <algorithm>
#include <cmath>
#include <map>
#include <random>
#include <utility>
#include <vector>

#include <gtest/gtest.h>
#include <glm/geometric.hpp>

#include "metawall/mesh/synthetic.h"

namespace metawall::mesh {
namespace {

// A closed (marching cubes) surface, built once for every test.
const TriangleMesh& skeleton() {
  static const TriangleMesh mesh = [] {
    auto m = makeSynthetic("skeleton", 60000, 2);
    EXPECT_TRUE(m.ok());
    TriangleMesh out = std::move(*m);
    computeVertexNormals(out);
    return out;
  }();
  return mesh;
}

const ClusterHierarchy& hierarchy() {
  static const ClusterHierarchy h = [] {
    auto r = buildClusterHierarchy(skeleton(), {});
    EXPECT_TRUE(r.ok()) << r.error().message();
    return std::move(*r);
  }();
  return h;
}

ClusterRecord recordOf(const HierarchyCluster& h) {
  Cluster c;
  c.depth = h.depth;
  c.self = h.self;
  c.parent = h.parent;
  return toClusterRecord(c);
}

// A view from `eye` with a 1024-pixel-wide, 60-degree viewport.
LodView viewFrom(glm::dvec3 eye) {
  LodView v;
  v.eye = eye;
  v.projection_scale = 1024.0 / (2.0 * std::tan(0.5236));
  v.min_distance = 1e-3;
  return v;
}

// Random eyes around the model, near and far, and random taus.
std::vector<std::pair<LodView, double>> randomCuts(int count, uint32_t seed) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> unit(-1.0, 1.0), distance(0.3, 12.0), tau(0.3, 8.0);
  std::vector<std::pair<LodView, double>> cuts;
  for (int i = 0; i < count; ++i) {
    glm::dvec3 dir(unit(rng), unit(rng), unit(rng));
    if (glm::length(dir) < 1e-3) dir = {1, 0, 0};
    cuts.emplace_back(viewFrom(glm::normalize(dir) * distance(rng)), tau(rng));
  }
  return cuts;
}

std::vector<uint32_t> cutOf(const ClusterHierarchy& h, const LodView& view, double tau) {
  std::vector<uint32_t> ids;
  for (uint32_t i = 0; i < h.clusters.size(); ++i)
    if (lodSelected(recordOf(h.clusters[i]), view, tau)) ids.push_back(i);
  return ids;
}

TEST(ClusterLod, DepthZeroIsTheMeshItselfInClustersOfAtMost128) {
  const ClusterHierarchy& h = hierarchy();
  const TriangleMesh& mesh = skeleton();
  ASSERT_FALSE(h.clusters.empty());
  EXPECT_EQ(h.depth_triangles.at(0), mesh.triangleCount());
  std::vector<std::array<uint32_t, 3>> want, got;
  for (size_t t = 0; t < mesh.triangleCount(); ++t) {
    std::array<uint32_t, 3> tri{mesh.indices[3 * t], mesh.indices[3 * t + 1],
                                mesh.indices[3 * t + 2]};
    std::rotate(tri.begin(), std::min_element(tri.begin(), tri.end()), tri.end());
    want.push_back(tri);
  }
  for (const HierarchyCluster& c : h.clusters) {
    EXPECT_LE(c.triangle_count, kMaxLodClusterTriangles);
    EXPECT_GT(c.triangle_count, 0u);
    if (c.depth != 0) continue;
    EXPECT_EQ(c.self.error, 0.0f);
    for (uint32_t t = c.first_triangle; t < c.first_triangle + c.triangle_count; ++t) {
      std::array<uint32_t, 3> tri{h.indices[3 * t], h.indices[3 * t + 1], h.indices[3 * t + 2]};
      // Same winding: rotate, never reorder.
      std::rotate(tri.begin(), std::min_element(tri.begin(), tri.end()), tri.end());
      got.push_back(tri);
    }
  }
  std::sort(want.begin(), want.end());
  std::sort(got.begin(), got.end());
  EXPECT_EQ(got, want);
}

TEST(ClusterLod, ErrorsAndSpheresGrowTowardsTheRoot) {
  const ClusterHierarchy& h = hierarchy();
  ASSERT_GE(h.depth_triangles.size(), 5u) << "the hierarchy should have several depths";
  size_t roots = 0;
  for (size_t i = 0; i < h.clusters.size(); ++i) {
    const HierarchyCluster& c = h.clusters[i];
    SCOPED_TRACE(testing::Message() << "cluster " << i << " depth " << c.depth);
    EXPECT_GE(c.self.error, 0.0f);
    EXPECT_LE(c.self.error, c.parent.error);
    if (c.parent.error == kRootLodError) {
      ++roots;
      continue;
    }
    // The parent's sphere encloses this cluster's.
    EXPECT_LE(glm::length(c.self.center - c.parent.center) + c.self.radius,
              c.parent.radius * (1 + 1e-5f));
  }
  EXPECT_GE(roots, 1u);
  // Depth-major, and each depth roughly halves the triangles.
  for (size_t i = 1; i < h.clusters.size(); ++i)
    EXPECT_GE(h.clusters[i].depth, h.clusters[i - 1].depth);
  for (size_t d = 1; d < h.depth_triangles.size(); ++d)
    EXPECT_LT(h.depth_triangles[d], h.depth_triangles[d - 1]);
  EXPECT_LE(h.triangleCount(), 2.2 * static_cast<double>(skeleton().triangleCount()));
}

TEST(ClusterLod, ProjectedErrorIsMonotoneInTheBound) {
  const LodView v = viewFrom({0, 0, 5});
  const LodBound inner{glm::vec3(0, 0, 0), 0.5f, 0.01f};
  const LodBound outer{glm::vec3(0.1f, 0, 0), 0.7f, 0.01f};
  EXPECT_GE(projectedErrorPx(outer, v), projectedErrorPx(inner, v));
  // Closer is larger; error 0 is 0 pixels; an eye inside the sphere is clamped, not infinite.
  EXPECT_GT(projectedErrorPx(inner, viewFrom({0, 0, 2})), projectedErrorPx(inner, v));
  EXPECT_EQ(projectedErrorPx(LodBound{glm::vec3(0), 1, 0}, v), 0.0);
  EXPECT_TRUE(std::isfinite(projectedErrorPx(inner, viewFrom({0, 0, 0}))));
}

// Every edge of a cut of a closed mesh has exactly two triangles: the cut has no cracks and no
// surface drawn twice.
TEST(ClusterLod, EveryCutOfAClosedMeshIsClosed) {
  const ClusterHierarchy& h = hierarchy();
  auto openEdges = [&](const std::vector<uint32_t>& ids) {
    std::map<std::pair<uint32_t, uint32_t>, int> edges;
    for (uint32_t id : ids) {
      const HierarchyCluster& c = h.clusters[id];
      for (uint32_t t = c.first_triangle; t < c.first_triangle + c.triangle_count; ++t) {
        for (int e = 0; e < 3; ++e) {
          uint32_t a = h.indices[3 * t + e], b = h.indices[3 * t + (e + 1) % 3];
          // Directed: a closed, consistently wound surface uses each edge once each way.
          ++edges[{a, b}];
          --edges[{b, a}];
        }
      }
    }
    size_t open = 0;
    for (const auto& [edge, n] : edges) open += n != 0 ? 1 : 0;
    return open;
  };
  // The exact mesh first: the test is only meaningful if it is closed.
  std::vector<uint32_t> leaves;
  for (uint32_t i = 0; i < h.clusters.size(); ++i)
    if (h.clusters[i].depth == 0) leaves.push_back(i);
  ASSERT_EQ(openEdges(leaves), 0u);
  for (const auto& [view, tau] : randomCuts(12, 7)) {
    const auto ids = cutOf(h, view, tau);
    ASSERT_FALSE(ids.empty());
    EXPECT_EQ(openEdges(ids), 0u) << "tau " << tau << " eye distance " << glm::length(view.eye);
  }
}

TEST(ClusterLod, CoarserTauDrawsFewerTriangles) {
  const ClusterHierarchy& h = hierarchy();
  const LodView v = viewFrom({0, -4, 0});
  auto triangles = [&](double tau) {
    uint64_t n = 0;
    for (uint32_t id : cutOf(h, v, tau)) n += h.clusters[id].triangle_count;
    return n;
  };
  // A tiny tau draws nearly the whole mesh: only what simplifies without any error (flat
  // patches) is replaced.
  uint64_t previous = triangles(1e-4);
  EXPECT_GE(previous, skeleton().triangleCount() * 9 / 10);
  for (double tau : {0.5, 2.0, 8.0, 64.0}) {
    const uint64_t n = triangles(tau);
    EXPECT_LE(n, previous) << "tau " << tau;
    previous = n;
  }
  EXPECT_LT(previous, skeleton().triangleCount() / 8);
}

TEST(ClusterLod, RenderersOfALevelTogetherDrawExactlyTheCut) {
  const ClusterHierarchy& h = hierarchy();
  auto parts = dealHierarchy(skeleton(), h, 7);
  ASSERT_TRUE(parts.ok()) << parts.error().message();
  ASSERT_EQ(parts->size(), 7u);
  size_t clusters = 0;
  for (const Partition& p : *parts) clusters += p.clusters.size();
  EXPECT_EQ(clusters, h.clusters.size());
  for (const auto& [view, tau] : randomCuts(10, 11)) {
    uint64_t want = 0;
    for (uint32_t id : cutOf(h, view, tau)) want += h.clusters[id].triangle_count;
    uint64_t got = 0;
    for (const Partition& p : *parts) {
      for (const Cluster& c : p.clusters) {
        if (lodSelected(toClusterRecord(c), view, tau)) got += c.triangle_count;
      }
    }
    EXPECT_EQ(got, want);
  }
}

// A renderer's share of a cut is even when it holds enough clusters: each share differs from
// the mean by about one cluster per run of the cut along the Morton order of a depth, so the
// spread shrinks as the cut grows. These cuts (a view filled by a 600k-triangle model, 100-250k
// triangles in the cut, 100-250 clusters per renderer) stay within 12% each and 7% in the
// median; the paper's 5% needs a few hundred clusters more per renderer.
TEST(ClusterLod, EveryCutIsBalancedOverTheLevelsRenderers) {
  static auto big = makeSynthetic("skeleton", 600000, 2);
  ASSERT_TRUE(big.ok());
  computeVertexNormals(*big);
  auto h = buildClusterHierarchy(*big, {});
  ASSERT_TRUE(h.ok());
  auto parts = dealHierarchy(*big, *h, 7);
  ASSERT_TRUE(parts.ok());
  std::mt19937 rng(3);
  std::vector<double> ratios;
  std::uniform_real_distribution<double> unit(-1.0, 1.0), distance(0.5, 1.5), tau(0.25, 0.6);
  for (int i = 0; i < 20; ++i) {
    glm::dvec3 dir(unit(rng), unit(rng), unit(rng));
    const LodView view = viewFrom(glm::normalize(dir) * distance(rng));
    const double t = tau(rng);
    std::vector<double> per_renderer;
    for (const Partition& p : *parts) {
      uint64_t n = 0;
      for (const Cluster& c : p.clusters) {
        if (projectedErrorPx(c.self, view) <= t && projectedErrorPx(c.parent, view) > t)
          n += c.triangle_count;
      }
      per_renderer.push_back(static_cast<double>(n));
    }
    double sum = 0, max = 0;
    for (double n : per_renderer) {
      sum += n;
      max = std::max(max, n);
    }
    const double mean = sum / static_cast<double>(per_renderer.size());
    EXPECT_LE(max / mean, 1.12) << "cut " << i << ": " << sum << " triangles, tau " << t;
    ratios.push_back(max / mean);
  }
  std::sort(ratios.begin(), ratios.end());
  EXPECT_LE(ratios[ratios.size() / 2], 1.07);
}

// The triangle budget: the level sample (every m-th cluster of renderer 0's share) estimates
// the whole level's cut, and budgetCut takes the finest rung of the tau ladder whose estimate
// fits the budget.
TEST(ClusterLod, TheLevelSampleEstimatesTheCutAndTheBudgetPicksTheFinestRungWithin) {
  const ClusterHierarchy& h = hierarchy();
  auto parts = dealHierarchy(skeleton(), h, 7);
  ASSERT_TRUE(parts.ok()) << parts.error().message();
  const LevelSample sample = sampleLevel((*parts)[0].clusters, 7, 64);
  ASSERT_GT(sample.weight, 7u);  // a real subsample: every (m·7)-th cluster of the level
  CullView everything;           // zero planes: nothing lies outside them
  everything.cone_culling = false;
  const glm::dmat4 identity(1.0);
  auto levelTriangles = [&](const LodView& view, double tau) {
    uint64_t n = 0;
    for (uint32_t id : cutOf(h, view, tau)) n += h.clusters[id].triangle_count;
    return static_cast<double>(n);
  };
  std::vector<double> ratios;
  for (const auto& [view, tau] : randomCuts(60, 5)) {
    const double exact = levelTriangles(view, tau);
    if (exact < 8000) continue;  // a few clusters' worth: the sample cannot see it finely
    const BudgetCut free =
        budgetCut(sample.clusters, sample.weight, everything, view, identity, {}, tau, 1e12);
    EXPECT_EQ(free.tau_px, tau);
    ratios.push_back(free.unbudgeted_triangles / exact);
    // A sample of a few records per cut: each estimate within 40%, their median (below) closer.
    EXPECT_NEAR(ratios.back(), 1.0, 0.4) << "tau " << tau;
    const double budget = 0.4 * free.unbudgeted_triangles;
    const BudgetCut cut =
        budgetCut(sample.clusters, sample.weight, everything, view, identity, {}, tau, budget);
    EXPECT_GT(cut.tau_px, tau);
    EXPECT_EQ(cut.unbudgeted_triangles, free.unbudgeted_triangles);
    // Within the budget, unless even the ladder's last rung (the roots, which nothing coarsens)
    // is over it.
    const double last = tau * std::pow(kBudgetTauStep, kBudgetTauSteps);
    if (cut.tau_px < last) {
      EXPECT_LE(cut.estimated_triangles, budget);
    } else {
      EXPECT_GT(cut.estimated_triangles, budget);
    }
    // The finest such rung: the one below it is over the budget.
    const BudgetCut below = budgetCut(sample.clusters, sample.weight, everything, view, identity,
                                      {}, cut.tau_px / kBudgetTauStep, 1e12);
    EXPECT_GT(below.unbudgeted_triangles, budget);
  }
  ASSERT_GE(ratios.size(), 5u);
  std::sort(ratios.begin(), ratios.end());
  EXPECT_NEAR(ratios[ratios.size() / 2], 1.0, 0.15);
  // No budget, no sample: tau as asked.
  const auto one = randomCuts(1, 6);
  const auto& [view, tau] = one[0];
  EXPECT_EQ(
      budgetCut(sample.clusters, sample.weight, everything, view, identity, {}, tau, 0).tau_px,
      tau);
  EXPECT_EQ(budgetCut({}, 0, everything, view, identity, {}, tau, 10).tau_px, tau);
}

TEST(ClusterLod, IsTheSameForEveryThreadCount) {
  HierarchyOptions one;
  one.threads = 1;
  auto a = buildClusterHierarchy(skeleton(), one);
  ASSERT_TRUE(a.ok());
  const ClusterHierarchy& b = hierarchy();
  EXPECT_EQ(a->indices, b.indices);
  ASSERT_EQ(a->clusters.size(), b.clusters.size());
  for (size_t i = 0; i < b.clusters.size(); ++i) {
    EXPECT_EQ(a->clusters[i].parent.error, b.clusters[i].parent.error);
    EXPECT_EQ(a->clusters[i].self.center, b.clusters[i].self.center);
  }
}

TEST(ClusterLod, PerTriangleClustersMakeAFlatHierarchy) {
  HierarchyOptions o;
  o.cluster_triangles = 1;
  TriangleMesh small;
  small.positions = {{0, 0, 0}, {1, 0, 0}, {0, 1, 0}, {1, 1, 0}};
  small.indices = {0, 1, 2, 1, 3, 2};
  auto h = buildClusterHierarchy(small, o);
  ASSERT_TRUE(h.ok()) << h.error().message();
  ASSERT_EQ(h->clusters.size(), 2u);
  for (const HierarchyCluster& c : h->clusters) {
    EXPECT_EQ(c.depth, 0u);
    EXPECT_EQ(c.parent.error, kRootLodError);
  }
}

TEST(ClusterLod, AnyClusterSizeBuildsAValidHierarchy) {
  static auto small = makeSynthetic("skeleton", 5000, 2);
  ASSERT_TRUE(small.ok());
  for (uint32_t size : {1u, 3u, 16u, 100u}) {
    HierarchyOptions o;
    o.cluster_triangles = size;
    auto h = buildClusterHierarchy(*small, o);
    ASSERT_TRUE(h.ok()) << size << ": " << h.error().message();
    EXPECT_EQ(h->depth_triangles.at(0), small->triangleCount()) << size;
    for (const HierarchyCluster& c : h->clusters) {
      EXPECT_LE(c.triangle_count, size);
      EXPECT_LE(c.self.error, c.parent.error);
    }
  }
}

TEST(ClusterLod, RefusesBadInput) {
  EXPECT_FALSE(buildClusterHierarchy(TriangleMesh{}, {}).ok());
  TriangleMesh bad;
  bad.positions = {{0, 0, 0}, {1, 0, 0}, {0, 1, 0}};
  bad.indices = {0, 1, 3};
  auto r = buildClusterHierarchy(bad, {});
  ASSERT_FALSE(r.ok());
  EXPECT_NE(r.error().message().find("vertex index 3 out of range"), std::string::npos);
  HierarchyOptions o;
  o.cluster_triangles = 129;
  bad.indices = {0, 1, 2};
  EXPECT_FALSE(buildClusterHierarchy(bad, o).ok());
  EXPECT_FALSE(dealHierarchy(bad, ClusterHierarchy{}, 0).ok());
}

}  // namespace
}  // namespace metawall::mesh

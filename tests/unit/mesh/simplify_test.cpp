// Tests of simplifyTo (simplify.h): both simplifiers land within 1% and give valid, compact
// meshes with unit normals.
#include "metawall/mesh/simplify.h"

#include <cmath>
#include <random>
#include <vector>

#include <gtest/gtest.h>
#include <glm/geometric.hpp>

#include "metawall/mesh/synthetic.h"

namespace metawall::mesh {
namespace {

const TriangleMesh& bones() {
  static const TriangleMesh mesh = [] {
    auto m = makeSynthetic("skeleton", 100'000, 2);
    EXPECT_TRUE(m.ok());
    return m.ok() ? std::move(*m) : TriangleMesh{};
  }();
  return mesh;
}

void expectValidCompactWithNormals(const TriangleMesh& m) {
  ASSERT_GT(m.triangleCount(), 0u);
  ASSERT_EQ(m.normals.size(), m.vertexCount());
  std::vector<bool> used(m.vertexCount(), false);
  for (uint32_t v : m.indices) {
    ASSERT_LT(v, m.vertexCount());
    used[v] = true;
  }
  for (size_t i = 0; i < used.size(); ++i)
    ASSERT_TRUE(used[i]) << "vertex " << i << " is unreferenced";
  for (const glm::vec3& n : m.normals) ASSERT_NEAR(glm::length(n), 1.0f, 1e-4f);
}

TEST(Simplifier, ParsesTheTwoNames) {
  EXPECT_EQ(*parseSimplifier("meshoptimizer"), Simplifier::kMeshoptimizer);
  EXPECT_EQ(*parseSimplifier("openmesh"), Simplifier::kOpenMesh);
  const auto bad = parseSimplifier("qslim");
  ASSERT_FALSE(bad.ok());
  EXPECT_EQ(bad.error().message(), "unknown simplifier 'qslim' (meshoptimizer, openmesh)");
}

class SimplifyToFraction : public ::testing::TestWithParam<std::pair<Simplifier, double>> {};

TEST_P(SimplifyToFraction, LandsWithinOnePercentOfTheTarget) {
  const auto [simplifier, fraction] = GetParam();
  const TriangleMesh& in = bones();
  const uint64_t target = static_cast<uint64_t>(fraction * static_cast<double>(in.triangleCount()));
  const auto out = simplifyTo(in, target, simplifier);
  ASSERT_TRUE(out.ok()) << out.error().message();
  EXPECT_NEAR(static_cast<double>(out->triangleCount()) / static_cast<double>(target), 1.0, 0.01)
      << out->triangleCount() << " for " << target;
  expectValidCompactWithNormals(*out);
  EXPECT_LT(out->vertexCount(), in.vertexCount());
}

INSTANTIATE_TEST_SUITE_P(BothAtHalfAndTenth, SimplifyToFraction,
                         ::testing::Values(std::pair{Simplifier::kMeshoptimizer, 0.5},
                                           std::pair{Simplifier::kMeshoptimizer, 0.1},
                                           std::pair{Simplifier::kOpenMesh, 0.5},
                                           std::pair{Simplifier::kOpenMesh, 0.1}),
                         [](const auto& p) {
                           return std::string(simplifierName(p.param.first)) +
                                  std::to_string(static_cast<int>(p.param.second * 100)) +
                                  "percent";
                         });

TEST(SimplifyTo, IsDeterministic) {
  for (Simplifier s : {Simplifier::kMeshoptimizer, Simplifier::kOpenMesh}) {
    const auto a = simplifyTo(bones(), 30'000, s);
    const auto b = simplifyTo(bones(), 30'000, s);
    ASSERT_TRUE(a.ok() && b.ok());
    EXPECT_EQ(a->positions, b->positions);
    EXPECT_EQ(a->indices, b->indices);
  }
}

TEST(SimplifyTo, ATargetAtOrAboveTheCountReturnsTheInput) {
  const TriangleMesh& in = bones();
  for (uint64_t target :
       {static_cast<uint64_t>(in.triangleCount()), static_cast<uint64_t>(in.triangleCount()) * 2}) {
    const auto out = simplifyTo(in, target, Simplifier::kMeshoptimizer);
    ASSERT_TRUE(out.ok());
    EXPECT_EQ(out->positions, in.positions);
    EXPECT_EQ(out->indices, in.indices);
    EXPECT_EQ(out->normals.size(), in.positions.size());
  }
}

TEST(SimplifyTo, ReachesTheTargetOnATriangleSoup) {
  // Unwelded triangles lock every edge collapse; the sloppy simplifier has to finish.
  TriangleMesh soup;
  std::mt19937 rng(11);
  std::uniform_real_distribution<float> u(-1.0f, 1.0f);
  for (int t = 0; t < 20'000; ++t) {
    const glm::vec3 c(u(rng), u(rng), u(rng));
    for (int k = 0; k < 3; ++k) {
      soup.positions.push_back(c + 0.02f * glm::vec3(u(rng), u(rng), u(rng)));
      soup.indices.push_back(static_cast<uint32_t>(soup.positions.size() - 1));
    }
  }
  const auto out = simplifyTo(soup, 5'000, Simplifier::kMeshoptimizer);
  ASSERT_TRUE(out.ok()) << out.error().message();
  EXPECT_NEAR(static_cast<double>(out->triangleCount()), 5'000.0, 50.0);
  expectValidCompactWithNormals(*out);
}

TEST(SimplifyTo, RefusesBadInput) {
  EXPECT_FALSE(simplifyTo(bones(), 0, Simplifier::kMeshoptimizer).ok());
  EXPECT_FALSE(simplifyTo(TriangleMesh{}, 10, Simplifier::kMeshoptimizer).ok());
  TriangleMesh bad;
  bad.positions = {{0, 0, 0}, {1, 0, 0}, {0, 1, 0}};
  bad.indices = {0, 1, 3, 0, 1, 2};
  const auto out = simplifyTo(bad, 1, Simplifier::kOpenMesh);
  ASSERT_FALSE(out.ok());
  EXPECT_NE(out.error().message().find("index 3 is out of range"), std::string::npos);
}

}  // namespace
}  // namespace metawall::mesh

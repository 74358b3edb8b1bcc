// Tests of extractIsosurface (marching_cubes.h): closed, outward, accurate, welded surfaces,
// identical for every thread count.
#include "metawall/mesh/marching_cubes.h"

#include <cmath>
#include <cstdint>
#include <map>
#include <numbers>
#include <random>
#include <utility>
#include <vector>

#include <gtest/gtest.h>
#include <glm/geometric.hpp>

namespace metawall::mesh {
namespace {

// f = r - |p - c| on an n³ grid of spacing h (grid-centred coordinates): inside is high.
class SphereField final : public ScalarField {
 public:
  SphereField(int n, float h, float r, glm::vec3 c = glm::vec3(0.0f))
      : n_(n), h_(h), r_(r), c_(c) {}
  glm::ivec3 dims() const override { return glm::ivec3(n_); }
  glm::vec3 spacing() const override { return glm::vec3(h_); }
  void sampleSlice(int z, std::span<float> out) const override {
    const float o = -0.5f * h_ * static_cast<float>(n_ - 1);
    for (int y = 0; y < n_; ++y) {
      for (int x = 0; x < n_; ++x) {
        const glm::vec3 p(o + h_ * static_cast<float>(x), o + h_ * static_cast<float>(y),
                          o + h_ * static_cast<float>(z));
        out[static_cast<size_t>(x + n_ * y)] = r_ - glm::length(p - c_);
      }
    }
  }

 private:
  int n_;
  float h_, r_;
  glm::vec3 c_;
};

// Uniform noise in [0, 1) with a border of zeros, so that a surface at iso 0.5 is closed; the
// many ambiguous faces exercise the case table.
class NoiseField final : public ScalarField {
 public:
  NoiseField(glm::ivec3 d, uint32_t seed) : d_(d), v_(static_cast<size_t>(d.x * d.y * d.z)) {
    std::mt19937 rng(seed);
    std::uniform_real_distribution<float> u(0.0f, 1.0f);
    for (int z = 0; z < d.z; ++z)
      for (int y = 0; y < d.y; ++y)
        for (int x = 0; x < d.x; ++x) {
          const bool border =
              x == 0 || y == 0 || z == 0 || x == d.x - 1 || y == d.y - 1 || z == d.z - 1;
          v_[static_cast<size_t>(x + d.x * (y + d.y * z))] = border ? 0.0f : u(rng);
        }
  }
  glm::ivec3 dims() const override { return d_; }
  glm::vec3 spacing() const override { return glm::vec3(1.0f, 2.0f, 0.5f); }
  void sampleSlice(int z, std::span<float> out) const override {
    const size_t n = static_cast<size_t>(d_.x * d_.y);
    std::copy_n(v_.begin() + static_cast<std::ptrdiff_t>(n * static_cast<size_t>(z)), n,
                out.begin());
  }

 private:
  glm::ivec3 d_;
  std::vector<float> v_;
};

// Every edge is used by exactly two triangles, once in each direction: a closed, consistently
// oriented surface.
void expectClosedAndOriented(const TriangleMesh& m) {
  std::map<std::pair<uint32_t, uint32_t>, int> directed;
  for (size_t t = 0; t < m.indices.size(); t += 3) {
    for (int k = 0; k < 3; ++k) {
      const uint32_t a = m.indices[t + static_cast<size_t>(k)],
                     b = m.indices[t + static_cast<size_t>((k + 1) % 3)];
      ASSERT_NE(a, b);
      ++directed[{a, b}];
    }
  }
  for (const auto& [edge, count] : directed) {
    ASSERT_EQ(count, 1) << "edge " << edge.first << "-" << edge.second << " used " << count
                        << " times one way";
    const auto back = directed.find({edge.second, edge.first});
    ASSERT_TRUE(back != directed.end())
        << "edge " << edge.first << "-" << edge.second << " is a border";
  }
}

void expectValid(const TriangleMesh& m) {
  ASSERT_GT(m.triangleCount(), 0u);
  std::vector<bool> used(m.vertexCount(), false);
  for (uint32_t v : m.indices) {
    ASSERT_LT(v, m.vertexCount());
    used[v] = true;
  }
  for (size_t i = 0; i < used.size(); ++i) ASSERT_TRUE(used[i]) << "vertex " << i << " unused";
  for (size_t t = 0; t < m.indices.size(); t += 3) {
    const glm::vec3 a = m.positions[m.indices[t]], b = m.positions[m.indices[t + 1]],
                    c = m.positions[m.indices[t + 2]];
    ASSERT_GT(glm::length(glm::cross(b - a, c - a)), 0.0f)
        << "triangle " << t / 3 << " has zero area";
  }
}

TEST(MarchingCubes, SphereIsClosedWelded) {
  const auto m = extractIsosurface(SphereField(40, 0.1f, 1.5f), 0.0f, 2);
  ASSERT_TRUE(m.ok()) << m.error().message();
  expectValid(*m);
  expectClosedAndOriented(*m);
  // A closed genus-0 surface: V - E + F = 2, with E = 3F/2.
  EXPECT_EQ(static_cast<int64_t>(m->vertexCount()) - static_cast<int64_t>(m->triangleCount()) / 2,
            2);
}

TEST(MarchingCubes, SphereAreaIsCloseToFourPiRSquared) {
  const float r = 1.5f;
  const auto m = extractIsosurface(SphereField(50, 0.08f, r), 0.0f, 1);
  ASSERT_TRUE(m.ok());
  double area = 0.0;
  for (size_t t = 0; t < m->indices.size(); t += 3) {
    const glm::vec3 a = m->positions[m->indices[t]], b = m->positions[m->indices[t + 1]],
                    c = m->positions[m->indices[t + 2]];
    area += 0.5 * glm::length(glm::cross(b - a, c - a));
  }
  const double expected = 4.0 * std::numbers::pi * r * r;
  EXPECT_NEAR(area / expected, 1.0, 0.01);
  for (const glm::vec3& p : m->positions) EXPECT_NEAR(glm::length(p), r, 0.08f * 0.1f);
}

TEST(MarchingCubes, NormalsPointTowardsDecreasingField) {
  const glm::vec3 c(0.3f, -0.2f, 0.1f);
  auto m = extractIsosurface(SphereField(36, 0.1f, 1.2f, c), 0.0f, 2);
  ASSERT_TRUE(m.ok());
  for (size_t t = 0; t < m->indices.size(); t += 3) {
    const glm::vec3 a = m->positions[m->indices[t]], b = m->positions[m->indices[t + 1]],
                    cc = m->positions[m->indices[t + 2]];
    ASSERT_GT(glm::dot(glm::cross(b - a, cc - a), (a + b + cc) / 3.0f - c), 0.0f)
        << "triangle " << t / 3;
  }
  computeVertexNormals(*m);
  for (size_t i = 0; i < m->vertexCount(); ++i) {
    EXPECT_GT(glm::dot(m->normals[i], glm::normalize(m->positions[i] - c)), 0.95f);
  }
}

TEST(MarchingCubes, PositionsAreCentredModelUnits) {
  const auto m = extractIsosurface(SphereField(31, 0.2f, 2.0f), 0.0f, 1);
  ASSERT_TRUE(m.ok());
  const Bounds b = computeBounds(*m);
  for (int i = 0; i < 3; ++i) {
    EXPECT_NEAR(b.min[i], -2.0f, 0.02f);
    EXPECT_NEAR(b.max[i], 2.0f, 0.02f);
  }
}

TEST(MarchingCubes, OutputIsIdenticalForEveryThreadCount) {
  const SphereField sphere(45, 0.1f, 1.7f, glm::vec3(0.11f, 0.05f, -0.2f));
  const NoiseField noise({23, 17, 41}, 3);
  for (const ScalarField* f :
       {static_cast<const ScalarField*>(&sphere), static_cast<const ScalarField*>(&noise)}) {
    const float iso = f == &sphere ? 0.0f : 0.5f;
    const auto one = extractIsosurface(*f, iso, 1);
    ASSERT_TRUE(one.ok());
    for (unsigned threads : {2u, 3u, 7u, 64u}) {
      const auto many = extractIsosurface(*f, iso, threads);
      ASSERT_TRUE(many.ok());
      EXPECT_EQ(many->positions, one->positions) << threads << " threads";
      EXPECT_EQ(many->indices, one->indices) << threads << " threads";
    }
  }
}

TEST(MarchingCubes, AmbiguousCasesStillGiveAClosedSurface) {
  for (uint32_t seed : {1u, 2u, 3u}) {
    const auto m = extractIsosurface(NoiseField({20, 20, 20}, seed), 0.5f, 3);
    ASSERT_TRUE(m.ok());
    expectValid(*m);
    expectClosedAndOriented(*m);
  }
}

TEST(MarchingCubes, SamplesEqualToIsoKeepEveryTriangle) {
  // Integer-valued field: many samples sit exactly on the iso value.
  const glm::ivec3 d(12, 12, 12);
  std::vector<float> v;
  for (int z = 0; z < d.z; ++z)
    for (int y = 0; y < d.y; ++y)
      for (int x = 0; x < d.x; ++x) {
        const int dx = x - 6, dy = y - 5, dz = z - 6, d2 = dx * dx + dy * dy + dz * dz;
        v.push_back(d2 <= 9 ? 2.0f : d2 <= 16 ? 1.0f : 0.0f);
      }
  const auto m = extractIsosurface(Volume(d, glm::vec3(1.0f), v), 1.0f, 2);
  ASSERT_TRUE(m.ok());
  expectValid(*m);
  expectClosedAndOriented(*m);
}

TEST(MarchingCubes, ASingleHotVoxelGivesAnOctahedron) {
  std::vector<float> v(27, 0.0f);
  v[13] = 1.0f;  // centre of 3 × 3 × 3
  const auto m = extractIsosurface(Volume({3, 3, 3}, glm::vec3(2.0f), v), 0.5f, 1);
  ASSERT_TRUE(m.ok());
  EXPECT_EQ(m->vertexCount(), 6u);
  EXPECT_EQ(m->triangleCount(), 8u);
  expectClosedAndOriented(*m);
  for (const glm::vec3& p : m->positions) EXPECT_NEAR(glm::length(p), 1.0f, 1e-5f);
}

TEST(MarchingCubes, ReportsAnEmptySurfaceWithTheFieldRange) {
  std::vector<float> v(8, 0.25f);
  v[0] = 0.0f;
  const auto m = extractIsosurface(Volume({2, 2, 2}, glm::vec3(1.0f), v), 0.5f, 1);
  ASSERT_FALSE(m.ok());
  EXPECT_EQ(m.error().message(), "iso value 0.5 yields no surface (field range [0, 0.25])");
}

TEST(MarchingCubes, RefusesTooSmallGridsAndNonFiniteIso) {
  EXPECT_FALSE(
      extractIsosurface(Volume({1, 4, 4}, glm::vec3(1.0f), std::vector<float>(16, 1.0f)), 0.5f, 1)
          .ok());
  EXPECT_FALSE(extractIsosurface(SphereField(8, 1.0f, 2.0f), std::nanf(""), 1).ok());
}

TEST(MarchingCubes, ReportsMonotonicProgressEndingAtOne) {
  std::vector<double> seen;
  const auto m = extractIsosurface(SphereField(60, 0.05f, 1.0f), 0.0f, 2,
                                   [&](double f) { seen.push_back(f); });
  ASSERT_TRUE(m.ok());
  ASSERT_FALSE(seen.empty());
  EXPECT_EQ(seen.back(), 1.0);
  for (size_t i = 1; i < seen.size(); ++i) EXPECT_GE(seen[i], seen[i - 1]);
}

}  // namespace
}  // namespace metawall::mesh

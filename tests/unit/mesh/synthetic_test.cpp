// Tests of makeSynthetic (synthetic.h): sized to the request, deterministic, closed.
#include "metawall/mesh/synthetic.h"

#include <algorithm>
#include <map>
#include <string>
#include <utility>

#include <gtest/gtest.h>

namespace metawall::mesh {
namespace {

TEST(Synthetic, ListsItsNames) {
  const auto names = syntheticNames();
  EXPECT_EQ(names, (std::vector<std::string>{"engine", "skeleton"}));
}

TEST(Synthetic, RefusesUnknownNamesListingTheKnownOnes) {
  const auto m = makeSynthetic("teapot", 20'000, 1);
  ASSERT_FALSE(m.ok());
  EXPECT_EQ(m.error().message(), "unknown synthetic data set 'teapot' (engine, skeleton)");
}

TEST(Synthetic, RefusesTriangleCountsOutOfRange) {
  EXPECT_FALSE(makeSynthetic("skeleton", 999, 1).ok());
  EXPECT_FALSE(makeSynthetic("engine", 200'000'001, 1).ok());
}

class SyntheticSize : public ::testing::TestWithParam<std::pair<std::string, uint64_t>> {};

TEST_P(SyntheticSize, LandsWithinFivePercentOfTheTarget) {
  const auto& [name, target] = GetParam();
  std::vector<double> progress;
  const auto m = makeSynthetic(name, target, 2, [&](double f) { progress.push_back(f); });
  ASSERT_TRUE(m.ok()) << m.error().message();
  const double count = static_cast<double>(m->triangleCount());
  EXPECT_NEAR(count / static_cast<double>(target), 1.0, 0.05) << m->triangleCount();
  for (uint32_t v : m->indices) ASSERT_LT(v, m->vertexCount());
  ASSERT_FALSE(progress.empty());
  EXPECT_EQ(progress.back(), 1.0);
  EXPECT_TRUE(std::is_sorted(progress.begin(), progress.end()));
}

INSTANTIATE_TEST_SUITE_P(Sizes, SyntheticSize,
                         ::testing::Values(std::pair<std::string, uint64_t>{"skeleton", 1'000},
                                           std::pair<std::string, uint64_t>{"engine", 1'274},
                                           std::pair<std::string, uint64_t>{"skeleton", 20'000},
                                           std::pair<std::string, uint64_t>{"skeleton", 200'000},
                                           std::pair<std::string, uint64_t>{"engine", 20'000},
                                           std::pair<std::string, uint64_t>{"engine", 200'000}),
                         [](const auto& p) {
                           return p.param.first + std::to_string(p.param.second);
                         });

TEST(Synthetic, IsDeterministicAcrossRunsAndThreadCounts) {
  for (const std::string name : {"skeleton", "engine"}) {
    const auto a = makeSynthetic(name, 30'000, 1);
    const auto b = makeSynthetic(name, 30'000, 3);
    ASSERT_TRUE(a.ok() && b.ok());
    EXPECT_EQ(a->positions, b->positions) << name;
    EXPECT_EQ(a->indices, b->indices) << name;
  }
}

TEST(Synthetic, SurfacesAreClosed) {
  for (const std::string name : {"skeleton", "engine"}) {
    const auto m = makeSynthetic(name, 50'000, 2);
    ASSERT_TRUE(m.ok());
    std::map<std::pair<uint32_t, uint32_t>, int> edges;
    for (size_t t = 0; t < m->indices.size(); t += 3) {
      for (int k = 0; k < 3; ++k) {
        const uint32_t a = m->indices[t + static_cast<size_t>(k)],
                       b = m->indices[t + static_cast<size_t>((k + 1) % 3)];
        ++edges[{std::min(a, b), std::max(a, b)}];
      }
    }
    for (const auto& [e, n] : edges)
      ASSERT_EQ(n, 2) << name << ": edge " << e.first << "-" << e.second;
  }
}

}  // namespace
}  // namespace metawall::mesh

#include "metawall/wall/planner.h"

#include <gtest/gtest.h>
#include <cmath>
#include <cstdint>
#include <limits>
#include <numbers>
#include <numeric>
#include <optional>
#include <random>
#include <vector>

#include "metawall/wall/pyramid.h"
#include "test_walls.h"

namespace metawall::wall {
namespace {

using testing::paperWall;

std::vector<LevelSpec> levelsFor(const std::vector<int>& scales) {
  std::vector<LevelSpec> levels;
  for (int s : scales) levels.push_back(LevelSpec{s, std::nullopt});
  return levels;
}

const std::vector<double> kPaperFractions = {1.0, 0.2, 0.1};

// --- renderersPerLevel -------------------------------------------------------------------------

TEST(RenderersPerLevel, GivesPaperSevenTwoOne) {
  auto n = renderersPerLevel(kPaperFractions, 10);
  ASSERT_TRUE(n.ok()) << n.error().message();
  EXPECT_EQ(*n, (std::vector<int>{7, 2, 1}));
}

TEST(RenderersPerLevel, IsExactWhenQuotasAreWhole) {
  auto n = renderersPerLevel(std::vector<double>{5, 3, 2}, 10);
  ASSERT_TRUE(n.ok());
  EXPECT_EQ(*n, (std::vector<int>{5, 3, 2}));
}

TEST(RenderersPerLevel, GivesOneEachWhenThereAreJustEnough) {
  auto n = renderersPerLevel(std::vector<double>{1e6, 1, 1e-3, 7}, 4);
  ASSERT_TRUE(n.ok());
  EXPECT_EQ(*n, (std::vector<int>{1, 1, 1, 1}));
}

TEST(RenderersPerLevel, TakesFromTheLightestAfterRemovalWhenMinimumsOverflow) {
  // Quotas 4.99 / 0.005 / 0.005 / 0.005: floors with at least one are 4/1/1/1 = 7 > 5.
  auto n = renderersPerLevel(std::vector<double>{1, 0.001, 0.001, 0.001}, 5);
  ASSERT_TRUE(n.ok());
  EXPECT_EQ(*n, (std::vector<int>{2, 1, 1, 1}));
}

TEST(RenderersPerLevel, BreaksTiesTowardsTheLowerLevel) {
  auto n = renderersPerLevel(std::vector<double>{1, 1, 1}, 4);
  ASSERT_TRUE(n.ok());
  EXPECT_EQ(*n, (std::vector<int>{2, 1, 1}));
}

TEST(RenderersPerLevel, RejectsFewerRenderersThanLevels) {
  auto n = renderersPerLevel(kPaperFractions, 2);
  ASSERT_FALSE(n.ok());
  EXPECT_NE(n.error().message().find("2 renderers cannot cover 3 levels"), std::string::npos);
  EXPECT_FALSE(renderersPerLevel(kPaperFractions, 0).ok());
  EXPECT_FALSE(renderersPerLevel(kPaperFractions, -5).ok());
}

TEST(RenderersPerLevel, RejectsZeroNegativeAndNonFiniteWork) {
  const double nan = std::numeric_limits<double>::quiet_NaN();
  const double inf = std::numeric_limits<double>::infinity();
  for (double bad : {0.0, -1.0, nan, inf, -inf}) {
    auto n = renderersPerLevel(std::vector<double>{1.0, bad, 0.1}, 10);
    ASSERT_FALSE(n.ok()) << bad;
    EXPECT_NE(n.error().message().find("level 1"), std::string::npos);
  }
}

TEST(RenderersPerLevel, RejectsNoLevels) {
  EXPECT_FALSE(renderersPerLevel(std::vector<double>{}, 10).ok());
}

TEST(RenderersPerLevel, AlwaysDealsEveryRendererAndAtLeastOnePerLevel) {
  std::mt19937_64 rng(20240611);
  std::uniform_int_distribution<int> level_count(1, 8);
  std::uniform_real_distribution<double> log_work(-9.0, 9.0);
  std::uniform_int_distribution<int> extra(0, 300);
  for (int trial = 0; trial < 20000; ++trial) {
    std::vector<double> work(static_cast<size_t>(level_count(rng)));
    for (double& w : work) w = std::pow(10.0, log_work(rng));
    if (trial % 7 == 0) work.assign(work.size(), 0.25);  // all ties
    const int m = static_cast<int>(work.size()) + extra(rng);
    auto n = renderersPerLevel(work, m);
    ASSERT_TRUE(n.ok()) << n.error().message();
    ASSERT_EQ(n->size(), work.size());
    EXPECT_EQ(std::accumulate(n->begin(), n->end(), 0), m);
    for (int count : *n) EXPECT_GE(count, 1);
  }
}

TEST(RenderersPerLevel, HandlesHugeWorkWithoutOverflow) {
  auto n = renderersPerLevel(std::vector<double>{1e308, 1e308, 1e307}, 21);
  ASSERT_TRUE(n.ok());
  EXPECT_EQ(*n, (std::vector<int>{10, 10, 1}));
}

// --- makePlanForCounts: the paper's Table 1 ------------------------------------------------------

struct Table1Case {
  const char* name;
  std::vector<uint64_t> triangles;
};

const std::vector<Table1Case> kTable1 = {
    {"Visible Human", {9'124'090, 1'060'106, 241'988}},
    {"Engine", {617'910, 46'082, 10'728}},
    {"Skeleton", {6'352'801, 664'528, 138'594}},
};

TEST(MakePlanForCounts, DealsSevenTwoOneWithConsecutiveIds) {
  const std::vector<LevelSpec> levels = levelsFor({1, 2, 3});
  auto plan = makePlanForCounts(levels, kPaperFractions, kTable1[0].triangles, 10);
  ASSERT_TRUE(plan.ok()) << plan.error().message();
  ASSERT_EQ(plan->levels.size(), 3u);
  EXPECT_EQ(plan->renderer_count, 10);
  EXPECT_EQ(plan->full_triangles, 9'124'090u);
  EXPECT_EQ(plan->levels[0].renderer_ids, (std::vector<int>{0, 1, 2, 3, 4, 5, 6}));
  EXPECT_EQ(plan->levels[1].renderer_ids, (std::vector<int>{7, 8}));
  EXPECT_EQ(plan->levels[2].renderer_ids, (std::vector<int>{9}));
  for (int k = 0; k < 3; ++k) {
    EXPECT_EQ(plan->levels[k].level, k);
    EXPECT_EQ(plan->levels[k].scale, k + 1);
    EXPECT_EQ(plan->levels[k].lod_fraction, kPaperFractions[k]);
  }
}

TEST(MakePlanForCounts, GivesTable1VisibleHumanPartitionSizes) {
  auto plan = makePlanForCounts(levelsFor({1, 2, 3}), kPaperFractions, kTable1[0].triangles, 10);
  ASSERT_TRUE(plan.ok());
  const auto& l = plan->levels;
  EXPECT_EQ(l[0].triangles, 9'124'090u);
  EXPECT_EQ(l[0].min_triangles_per_renderer, 1'303'441u);
  EXPECT_EQ(l[0].max_triangles_per_renderer, 1'303'442u);
  EXPECT_EQ(l[1].min_triangles_per_renderer, 530'053u);
  EXPECT_EQ(l[1].max_triangles_per_renderer, 530'053u);
  EXPECT_EQ(l[2].min_triangles_per_renderer, 241'988u);
  EXPECT_EQ(l[2].max_triangles_per_renderer, 241'988u);
}

TEST(MakePlanForCounts, GivesTable1PartitionSizesForEveryDataSet) {
  const std::vector<uint64_t> renderers = {7, 2, 1};
  for (const Table1Case& c : kTable1) {
    SCOPED_TRACE(c.name);
    auto plan = makePlanForCounts(levelsFor({1, 2, 3}), kPaperFractions, c.triangles, 10);
    ASSERT_TRUE(plan.ok());
    for (size_t k = 0; k < 3; ++k) {
      const LevelPlan& l = plan->levels[k];
      const uint64_t t = c.triangles[k];
      const uint64_t n = renderers[k];
      ASSERT_EQ(l.renderer_ids.size(), n);
      EXPECT_EQ(l.triangles, t);
      EXPECT_EQ(l.min_triangles_per_renderer, t / n);
      EXPECT_EQ(l.max_triangles_per_renderer, (t + n - 1) / n);
      // Dealt as evenly as possible: the partitions add up to the level.
      EXPECT_LE(l.min_triangles_per_renderer * n, t);
      EXPECT_GE(l.max_triangles_per_renderer * n, t);
    }
  }
}

TEST(MakePlanForCounts, RejectsMismatchedOrBadInput) {
  const std::vector<LevelSpec> levels = levelsFor({1, 2, 3});
  const std::vector<uint64_t> counts = {100, 20, 10};
  EXPECT_FALSE(makePlanForCounts(levels, kPaperFractions, counts, 2).ok());
  EXPECT_FALSE(makePlanForCounts(levels, std::vector<double>{1.0, 0.2}, counts, 10).ok());
  EXPECT_FALSE(
      makePlanForCounts(levels, kPaperFractions, std::vector<uint64_t>{100, 0, 10}, 10).ok());
  EXPECT_FALSE(
      makePlanForCounts(levels, std::vector<double>{1.0, std::nan(""), 0.1}, counts, 10).ok());
  EXPECT_FALSE(makePlanForCounts(levels, std::vector<double>{1.0, 0.0, 0.1}, counts, 10).ok());
  EXPECT_FALSE(makePlanForCounts(levelsFor({1, 1, 3}), kPaperFractions, counts, 10).ok());
  EXPECT_FALSE(makePlanForCounts(std::vector<LevelSpec>{}, std::vector<double>{},
                                 std::vector<uint64_t>{}, 10)
                   .ok());
}

// --- lodFractions --------------------------------------------------------------------------------

TEST(LodFractions, GivesPaperExampleOfAboutHundredTwentyTen) {
  const WallGeometry g = paperWall();
  const std::vector<double> f = lodFractions(g, AcuityModel::coren(), levelsFor(defaultScales(g)));
  ASSERT_EQ(f.size(), 3u);
  EXPECT_EQ(f[0], 1.0);
  // Level 0's edge nearest the gaze: half of 768 px of 1.95 m / 2304 px = 0.325 m at 2 m, 9.2°.
  EXPECT_NEAR(f[1], 2.3 / (2.3 + std::atan(0.325 / 2.0) * 180 / std::numbers::pi), 1e-12);
  EXPECT_NEAR(f[1], 0.20, 0.01);
  EXPECT_NEAR(f[2], 0.11, 0.01);
}

TEST(LodFractions, OverridesWin) {
  const WallGeometry g = paperWall();
  std::vector<LevelSpec> levels = levelsFor({1, 2, 3});
  levels[1].lod_fraction = 0.3;
  levels[2].lod_fraction = 0.05;
  const std::vector<double> f = lodFractions(g, AcuityModel::coren(), levels);
  EXPECT_EQ(f, (std::vector<double>{1.0, 0.3, 0.05}));
}

TEST(LodFractions, StaysNonIncreasingWhenAnOverrideLowersAnInnerLevel) {
  const WallGeometry g = paperWall();
  std::vector<LevelSpec> levels = levelsFor({1, 2, 3});
  levels[1].lod_fraction = 0.05;  // below level 2's computed 0.11
  const std::vector<double> f = lodFractions(g, AcuityModel::coren(), levels);
  EXPECT_EQ(f[1], 0.05);
  EXPECT_EQ(f[2], 0.05);
}

TEST(LodFractions, AreNonIncreasingAndInUnitIntervalOnEveryWall) {
  for (const WallGeometry& g : testing::allWalls()) {
    for (const AcuityModel& a : {AcuityModel::coren(), AcuityModel::guenter2012()}) {
      const std::vector<double> f = lodFractions(g, a, levelsFor(defaultScales(g)));
      ASSERT_FALSE(f.empty());
      EXPECT_EQ(f[0], 1.0);
      for (size_t k = 1; k < f.size(); ++k) {
        EXPECT_GT(f[k], 0.0);
        EXPECT_LE(f[k], f[k - 1]);
      }
    }
  }
}

TEST(ValidateLevels, RejectsBadOverridesAndScales) {
  const WallGeometry g = paperWall();
  std::vector<LevelSpec> levels = levelsFor({1, 2, 3});
  EXPECT_TRUE(validateLevels(g, levels).ok());
  levels[1].lod_fraction = 1.5;
  auto s = validateLevels(g, levels);
  ASSERT_FALSE(s.ok());
  EXPECT_EQ(s.error().message(), "level 1: lod_fraction must be in (0, 1], got 1.5");
  levels[1].lod_fraction = std::nan("");
  EXPECT_FALSE(validateLevels(g, levels).ok());
  levels[1].lod_fraction.reset();
  levels[0].lod_fraction = 0.5;
  EXPECT_FALSE(validateLevels(g, levels).ok());
  levels[0].lod_fraction = 1.0;
  EXPECT_TRUE(validateLevels(g, levels).ok());
  EXPECT_FALSE(validateLevels(g, levelsFor({1, 2})).ok());  // does not cover the wall
}

// --- makePlan ------------------------------------------------------------------------------------

TEST(MakePlan, PlansThePaperWallAsSevenTwoOne) {
  const WallGeometry g = paperWall();
  auto plan = makePlan(g, AcuityModel::coren(), levelsFor(defaultScales(g)), 10, 9'124'090);
  ASSERT_TRUE(plan.ok()) << plan.error().message();
  ASSERT_EQ(plan->levels.size(), 3u);
  EXPECT_EQ(plan->full_triangles, 9'124'090u);
  EXPECT_EQ(plan->levels[0].triangles, 9'124'090u);
  EXPECT_EQ(plan->levels[0].renderer_ids.size(), 7u);
  EXPECT_EQ(plan->levels[1].renderer_ids.size(), 2u);
  EXPECT_EQ(plan->levels[2].renderer_ids.size(), 1u);
  const std::vector<double> f = lodFractions(g, AcuityModel::coren(), levelsFor({1, 2, 3}));
  for (size_t k = 0; k < 3; ++k) {
    EXPECT_EQ(plan->levels[k].lod_fraction, f[k]);
    EXPECT_EQ(plan->levels[k].triangles, static_cast<uint64_t>(std::llround(f[k] * 9'124'090)));
  }
}

TEST(MakePlan, GivesEveryLevelAtLeastOneTriangle) {
  const WallGeometry g = paperWall();
  auto plan = makePlan(g, AcuityModel::coren(), levelsFor({1, 2, 3}), 3, 2);
  ASSERT_TRUE(plan.ok());
  EXPECT_EQ(plan->levels[0].triangles, 2u);
  EXPECT_EQ(plan->levels[1].triangles, 1u);  // round(0.2 * 2) = 0, raised to 1
  EXPECT_EQ(plan->levels[2].triangles, 1u);
}

TEST(MakePlan, HandlesTheLargestModels) {
  const WallGeometry g = paperWall();
  const uint64_t full = std::numeric_limits<uint64_t>::max();
  auto plan = makePlan(g, AcuityModel::coren(), levelsFor({1, 2, 3}), 10, full);
  ASSERT_TRUE(plan.ok());
  EXPECT_EQ(plan->levels[0].triangles, full);
  EXPECT_LT(plan->levels[1].triangles, full);
  EXPECT_EQ(plan->levels[0].max_triangles_per_renderer, full / 7 + 1);
}

TEST(MakePlan, ReportsBadInputWithContext) {
  const WallGeometry g = paperWall();
  const AcuityModel a = AcuityModel::coren();
  auto few = makePlan(g, a, levelsFor({1, 2, 3}), 2, 1000);
  ASSERT_FALSE(few.ok());
  EXPECT_NE(few.error().message().find("at least one"), std::string::npos);
  EXPECT_FALSE(makePlan(g, a, levelsFor({1, 2, 3}), 10, 0).ok());
  auto short_pyramid = makePlan(g, a, levelsFor({1, 2}), 10, 1000);
  ASSERT_FALSE(short_pyramid.ok());
  EXPECT_EQ(short_pyramid.error().message().rfind("levels: ", 0), 0u);
  WallGeometry broken = g;
  broken.viewer_distance_m = 0;
  auto bad_wall = makePlan(broken, a, levelsFor({1, 2, 3}), 10, 1000);
  ASSERT_FALSE(bad_wall.ok());
  EXPECT_EQ(bad_wall.error().message().rfind("wall: viewer_distance_m", 0), 0u);
}

}  // namespace
}  // namespace metawall::wall

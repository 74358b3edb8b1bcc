#include "metawall/wall/from_wall_file.h"

#include <gtest/gtest.h>

#include "metawall/wall/planner.h"
#include "metawall/wall/wall_file.h"

namespace metawall::wall {
namespace {

const std::string kWalls = std::string(METAWALL_SOURCE_DIR) + "/deploy/walls/";

TEST(FromWallFile, PaperWallGivesTheTableOneGeometryAndSevenTwoOne) {
  auto file = wall::loadWallFile(kWalls + "paper-3x3.textproto");
  ASSERT_TRUE(file) << file.error().message();
  const WallGeometry g = geometryOf(*file);
  EXPECT_EQ(g.widthPx(), 3072);
  EXPECT_EQ(g.heightPx(), 2304);
  EXPECT_DOUBLE_EQ(g.viewer_distance_m, 2.0);
  const auto levels = levelSpecsOf(*file);
  EXPECT_EQ(scalesOf(levels), (std::vector<int>{1, 2, 3}));
  auto plan = makePlan(g, acuityOf(*file), levels, file->renderers_size(), 9'124'090);
  ASSERT_TRUE(plan) << plan.error().message();
  ASSERT_EQ(plan->levels.size(), 3u);
  EXPECT_EQ(plan->levels[0].renderer_ids.size(), 7u);
  EXPECT_EQ(plan->levels[1].renderer_ids.size(), 2u);
  EXPECT_EQ(plan->levels[2].renderer_ids.size(), 1u);
  EXPECT_EQ(plan->levels[0].min_triangles_per_renderer, 1'303'441u);
  EXPECT_EQ(plan->levels[0].max_triangles_per_renderer, 1'303'442u);
}

TEST(FromWallFile, ExplicitLevelsAndAcuityPresetAreRead) {
  auto file = wall::loadWallFile(kWalls + "ccv-5x2.textproto");
  ASSERT_TRUE(file) << file.error().message();
  EXPECT_EQ(scalesOf(levelSpecsOf(*file)), (std::vector<int>{1, 2, 3, 5}));
  v1::WallFile guenter = *file;
  guenter.mutable_acuity()->set_preset(v1::Acuity::GUENTER2012);
  EXPECT_NEAR(acuityOf(guenter).e2_deg, (1.0 / 48.0) / 0.022, 1e-12);
  guenter.mutable_acuity()->set_e2_deg(5.0);
  EXPECT_DOUBLE_EQ(acuityOf(guenter).e2_deg, 5.0);
  guenter.mutable_levels(1)->set_lod_fraction(0.5);
  EXPECT_EQ(levelSpecsOf(guenter)[1].lod_fraction, 0.5);
}

}  // namespace
}  // namespace metawall::wall

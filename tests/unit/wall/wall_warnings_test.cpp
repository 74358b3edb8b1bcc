#include "metawall/wall/wall_warnings.h"

#include <gtest/gtest.h>

#include <filesystem>
#include <string>

#include "metawall/wall/wall_file.h"

namespace metawall::wall {
namespace {

// A 3x3 wall with the paper's angles (LOD fractions about 100/20/11 %, three levels) and
// `renderers` renderers.
v1::WallFile paperAngles(int renderers) {
  std::string text = R"(name: "t"
columns: 3
rows: 3
tile_width_px: 64
tile_height_px: 48
width_m: 2.6
height_m: 1.95
viewer_distance_m: 2.0
compositors { id: 0 listen: "127.0.0.1:7000"
  tiles { column: 0 row: 0 } tiles { column: 1 row: 0 } tiles { column: 2 row: 0 }
  tiles { column: 0 row: 1 } tiles { column: 1 row: 1 } tiles { column: 2 row: 1 }
  tiles { column: 0 row: 2 } tiles { column: 1 row: 2 } tiles { column: 2 row: 2 } }
)";
  for (int i = 0; i < renderers; ++i) text += "renderers { id: " + std::to_string(i) + " }\n";
  auto wall = parseWallFile(text, "t.textproto");
  EXPECT_TRUE(wall.ok()) << wall.error().message();
  return wall.ok() ? *wall : v1::WallFile();
}

TEST(WallWarnings, ExampleWallsHaveNone) {
  for (const auto& entry :
       std::filesystem::directory_iterator(std::string(METAWALL_SOURCE_DIR) + "/deploy/walls")) {
    if (entry.path().extension() != ".textproto") continue;
    auto wall = loadWallFile(entry.path().string());
    ASSERT_TRUE(wall.ok()) << wall.error().message();
    EXPECT_EQ(wallWarnings(*wall), std::vector<std::string>{}) << entry.path();
  }
}

TEST(WallWarnings, PaperPlanIsBalancedEnough) {
  EXPECT_TRUE(wallWarnings(paperAngles(10)).empty());  // 7/2/1
}

// Three renderers for three levels: one each, so the fovea's renderer draws the whole model
// while the outer two draw a fifth and a tenth of it.
TEST(WallWarnings, AsManyRenderersAsLevelsIsWarnedWithThePlan) {
  const auto warnings = wallWarnings(paperAngles(3));
  ASSERT_EQ(warnings.size(), 1u);
  const std::string& w = warnings[0];
  EXPECT_TRUE(
      w.starts_with("levels: 3 levels (scales 1/2/3, LOD 100/20/11 %) on 3 renderers are "
                    "planned 1/1/1: the busiest renderer draws 2.3x an even share"))
      << w;
  EXPECT_NE(w.find("use fewer levels or at least 5 renderers"), std::string::npos) << w;
  // That advice holds: five renderers bring the plan within the bound, four do not.
  EXPECT_TRUE(wallWarnings(paperAngles(5)).empty());
  EXPECT_EQ(wallWarnings(paperAngles(4)).size(), 1u);
}

TEST(WallWarnings, OneLevelIsNeverImbalanced) {
  auto wall = paperAngles(3);
  wall.clear_levels();
  wall.add_levels()->set_scale(3);
  EXPECT_TRUE(wallWarnings(wall).empty());
}

}  // namespace
}  // namespace metawall::wall

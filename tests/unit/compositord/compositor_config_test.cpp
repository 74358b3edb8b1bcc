// The option and wall resolution of metawall-compositord (daemons/compositord
// compositor_config.h), without processes: this compositor's tiles, the renderers every frame
// waits for, the pacing parameters, addresses, fragment limits per mode, a bare `--out kms`, the
// master's governor, and the errors for options the wall file cannot satisfy.
#include <gtest/gtest.h>

#include <string>
#include <vector>

#include "compositor_config.h"
#include "metawall/wall/wall_file.h"
#include "temp_dir.h"

namespace metawall::compositord {
namespace {

// 3 x 1 tiles of 64 x 48, four renderers, two compositors: 0 owns the left two tiles and a KMS
// output, 1 the right one and a metrics port.
constexpr char kWall[] = R"(name: "unit"
columns: 3
rows: 1
tile_width_px: 64
tile_height_px: 48
width_m: 3.0
height_m: 0.75
viewer_distance_m: 2.0
frames_in_flight: 3
frame_deadline_ms: 250
background_rgb: 0x102030
target_frame_ms: 20
quality_floor: 0.5
levels { scale: 1 }
levels { scale: 3 }
renderers { id: 0 }
renderers { id: 1 }
renderers { id: 2 }
renderers { id: 3 }
compositors { id: 0 listen: "127.0.0.1:7810" kms_connector: "HDMI-A-1" kms_mode: "1920x1080@60"
  tiles { column: 0 row: 0 } tiles { column: 1 row: 0 } }
compositors { id: 1 listen: "127.0.0.1:7811" metrics_port: 7821 tiles { column: 2 row: 0 } }
)";

class CompositorConfigTest : public ::testing::Test {
 protected:
  CompositorConfigTest() { path = testing::writeFile(dir.file("wall.textproto"), kWall); }
  CompositorDaemonOptions options(uint32_t id) const {
    CompositorDaemonOptions o;
    o.wall_path = path;
    o.id = id;
    return o;
  }

  testing::TempDir dir;
  std::string path;
};

TEST_F(CompositorConfigTest, MasterGetsItsTilesEveryRendererAndTheWallsPacing) {
  auto c = resolveConfig(options(0));
  ASSERT_TRUE(c.ok()) << c.error().message();
  EXPECT_TRUE(c->is_master);
  EXPECT_EQ(c->id, 0u);
  EXPECT_EQ(c->fingerprint, wall::wallFingerprint(c->wall));
  ASSERT_EQ(c->tile_coords.size(), 2u);
  EXPECT_EQ(c->tile_coords[1], (scanout::TileCoord{1, 0}));
  ASSERT_EQ(c->tile_rects.size(), 2u);
  EXPECT_EQ(c->tile_rects[1], (wall::Rect{64, 0, 64, 48}));
  EXPECT_EQ(c->renderers, (std::vector<uint32_t>{0, 1, 2, 3}));
  EXPECT_EQ(c->followers, (std::vector<uint32_t>{1}));
  EXPECT_EQ(c->compositors, 2u);
  EXPECT_EQ(c->frames_in_flight, 3u);
  EXPECT_EQ(c->deadline_ms, 250u);
  EXPECT_EQ(c->background_rgba, scanout::opaqueFromRgb(0x102030));
  EXPECT_EQ(c->listen_address, "127.0.0.1:7810");
  EXPECT_EQ(c->master_address, "127.0.0.1:7810");
  // Foveated: one tile's pixels at any scale.
  EXPECT_EQ(c->limits.viewport_width, 64);
  EXPECT_EQ(c->limits.viewport_height, 48);
  EXPECT_EQ(c->limits.max_scale, pixels::kMaxScale);
  EXPECT_DOUBLE_EQ(c->governor.target_ms, 20.0);
  EXPECT_EQ(c->governor.levels, 2);
  EXPECT_DOUBLE_EQ(c->governor.quality_floor, 0.5);
  EXPECT_EQ(c->governor.frames_in_flight, 3);
}

TEST_F(CompositorConfigTest, OptionsOverrideTheWallFile) {
  auto o = options(1);
  o.listen = "127.0.0.1:0";
  o.master = "10.0.0.1:9000";
  o.deadline_ms = 40;
  o.renderers = std::vector<uint32_t>{3, 1, 3};
  auto c = resolveConfig(o);
  ASSERT_TRUE(c.ok()) << c.error().message();
  EXPECT_FALSE(c->is_master);
  EXPECT_EQ(c->listen_address, "127.0.0.1:0");
  EXPECT_EQ(c->master_address, "10.0.0.1:9000");
  EXPECT_EQ(c->deadline_ms, 40u);
  EXPECT_EQ(c->renderers, (std::vector<uint32_t>{1, 3})) << "sorted, once each";
  ASSERT_EQ(c->tile_coords.size(), 1u);
  EXPECT_EQ(c->tile_coords[0], (scanout::TileCoord{2, 0}));
}

TEST_F(CompositorConfigTest, MasterTargetOptionOverridesTheWallsBudget) {
  auto o = options(0);
  o.target_ms = 0.0;
  auto c = resolveConfig(o);
  ASSERT_TRUE(c.ok()) << c.error().message();
  EXPECT_DOUBLE_EQ(c->governor.target_ms, 0.0) << "--target-ms 0 turns the governor off";
}

TEST_F(CompositorConfigTest, FullresTakesWholeWallViewportsAtScaleOne) {
  auto o = options(0);
  o.mode = wall::ViewMode::kFullres;
  auto c = resolveConfig(o);
  ASSERT_TRUE(c.ok()) << c.error().message();
  EXPECT_EQ(c->limits.viewport_width, 192);
  EXPECT_EQ(c->limits.viewport_height, 48);
  EXPECT_EQ(c->limits.max_scale, 1u);
  EXPECT_EQ(c->governor.levels, 1);
}

TEST_F(CompositorConfigTest, BareKmsOutputTakesConnectorAndModeFromTheWallFile) {
  auto o = options(0);
  o.outs = {"png:/tmp/x", "kms", "kms:DP-1"};
  auto c = resolveConfig(o);
  ASSERT_TRUE(c.ok()) << c.error().message();
  EXPECT_EQ(c->outs,
            (std::vector<std::string>{"png:/tmp/x", "kms:HDMI-A-1@1920x1080@60", "kms:DP-1"}));
  // Compositor 1 has no connector in the wall file: a bare kms stays as it is.
  auto o1 = options(1);
  o1.outs = {"kms"};
  auto c1 = resolveConfig(o1);
  ASSERT_TRUE(c1.ok()) << c1.error().message();
  EXPECT_EQ(c1->outs, (std::vector<std::string>{"kms"}));
}

TEST_F(CompositorConfigTest, ErrorsNameWhatTheWallCannotSatisfy) {
  auto missing = resolveConfig(options(5));
  ASSERT_FALSE(missing.ok());
  EXPECT_EQ(missing.error().message(), path + ": no compositor 5 (the wall has 2)");

  auto o = options(0);
  o.renderers = std::vector<uint32_t>{0, 9};
  auto bad_renderer = resolveConfig(o);
  ASSERT_FALSE(bad_renderer.ok());
  EXPECT_EQ(bad_renderer.error().message(),
            "--renderers: renderer 9 is not in the wall file (0..3)");

  auto t = options(0);
  t.threads = 0;
  auto bad_threads = resolveConfig(t);
  ASSERT_FALSE(bad_threads.ok());
  EXPECT_EQ(bad_threads.error().message(), "--threads 0 must be >= 1");

  auto nowall = options(0);
  nowall.wall_path = dir.file("absent.textproto");
  EXPECT_FALSE(resolveConfig(nowall).ok());
}

TEST(CompositorConfigFullresTest, WallTooLargeForOneFragmentIsRefused) {
  testing::TempDir dir;
  // 3 x 1 tiles of 16384 px: 49152 px wide, beyond a fragment's largest viewport.
  std::string text = kWall;
  text.replace(text.find("tile_width_px: 64"), 17, "tile_width_px: 16384");
  const std::string path = testing::writeFile(dir.file("wall.textproto"), text);
  CompositorDaemonOptions o;
  o.wall_path = path;
  o.mode = wall::ViewMode::kFullres;
  auto c = resolveConfig(o);
  ASSERT_FALSE(c.ok());
  EXPECT_NE(c.error().message().find("--mode fullres: the wall's 49152x48 pixels exceed"),
            std::string::npos)
      << c.error().message();
  o.mode = wall::ViewMode::kFoveated;
  EXPECT_TRUE(resolveConfig(o).ok());
}

TEST_F(CompositorConfigTest, OpenSinksOpensEachOutputInOrder) {
  auto o = options(0);
  o.outs = {"png:" + dir.file("a"), "png:" + dir.file("b")};
  auto c = resolveConfig(o);
  ASSERT_TRUE(c.ok()) << c.error().message();
  auto sinks = openSinks(*c, 30, [] {});
  ASSERT_TRUE(sinks.ok()) << sinks.error().message();
  ASSERT_EQ(sinks->sinks.size(), 2u);
  EXPECT_NE(sinks->sinks[0]->name().find(dir.file("a")), std::string::npos);
  EXPECT_TRUE(sinks->windows.empty());

  c->outs = {"nonsense:x"};
  auto bad = openSinks(*c, 30, [] {});
  ASSERT_FALSE(bad.ok());
  EXPECT_NE(bad.error().message().find("nonsense:x"), std::string::npos) << bad.error().message();
}

}  // namespace
}  // namespace metawall::compositord

// What the launcher checks before any daemon starts (tools/launch preflight.h): the run's options,
// and a data set against the wall as every renderer will check it (renderd's own check), on
// manifests written here.
#include "metawall/launch/preflight.h"

#include <google/protobuf/text_format.h>
#include <gtest/gtest.h>

#include <cmath>
#include <limits>
#include <string>

#include "metawall/v1/manifest.pb.h"
#include "metawall/wall/wall_file.h"
#include "temp_dir.h"

namespace metawall::launch {
namespace {

const std::string kDemoWall = std::string(METAWALL_SOURCE_DIR) + "/deploy/walls/demo-3x3.textproto";

TEST(PreflightTest, RunOptionsNameTheFlagThatIsOutOfRange) {
  LaunchOptions o;
  EXPECT_TRUE(checkRunOptions(o).ok());
  o.fps = 0;
  ASSERT_FALSE(checkRunOptions(o).ok());
  EXPECT_EQ(checkRunOptions(o).error().message(), "--fps 0: must be in [1, 1000]");
  o.fps = 1001;
  EXPECT_FALSE(checkRunOptions(o).ok());
  o.fps = 1000;
  EXPECT_TRUE(checkRunOptions(o).ok());
  for (double t : {0.0, -1.0, 86401.0, std::numeric_limits<double>::quiet_NaN(),
                   std::numeric_limits<double>::infinity()}) {
    o.ready_timeout_s = t;
    const auto s = checkRunOptions(o);
    ASSERT_FALSE(s.ok()) << t;
    EXPECT_NE(s.error().message().find("--ready-timeout"), std::string::npos);
  }
  o.ready_timeout_s = 0.5;
  EXPECT_TRUE(checkRunOptions(o).ok());
}

// A manifest every renderer of `wall` accepts: this build's version, the wall's fingerprint and
// levels, and a foveated partition for each renderer.
v1::DatasetManifest manifestFor(const v1::WallFile& wall) {
  v1::DatasetManifest m;
  m.set_version(2);
  m.set_wall_name(wall.name());
  m.set_wall_fingerprint(wall::wallFingerprint(wall));
  for (int i = 0; i < 3; ++i) {
    m.add_bounds_min(-1);
    m.add_bounds_max(1);
  }
  const auto scales = wall::levelScales(wall);
  for (size_t k = 0; k < scales.size(); ++k) {
    auto* level = m.add_levels();
    level->set_level(static_cast<uint32_t>(k));
    level->set_scale(scales[k]);
  }
  auto* layout = m.add_layouts();
  layout->set_name("foveated");
  for (const auto& r : wall.renderers()) {
    auto* p = layout->add_partitions();
    p->set_renderer_id(r.id());
    p->set_level(0);
    p->set_file("foveated/r" + std::to_string(r.id()) + ".mwp");
  }
  return m;
}

std::string writeManifest(const testing::TempDir& dir, const v1::DatasetManifest& m) {
  std::string text;
  google::protobuf::TextFormat::PrintToString(m, &text);
  return testing::writeFile(dir.file("manifest.textproto"), text);
}

TEST(PreflightTest, ALiveRunsWebListenMustBeHostPort) {
  LaunchOptions o;
  o.live = true;
  for (const char* good : {"0.0.0.0:8080", "127.0.0.1:0", "[::]:80", "wall.lab:8080"}) {
    o.web_listen = good;
    EXPECT_TRUE(checkRunOptions(o).ok()) << good;
  }
  o.web_listen = ":8080";
  EXPECT_FALSE(checkRunOptions(o).ok());
  o.web_listen = "8080";
  const auto s = checkRunOptions(o);
  ASSERT_FALSE(s.ok());
  EXPECT_EQ(s.error().message().rfind("--web-listen: ", 0), 0u) << s.error().message();
  o.web = false;  // --no-web: nothing listens
  EXPECT_TRUE(checkRunOptions(o).ok());
  o.web = true;
  o.live = false;
  EXPECT_TRUE(checkRunOptions(o).ok());
}

TEST(PreflightTest, DatasetOfThisWallPasses) {
  auto wall = wall::loadWallFile(kDemoWall);
  ASSERT_TRUE(wall.ok()) << wall.error().message();
  testing::TempDir dir;
  writeManifest(dir, manifestFor(*wall));
  const auto s = checkDataset(*wall, dir.path(), wall::ViewMode::kFoveated);
  EXPECT_TRUE(s.ok()) << s.error().message();
}

TEST(PreflightTest, DatasetMadeForAnotherWallIsRefusedWithBothWallsNamed) {
  auto wall = wall::loadWallFile(kDemoWall);
  ASSERT_TRUE(wall.ok()) << wall.error().message();
  v1::WallFile other = *wall;
  other.set_name("other-3x3");
  other.set_viewer_distance_m(3.0);
  testing::TempDir dir;
  const std::string manifest = writeManifest(dir, manifestFor(other));
  const auto s = checkDataset(*wall, dir.path(), wall::ViewMode::kFoveated);
  ASSERT_FALSE(s.ok());
  const std::string& m = s.error().message();
  EXPECT_EQ(m.rfind(manifest + ": data set made for wall 'other-3x3'", 0), 0u) << m;
  EXPECT_NE(m.find("this is wall 'demo-3x3'"), std::string::npos) << m;
  EXPECT_NE(m.find("run metawall-prep for this wall"), std::string::npos) << m;
}

TEST(PreflightTest, EveryRendererOfTheWallNeedsItsPartition) {
  auto wall = wall::loadWallFile(kDemoWall);
  ASSERT_TRUE(wall.ok()) << wall.error().message();
  v1::DatasetManifest m = manifestFor(*wall);
  m.mutable_layouts(0)->mutable_partitions()->RemoveLast();  // the last renderer's
  testing::TempDir dir;
  writeManifest(dir, m);
  const auto s = checkDataset(*wall, dir.path(), wall::ViewMode::kFoveated);
  ASSERT_FALSE(s.ok());
  EXPECT_NE(s.error().message().find("layout 'foveated' has no partition for renderer 5"),
            std::string::npos)
      << s.error().message();
  // A mode the data set has no layout for.
  writeManifest(dir, manifestFor(*wall));
  const auto fullres = checkDataset(*wall, dir.path(), wall::ViewMode::kFullres);
  ASSERT_FALSE(fullres.ok());
  EXPECT_NE(fullres.error().message().find("no layout 'fullres' (the data set has: foveated)"),
            std::string::npos)
      << fullres.error().message();
}

TEST(PreflightTest, UnreadableOrOldManifestsAreRefused) {
  auto wall = wall::loadWallFile(kDemoWall);
  ASSERT_TRUE(wall.ok()) << wall.error().message();
  testing::TempDir dir;
  const auto missing = checkDataset(*wall, dir.path(), wall::ViewMode::kFoveated);
  ASSERT_FALSE(missing.ok());
  EXPECT_NE(missing.error().message().find("manifest.textproto: cannot open"), std::string::npos)
      << missing.error().message();
  testing::writeFile(dir.file("manifest.textproto"), "version: \"two\"\n");
  const auto garbled = checkDataset(*wall, dir.path(), wall::ViewMode::kFoveated);
  ASSERT_FALSE(garbled.ok());
  EXPECT_NE(garbled.error().message().find("manifest.textproto:1:"), std::string::npos)
      << garbled.error().message();
  v1::DatasetManifest old = manifestFor(*wall);
  old.set_version(1);
  writeManifest(dir, old);
  const auto s = checkDataset(*wall, dir.path(), wall::ViewMode::kFoveated);
  ASSERT_FALSE(s.ok());
  EXPECT_NE(s.error().message().find("run metawall-prep again"), std::string::npos)
      << s.error().message();
}

// Several viewers: every renderer loads every level's partitions, so a node's data set (written
// for some hosts only) is refused before anything starts, with the reason.
TEST(PreflightTest, SeveralViewersRefuseANodesDataSet) {
  auto wall = wall::loadWallFile(kDemoWall);
  ASSERT_TRUE(wall.ok()) << wall.error().message();
  wall->set_max_viewers(2);
  testing::TempDir dir;
  v1::DatasetManifest m = manifestFor(*wall);
  m.add_nodes("127.0.0.1");
  writeManifest(dir, m);
  const auto s = checkDataset(*wall, dir.path(), wall::ViewMode::kFoveated);
  ASSERT_FALSE(s.ok());
  EXPECT_NE(s.error().message().find("several viewers need the whole wall's data set on every "
                                     "render node"),
            std::string::npos)
      << s.error().message();
}

// A gaze script's viewers (its viewer column) are a handheld each: no more than the wall
// foveates at once (max_viewers, 0 reading as 1).
TEST(PreflightTest, AScriptOfMoreViewersThanTheWallAllowsIsRefused) {
  v1::WallFile wall;
  EXPECT_TRUE(checkScriptViewers(wall, 1, "/s/one.csv"));
  auto refused = checkScriptViewers(wall, 3, "/s/three.csv");
  ASSERT_FALSE(refused);
  EXPECT_EQ(refused.error().message(),
            "gaze script /s/three.csv has 3 viewers; the wall's max_viewers is 1 (wall file field "
            "max_viewers)");
  wall.set_max_viewers(3);
  EXPECT_TRUE(checkScriptViewers(wall, 3, "/s/three.csv"));
  EXPECT_TRUE(checkScriptViewers(wall, 2, "/s/two.csv"));
  wall.set_max_viewers(2);
  auto two = checkScriptViewers(wall, 4, "four.csv");
  ASSERT_FALSE(two);
  EXPECT_EQ(two.error().message(),
            "gaze script four.csv has 4 viewers; the wall's max_viewers is 2 (wall file field "
            "max_viewers)");
}

}  // namespace
}  // namespace metawall::launch

// The launcher's wall copy (tools/launch loopback_wall.h): every address on 127.0.0.1, every port
// one the kernel handed out, distinct, and the copy loads as a valid wall file.
#include <gtest/gtest.h>

#include <set>

#include "metawall/launch/loopback_wall.h"
#include "metawall/wall/wall_file.h"
#include "temp_dir.h"

namespace metawall::launch {
namespace {

v1::WallFile demoWall() {
  auto w =
      wall::loadWallFile(std::string(METAWALL_SOURCE_DIR) + "/deploy/walls/demo-3x3.textproto");
  EXPECT_TRUE(w.ok()) << w.error().message();
  return *w;
}

TEST(LoopbackWallTest, PicksDistinctNonZeroPortsForEverySocket) {
  const auto wall = demoWall();
  auto ports = pickLoopbackPorts(wall);
  ASSERT_TRUE(ports.ok()) << ports.error().message();
  ASSERT_EQ(ports->compositor_listen.size(), 3u);
  ASSERT_EQ(ports->compositor_metrics.size(), 3u);
  ASSERT_EQ(ports->renderer_metrics.size(), 6u);
  std::set<uint16_t> tcp = {ports->stated_query, ports->stated_http};
  for (auto p : ports->compositor_listen) tcp.insert(p);
  for (auto p : ports->compositor_metrics) tcp.insert(p);
  for (auto p : ports->renderer_metrics) tcp.insert(p);
  EXPECT_EQ(tcp.size(), 2u + 3u + 3u + 6u);
  EXPECT_EQ(tcp.count(0), 0u);
  EXPECT_NE(ports->stated_udp, 0);
}

TEST(LoopbackWallTest, CopyPutsEveryAddressOnLoopbackAtTheGivenPorts) {
  auto wall = demoWall();
  wall.mutable_renderers(2)->set_host("render-node-7");
  wall.mutable_compositors(1)->set_listen("10.1.2.3:9000");
  wall.set_keys_file("keys.txt");
  LoopbackPorts p;
  p.stated_udp = 40001;
  p.stated_query = 40002;
  p.stated_http = 40003;
  p.compositor_listen = {41000, 41001, 41002};
  p.compositor_metrics = {42000, 42001, 42002};
  p.renderer_metrics = {43000, 43001, 43002, 43003, 43004, 43005};
  const auto copy = loopbackWall(wall, p, "/etc/walls");
  EXPECT_EQ(copy.stated().udp(), "127.0.0.1:40001");
  EXPECT_EQ(copy.stated().query(), "tcp:127.0.0.1:40002");
  EXPECT_EQ(copy.stated().http(), "127.0.0.1:40003");
  for (const auto& r : copy.renderers()) {
    EXPECT_EQ(r.host(), "127.0.0.1");
    EXPECT_EQ(r.metrics_port(), 43000 + r.id());
  }
  for (const auto& c : copy.compositors()) {
    EXPECT_EQ(c.listen(), "127.0.0.1:" + std::to_string(41000 + c.id()));
    EXPECT_EQ(c.metrics_port(), 42000 + c.id());
    EXPECT_EQ(c.tiles_size(), 3);  // tiles untouched
  }
  EXPECT_EQ(copy.keys_file(), "/etc/walls/keys.txt");
  // Everything else is the same wall.
  EXPECT_EQ(copy.name(), wall.name());
  EXPECT_EQ(copy.tile_width_px(), wall.tile_width_px());
  EXPECT_EQ(copy.frame_deadline_ms(), wall.frame_deadline_ms());
}

TEST(LoopbackWallTest, WrittenCopyLoadsWithTheSameFingerprintForEveryReader) {
  testing::TempDir dir;
  const auto wall = demoWall();
  auto ports = pickLoopbackPorts(wall);
  ASSERT_TRUE(ports.ok());
  const auto copy = loopbackWall(wall, *ports, METAWALL_SOURCE_DIR);
  const auto path = dir.path() / "wall.textproto";
  ASSERT_TRUE(writeWallFile(copy, path).ok());
  auto a = wall::loadWallFile(path.string());
  auto b = wall::loadWallFile(path.string());
  ASSERT_TRUE(a.ok()) << a.error().message();
  ASSERT_TRUE(b.ok());
  EXPECT_EQ(wall::wallFingerprint(*a), wall::wallFingerprint(*b));
  EXPECT_EQ(a->stated().query(), copy.stated().query());
  EXPECT_FALSE(writeWallFile(copy, dir.path() / "no/such/dir/wall.textproto").ok());
}

// A live run's copy: compositor 0 owns every tile, so that its window shows the whole wall, and
// the data set made for the wall still matches it.
TEST(LoopbackWallTest, LiveCopyGivesEveryTileToTheMasterAndKeepsTheFingerprint) {
  testing::TempDir dir;
  const auto wall = demoWall();
  auto ports = pickLoopbackPorts(wall);
  ASSERT_TRUE(ports) << ports.error().message();
  const auto copy = loopbackWall(wall, *ports, "/etc/walls");
  const auto live = liveWall(copy, /*web=*/true, "127.0.0.1:0");
  ASSERT_EQ(live.compositors_size(), 1);
  EXPECT_EQ(live.compositors(0).id(), 0u);
  EXPECT_EQ(live.compositors(0).listen(), copy.compositors(0).listen());
  ASSERT_EQ(live.compositors(0).tiles_size(), 9);
  std::set<std::pair<uint32_t, uint32_t>> tiles;
  for (const auto& t : live.compositors(0).tiles()) tiles.insert({t.column(), t.row()});
  EXPECT_EQ(tiles.size(), 9u);
  EXPECT_EQ(live.renderers_size(), wall.renderers_size());
  // The web section webd and `metawall-ctl pair` read: the defaults written out.
  ASSERT_TRUE(live.has_web());
  EXPECT_EQ(live.web().listen(), "127.0.0.1:0");
  EXPECT_EQ(live.web().first_device(), kDefaultWebFirstDevice);
  EXPECT_EQ(live.web().max_phones(), kDefaultWebMaxPhones);
  EXPECT_TRUE(live.web().public_url().empty());
  // It loads (every tile owned once) with the wall's fingerprint.
  const auto path = dir.path() / "live.textproto";
  ASSERT_TRUE(writeWallFile(live, path));
  auto loaded = wall::loadWallFile(path.string());
  ASSERT_TRUE(loaded) << loaded.error().message();
  EXPECT_EQ(wall::wallFingerprint(*loaded), wall::wallFingerprint(wall));
}

TEST(LoopbackWallTest, LiveCopyKeepsTheWallsPhonesAndDropsTheWebSectionWithoutWeb) {
  auto wall = demoWall();
  wall.mutable_web()->set_listen("0.0.0.0:80");
  wall.mutable_web()->set_first_device(200);
  wall.mutable_web()->set_max_phones(3);
  wall.mutable_web()->set_public_url("http://wall.lab");
  const auto live = liveWall(wall, true, "0.0.0.0:8080");
  EXPECT_EQ(live.web().listen(), "0.0.0.0:8080");
  EXPECT_EQ(live.web().first_device(), 200u);
  EXPECT_EQ(live.web().max_phones(), 3u);
  EXPECT_TRUE(live.web().public_url().empty());
  EXPECT_FALSE(liveWall(wall, false, "0.0.0.0:8080").has_web());
}

}  // namespace
}  // namespace metawall::launch

// Each daemon's command line in a launcher run (tools/launch daemon_argv.h): which daemons, in
// which order, and every flag the options and the set-up put on each.
#include "metawall/launch/daemon_argv.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <string>
#include <vector>

namespace metawall::launch {
namespace {

using Argv = std::vector<std::string>;

// Two renderers and two compositors, ids deliberately not in file order.
v1::WallFile smallWall() {
  v1::WallFile w;
  w.mutable_stated()->set_udp("127.0.0.1:40001");
  w.mutable_stated()->set_query("tcp:127.0.0.1:40002");
  w.add_renderers()->set_id(1);
  w.add_renderers()->set_id(0);
  w.add_compositors()->set_id(1);
  w.add_compositors()->set_id(0);
  return w;
}

RunSetup setup() {
  RunSetup s;
  s.bin_dir = "/opt/mw/bin";
  s.wall_copy = "/runs/a/wall.textproto";
  s.dataset_dir = "/data/skeleton";
  s.out_dir = "/runs/a";
  s.stream_key = "/runs/a/stream.key";
  return s;
}

LaunchOptions options() {
  LaunchOptions o;
  o.frames = 48;
  o.ready_timeout_s = 7.5;
  o.fps = 24;
  return o;
}

TEST(DaemonArgvTest, EveryDaemonInStartOrderReadsTheWallCopy) {
  const auto daemons = runDaemons(smallWall(), options(), setup());
  ASSERT_EQ(daemons.size(), 6u);
  const std::vector<std::string> names = {"stated",        "renderd-1",     "renderd-0",
                                          "compositord-1", "compositord-0", "handheld"};
  const std::vector<DaemonKind> kinds = {DaemonKind::kStated,     DaemonKind::kRenderer,
                                         DaemonKind::kRenderer,   DaemonKind::kCompositor,
                                         DaemonKind::kCompositor, DaemonKind::kHandheld};
  const std::vector<uint32_t> ids = {0, 1, 0, 1, 0, 0};
  const std::vector<std::string> programs = {
      "/opt/mw/bin/metawall-stated",      "/opt/mw/bin/metawall-renderd",
      "/opt/mw/bin/metawall-renderd",     "/opt/mw/bin/metawall-compositord",
      "/opt/mw/bin/metawall-compositord", "/opt/mw/bin/metawall-handheld"};
  for (size_t i = 0; i < daemons.size(); ++i) {
    SCOPED_TRACE(daemons[i].name);
    EXPECT_EQ(daemons[i].name, names[i]);
    EXPECT_EQ(daemons[i].kind, kinds[i]);
    EXPECT_EQ(daemons[i].id, ids[i]);
    ASSERT_FALSE(daemons[i].argv.empty());
    EXPECT_EQ(daemons[i].argv[0], programs[i]);
    const auto& a = daemons[i].argv;
    const auto wall = std::find(a.begin(), a.end(), "--wall");
    ASSERT_NE(wall, a.end());
    ASSERT_NE(wall + 1, a.end());
    EXPECT_EQ(*(wall + 1), "/runs/a/wall.textproto");
  }
  EXPECT_EQ(daemons[0].argv,
            (Argv{"/opt/mw/bin/metawall-stated", "--wall", "/runs/a/wall.textproto", "--stream-key",
                  "/runs/a/stream.key"}));
  // The handheld sends to the copy's stated.
  EXPECT_EQ(daemons[5].argv[2], "127.0.0.1:40001");
}

TEST(DaemonArgvTest, RendererGetsItsIdDataSetAndModeAndCullAndLodOnlyWhenAsked) {
  LaunchOptions o = options();
  o.mode = wall::ViewMode::kFullres;
  EXPECT_EQ(rendererArgv(o, setup(), 4),
            (Argv{"/opt/mw/bin/metawall-renderd", "--wall", "/runs/a/wall.textproto", "--id", "4",
                  "--dataset", "/data/skeleton", "--mode", "fullres", "--stream-key",
                  "/runs/a/stream.key"}));
  o.cull = false;
  o.lod = "exact";
  EXPECT_EQ(rendererArgv(o, setup(), 4),
            (Argv{"/opt/mw/bin/metawall-renderd", "--wall", "/runs/a/wall.textproto", "--id", "4",
                  "--dataset", "/data/skeleton", "--mode", "fullres", "--stream-key",
                  "/runs/a/stream.key", "--no-cull", "--lod", "exact"}));
}

TEST(DaemonArgvTest, CompositorGetsTheRunsFramesWaitFpsAndTilesUnderTheOutput) {
  EXPECT_EQ(compositorArgv(options(), setup(), 1),
            (Argv{"/opt/mw/bin/metawall-compositord", "--wall", "/runs/a/wall.textproto", "--id",
                  "1", "--frames", "48", "--mode", "foveated", "--start-wait-ms", "7500", "--fps",
                  "24", "--stream-key", "/runs/a/stream.key", "--out", "png:/runs/a"}));
  LaunchOptions o = options();
  o.images = false;
  const Argv a = compositorArgv(o, setup(), 1);
  EXPECT_EQ(std::find(a.begin(), a.end(), "--out"), a.end());
  EXPECT_EQ(a.back(), "/runs/a/stream.key");
}

TEST(DaemonArgvTest, OnlyTheMasterGetsTheGovernorsBudgetAndEveryCompositorTheDeadline) {
  LaunchOptions o = options();
  o.target_ms = 12.5;
  o.deadline_ms = 80;
  const Argv master = compositorArgv(o, setup(), 0);
  const Argv follower = compositorArgv(o, setup(), 1);
  const Argv tail_master(master.end() - 6, master.end());
  EXPECT_EQ(tail_master,
            (Argv{"--out", "png:/runs/a", "--target-ms", "12.5", "--deadline-ms", "80"}));
  const Argv tail_follower(follower.end() - 4, follower.end());
  EXPECT_EQ(tail_follower, (Argv{"--out", "png:/runs/a", "--deadline-ms", "80"}));
  EXPECT_EQ(std::find(follower.begin(), follower.end(), "--target-ms"), follower.end());
  // --stats is each start's own (compositorStatsPath), never in the daemon's argv.
  EXPECT_EQ(std::find(master.begin(), master.end(), "--stats"), master.end());
}

TEST(DaemonArgvTest, HandheldIsFrameLockedAndPlaysTheOrbitOrTheScript) {
  LaunchOptions o = options();
  o.orbit_stride = 6;
  EXPECT_EQ(handheldArgv(o, setup(), "127.0.0.1:40001"),
            (Argv{"/opt/mw/bin/metawall-handheld", "--udp", "127.0.0.1:40001", "--device", "1",
                  "--rate", std::to_string(kHandheldRate), "--frame-locked", "--wall",
                  "/runs/a/wall.textproto", "--orbit", "--frames", "48", "--orbit-stride", "6"}));
  RunSetup s = setup();
  s.gaze_script = "/scripts/look.csv";
  s.handheld_device = 7;
  s.handheld_keys_file = "/etc/mw/keys.txt";
  EXPECT_EQ(
      handheldArgv(o, s, "127.0.0.1:40001"),
      (Argv{"/opt/mw/bin/metawall-handheld", "--udp", "127.0.0.1:40001", "--device", "7", "--rate",
            std::to_string(kHandheldRate), "--frame-locked", "--wall", "/runs/a/wall.textproto",
            "--keys", "/etc/mw/keys.txt", "--script", "/scripts/look.csv"}));
}

// A real-time run's handheld plays the script at its own times: not frame-locked, following
// nothing (the launcher adds --start-at-us when the frames begin).
TEST(DaemonArgvTest, ARealtimeRunsHandheldPlaysTheScriptAtItsOwnTimes) {
  LaunchOptions o = options();
  o.realtime = true;
  RunSetup s = setup();
  s.gaze_script = "/scripts/trace.csv";
  EXPECT_EQ(handheldArgv(o, s, "127.0.0.1:40001", "tcp:127.0.0.1:40002"),
            (Argv{"/opt/mw/bin/metawall-handheld", "--udp", "127.0.0.1:40001", "--device", "1",
                  "--rate", std::to_string(kHandheldRate), "--wall", "/runs/a/wall.textproto",
                  "--script", "/scripts/trace.csv", "--realtime"}));
}

// In a run the handheld follows the copy's stated through its query address, proving the run's
// key there, so that it keeps a window ahead of the latched frames and resends it after a
// restart of stated. Without a query address it plays as before, with no key.
TEST(DaemonArgvTest, TheRunsHandheldFollowsStatedsQueryAddressWithTheRunsKey) {
  const LaunchOptions o = options();
  EXPECT_EQ(handheldArgv(o, setup(), "127.0.0.1:40001", "tcp:127.0.0.1:40002"),
            (Argv{"/opt/mw/bin/metawall-handheld",
                  "--udp",
                  "127.0.0.1:40001",
                  "--device",
                  "1",
                  "--rate",
                  std::to_string(kHandheldRate),
                  "--frame-locked",
                  "--wall",
                  "/runs/a/wall.textproto",
                  "--follow",
                  "--stated",
                  "tcp:127.0.0.1:40002",
                  "--stream-key",
                  "/runs/a/stream.key",
                  "--orbit",
                  "--frames",
                  "48",
                  "--orbit-stride",
                  "1"}));
  const auto daemons = runDaemons(smallWall(), o, setup());
  const Argv& handheld = daemons.back().argv;
  ASSERT_NE(std::find(handheld.begin(), handheld.end(), "--follow"), handheld.end());
  const auto stated = std::find(handheld.begin(), handheld.end(), "--stated");
  ASSERT_NE(stated, handheld.end());
  ASSERT_NE(stated + 1, handheld.end());
  EXPECT_EQ(*(stated + 1), "tcp:127.0.0.1:40002");
  // A set-up without a key: --follow alone (the handheld then looks for its credential).
  RunSetup s = setup();
  s.stream_key.clear();
  const Argv keyless = handheldArgv(o, s, "127.0.0.1:40001", "tcp:127.0.0.1:40002");
  EXPECT_NE(std::find(keyless.begin(), keyless.end(), "--follow"), keyless.end());
  EXPECT_EQ(std::find(keyless.begin(), keyless.end(), "--stream-key"), keyless.end());
}

// The run's key goes to every daemon that opens or accepts a stream: the handheld's too, for its
// queries to stated (its packets are signed with the device keys, not the stream key).
TEST(DaemonArgvTest, EveryDaemonGetsTheStreamKeyOnce) {
  const auto daemons = runDaemons(smallWall(), options(), setup());
  for (const auto& d : daemons) {
    SCOPED_TRACE(d.name);
    const auto flag = std::find(d.argv.begin(), d.argv.end(), "--stream-key");
    ASSERT_NE(flag, d.argv.end());
    ASSERT_NE(flag + 1, d.argv.end());
    EXPECT_EQ(*(flag + 1), "/runs/a/stream.key");
    EXPECT_EQ(std::count(d.argv.begin(), d.argv.end(), "--stream-key"), 1);
  }
  // Without a key in the set-up no flag is made up: the daemons look for their credential.
  RunSetup s = setup();
  s.stream_key.clear();
  for (const Argv& a :
       {statedArgv(s), rendererArgv(options(), s, 0), compositorArgv(options(), s, 0)}) {
    EXPECT_EQ(std::find(a.begin(), a.end(), "--stream-key"), a.end());
  }
}

TEST(DaemonArgvTest, EachCompositorStartHasAStatsFileOfItsOwn) {
  EXPECT_EQ(compositorStatsPath("/runs/a", 2, 0), "/runs/a/stats/compositor-2.jsonl");
  EXPECT_EQ(compositorStatsPath("/runs/a", 2, 1), "/runs/a/stats/compositor-2.restart1.jsonl");
  EXPECT_EQ(compositorStatsPath("/runs/a", 0, 3), "/runs/a/stats/compositor-0.restart3.jsonl");
}

// A live run: stated with open queries, the master's window and thumbnail instead of tiles, no
// frame count, no frame-locked handheld; the desktop UI and webd when asked.
TEST(DaemonArgvTest, ALiveRunShowsTheWallInAWindowAndIsSteeredByTheUiAndWebd) {
  LaunchOptions o = options();
  o.live = true;
  o.frames = 0;
  o.overlay = true;
  o.ui = true;
  RunSetup s = setup();
  s.thumbnail = "/runs/a/thumbnail.png";
  s.webd_port_file = "/runs/a/webd.ports";
  s.handheld_device = 7;
  v1::WallFile w = smallWall();
  w.mutable_web()->set_listen("127.0.0.1:0");
  const auto daemons = runDaemons(w, o, s);
  std::vector<std::string> names;
  for (const auto& d : daemons) names.push_back(d.name);
  EXPECT_EQ(names, (std::vector<std::string>{"stated", "renderd-1", "renderd-0", "compositord-1",
                                             "compositord-0", "handheld", "webd"}));
  const Argv& stated = daemons[0].argv;
  EXPECT_NE(std::find(stated.begin(), stated.end(), "--open-queries"), stated.end());
  const Argv& master = daemons[4].argv;
  const auto flag = [](const Argv& a, const std::string& f) {
    const auto it = std::find(a.begin(), a.end(), f);
    return it == a.end() || it + 1 == a.end() ? std::string("(none)") : *(it + 1);
  };
  EXPECT_EQ(flag(master, "--frames"), "0");
  EXPECT_NE(std::find(master.begin(), master.end(), "window:wall"), master.end());
  EXPECT_NE(std::find(master.begin(), master.end(), "thumb:/runs/a/thumbnail.png"), master.end());
  EXPECT_NE(std::find(master.begin(), master.end(), "--overlay"), master.end());
  EXPECT_EQ(flag(master, "--max-fps"), "60");  // a window's refresh, not as fast as it can
  for (const auto& a : master) EXPECT_FALSE(a.starts_with("png:")) << a;
  const Argv& follower = daemons[3].argv;
  EXPECT_EQ(std::count(follower.begin(), follower.end(), "--out"), 0);
  EXPECT_EQ(flag(follower, "--max-fps"), "(none)");  // the master's grants pace it
  EXPECT_EQ(daemons[5].kind, DaemonKind::kHandheld);
  EXPECT_EQ(daemons[5].argv,
            (Argv{"/opt/mw/bin/metawall-handheld", "--wall", "/runs/a/wall.textproto", "--udp",
                  "127.0.0.1:40001", "--device", "7", "--ui"}));
  EXPECT_EQ(daemons[6].kind, DaemonKind::kWebd);
  EXPECT_EQ(daemons[6].argv,
            (Argv{"/opt/mw/bin/metawall-webd", "--wall", "/runs/a/wall.textproto", "--stream-key",
                  "/runs/a/stream.key", "--listen", "127.0.0.1:0", "--port-file",
                  "/runs/a/webd.ports", "--thumbnail", "/runs/a/thumbnail.png"}));
  // Without --ui and with --no-web: neither.
  o.ui = false;
  o.web = false;
  EXPECT_EQ(runDaemons(w, o, s).size(), 5u);
}

TEST(DaemonArgvTest, OverlayReachesEveryCompositorOfAnyRun) {
  LaunchOptions o = options();
  o.overlay = true;
  for (const auto& d : runDaemons(smallWall(), o, setup())) {
    if (d.kind != DaemonKind::kCompositor) continue;
    EXPECT_NE(std::find(d.argv.begin(), d.argv.end(), "--overlay"), d.argv.end()) << d.name;
  }
  for (const auto& d : runDaemons(smallWall(), options(), setup())) {
    EXPECT_EQ(std::find(d.argv.begin(), d.argv.end(), "--overlay"), d.argv.end()) << d.name;
  }
}

// A gaze script of several viewers: a handheld per viewer, each its own device and playing its
// viewer's rows (--viewer), supervised like the one handheld (names, logs, kind).
TEST(DaemonArgvTest, EachViewerOfTheScriptGetsAHandheldOfItsOwn) {
  RunSetup s = setup();
  s.gaze_script = "/scripts/three.csv";
  s.handheld_device = 4;
  s.viewer_devices = {4, 5, 6};
  const auto daemons = runDaemons(smallWall(), options(), s);
  ASSERT_EQ(daemons.size(), 8u);
  const std::vector<std::string> names = {"handheld", "handheld-1", "handheld-2"};
  for (uint32_t v = 0; v < 3; ++v) {
    const DaemonSpec& d = daemons[5 + v];
    SCOPED_TRACE(d.name);
    EXPECT_EQ(d.name, names[v]);
    EXPECT_EQ(d.kind, DaemonKind::kHandheld);
    EXPECT_EQ(d.id, v);
    EXPECT_EQ(d.argv, (Argv{"/opt/mw/bin/metawall-handheld", "--udp", "127.0.0.1:40001", "--device",
                            std::to_string(4 + v), "--rate", std::to_string(kHandheldRate),
                            "--frame-locked", "--wall", "/runs/a/wall.textproto", "--follow",
                            "--stated", "tcp:127.0.0.1:40002", "--stream-key", "/runs/a/stream.key",
                            "--script", "/scripts/three.csv", "--viewer", std::to_string(v)}));
  }
  EXPECT_EQ(handheldName(0), "handheld");
  EXPECT_EQ(handheldName(3), "handheld-3");
  // A real-time trace of several viewers: each handheld plays its viewer's rows at their times.
  LaunchOptions o = options();
  o.realtime = true;
  EXPECT_EQ(handheldArgv(o, s, "127.0.0.1:40001", "tcp:127.0.0.1:40002", 2),
            (Argv{"/opt/mw/bin/metawall-handheld", "--udp", "127.0.0.1:40001", "--device", "6",
                  "--rate", std::to_string(kHandheldRate), "--wall", "/runs/a/wall.textproto",
                  "--script", "/scripts/three.csv", "--realtime", "--viewer", "2"}));
}

// One viewer (no viewer column, or a single device in the set-up): today's one handheld and
// command line, without --viewer.
TEST(DaemonArgvTest, OneViewerKeepsTheOneHandheldWithoutViewerFlag) {
  RunSetup s = setup();
  s.gaze_script = "/scripts/look.csv";
  for (const std::vector<uint32_t>& devices : {std::vector<uint32_t>{}, std::vector<uint32_t>{1}}) {
    s.viewer_devices = devices;
    const auto daemons = runDaemons(smallWall(), options(), s);
    ASSERT_EQ(daemons.size(), 6u);
    EXPECT_EQ(daemons.back().name, "handheld");
    EXPECT_EQ(daemons.back().id, 0u);
    const Argv& a = daemons.back().argv;
    EXPECT_EQ(std::find(a.begin(), a.end(), "--viewer"), a.end());
    EXPECT_EQ(a, handheldArgv(options(), s, "127.0.0.1:40001", "tcp:127.0.0.1:40002"));
    // The viewer argument means nothing with one viewer.
    EXPECT_EQ(a, handheldArgv(options(), s, "127.0.0.1:40001", "tcp:127.0.0.1:40002", 2));
  }
}

TEST(DaemonArgvTest, ViewerDevicesCountOnFromTheFirstOrTakeTheKeysFileInIdOrder) {
  auto unsigned_wall = viewerDevices(3, 1, {}, "");
  ASSERT_TRUE(unsigned_wall) << unsigned_wall.error().message();
  EXPECT_EQ(*unsigned_wall, (std::vector<uint32_t>{1, 2, 3}));
  auto one = viewerDevices(1, 9, {}, "");
  ASSERT_TRUE(one);
  EXPECT_EQ(*one, (std::vector<uint32_t>{9}));
  // A signed wall: the keys file's devices, ascending, one per viewer; the rest stay unused.
  auto signed_wall = viewerDevices(2, 3, {3, 8, 20}, "/etc/mw/keys.txt");
  ASSERT_TRUE(signed_wall) << signed_wall.error().message();
  EXPECT_EQ(*signed_wall, (std::vector<uint32_t>{3, 8}));
  auto all = viewerDevices(3, 3, {3, 8, 20}, "/etc/mw/keys.txt");
  ASSERT_TRUE(all);
  EXPECT_EQ(*all, (std::vector<uint32_t>{3, 8, 20}));
  auto fewer = viewerDevices(3, 3, {3, 8}, "/etc/mw/keys.txt");
  ASSERT_FALSE(fewer);
  EXPECT_EQ(fewer.error().message(),
            "/etc/mw/keys.txt has keys for 2 devices; 3 viewers need a device each (wall file "
            "field keys_file)");
  auto single = viewerDevices(2, 3, {3}, "k.txt");
  ASSERT_FALSE(single);
  EXPECT_EQ(single.error().message(),
            "k.txt has keys for 1 device; 2 viewers need a device each (wall file field "
            "keys_file)");
}

}  // namespace
}  // namespace metawall::launch

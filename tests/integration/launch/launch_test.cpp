// metawall-launch as a real process: the whole stack — stated, six renderd, three
// compositord and a frame-locked handheld — on demo-3x3 with a tiny data set made by
// metawall-prep, each run's own stream key, a daemon that never comes up, keeps crashing or
// refuses its configuration, Ctrl-C while frames run and SIGTERM during start-up (every daemon
// gone within 2 s, the frames made so far written), what is refused before any daemon starts (a
// data set of another wall, a bad script row), a window without a display, and `units` (one
// stream key per wall) checked by systemd-analyze verify. Every daemon picks free loopback
// ports; nothing is left running.
#include <gtest/gtest.h>
#include <signal.h>
#include <sys/stat.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <optional>
#include <regex>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include <fmt/format.h>
#include <nlohmann/json.hpp>

#include "compositord_harness.h"
#include "launch_support.h"
#include "metawall/scanout/png_io.h"
#include "metawall/scanout/stitched_wall_sink.h"
#include "run_program.h"
#include "temp_dir.h"

namespace metawall::testing {
namespace {

namespace fs = std::filesystem;
using namespace std::chrono_literals;
using nlohmann::json;

const std::string kDemoWall = std::string(METAWALL_SOURCE_DIR) + "/deploy/walls/demo-3x3.textproto";

// The gaze script: four rows, the gaze walking from the top-left to the bottom-right.
constexpr double kGaze[4][2] = {{0.2, 0.25}, {0.4, 0.4}, {0.6, 0.6}, {0.8, 0.75}};
std::string gazeScript() {
  std::string s = "t_s,gaze_x,gaze_y,x_axis_x,x_axis_y,y_axis_x,y_axis_y,z_axis_x,z_axis_y,zoom\n";
  for (int i = 0; i < 4; ++i) {
    s += fmt::format("{:.2f},{},{},1,0,0,1,0.3,0.3,1\n", 0.1 * i, kGaze[i][0], kGaze[i][1]);
  }
  return s;
}

// The whole text of a file ("" when it cannot be read).

// The permission bits of a file (0 when it does not exist).
// The frames ffprobe counts in a movie; -1 where ffprobe is not installed (a failed probe fails
// the test).
int movieFrames(const fs::path& movie) {
  if (!fs::exists("/usr/bin/ffprobe")) return -1;
  auto probe =
      runProgram({"/usr/bin/ffprobe", "-v", "error", "-count_frames", "-select_streams", "v:0",
                  "-show_entries", "stream=nb_read_frames", "-of", "csv=p=0", movie.string()},
                 60);
  EXPECT_EQ(probe.exit_code, 0) << probe.err;
  return probe.exit_code == 0 ? std::stoi(probe.out) : 0;
}

unsigned modeOf(const fs::path& path) {
  struct stat st {};
  return ::stat(path.c_str(), &st) == 0 ? st.st_mode & 07777 : 0;
}

class LaunchStackTest : public DemoDataSetTest {
 protected:
  // metawall-launch on the demo wall and this data set, writing to `out`, then `more`.
  static std::vector<std::string> launchArgs(const fs::path& out, std::vector<std::string> more) {
    std::vector<std::string> argv = {binPath("metawall-launch"), "--wall", kDemoWall,   "--dataset",
                                     dataset().string(),         "--out",  out.string()};
    argv.insert(argv.end(), more.begin(), more.end());
    return argv;
  }
};

TEST_F(LaunchStackTest, RunsTheDemoWallWithAGazeScriptAndWritesFramesMovieAndStats) {
  REQUIRE_STACK();
  TempDir dir;
  const auto script = writeFile(dir.file("gaze.csv"), gazeScript());
  const fs::path out = dir.path() / "out";
  auto r = runProgram(launchArgs(out, {"--gaze", script, "--no-progress", "--ready-timeout", "90"}),
                      200);
  ASSERT_EQ(r.exit_code, 0) << r.out << r.err;
  EXPECT_NE(r.out.find("4 frames, median frame"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("gaze-to-photon p50"), std::string::npos) << r.out;

  std::ifstream in(out / "stats.json");
  const json stats = json::parse(in, nullptr, false);
  ASSERT_FALSE(stats.is_discarded());
  EXPECT_EQ(stats["mode"], "foveated");
  ASSERT_EQ(stats["frames"].size(), 4u);
  for (int i = 0; i < 4; ++i) {
    const json& f = stats["frames"][i];
    SCOPED_TRACE(f.dump());
    EXPECT_EQ(f["number"], i + 1);
    // Row i drives frame i + 1 (frame-locked): the gaze in wall pixels of 960 x 720.
    ASSERT_TRUE(f["gaze_px"].is_array());
    EXPECT_NEAR(f["gaze_px"][0].get<double>(), kGaze[i][0] * 960, 1.0);
    EXPECT_NEAR(f["gaze_px"][1].get<double>(), kGaze[i][1] * 720, 1.0);
    ASSERT_EQ(f["viewports"].size(), 3u);
    for (int level = 0; level < 3; ++level) {
      const json& v = f["viewports"][level];
      EXPECT_EQ(v["level"], level);
      EXPECT_EQ(v["scale"], level + 1);
      EXPECT_EQ(v["width"], 320 * (level + 1));
      EXPECT_EQ(v["height"], 240 * (level + 1));
    }
    // Level 0 is centred on the gaze (clamped to the wall).
    const int x0 = f["viewports"][0]["x"];
    EXPECT_EQ(x0, std::clamp(static_cast<int>(std::lround(kGaze[i][0] * 960)) - 160, 0, 640));
    EXPECT_TRUE(f["composite_ms"].is_number());
    EXPECT_TRUE(f["gaze_to_photon_ms"].is_number());
    EXPECT_GT(f["gaze_to_photon_ms"].get<double>(), 0.0);
    EXPECT_TRUE(f["degraded"].is_boolean());
    if (i > 0) {
      EXPECT_GT(f["frame_ms"].get<double>(), 0.0);
    }
    ASSERT_EQ(f["renderers"].size(), 6u);
    uint64_t bytes = 0;
    double busiest_cpu = 0;
    for (const json& rj : f["renderers"]) {
      for (const char* k :
           {"id", "level", "triangles_drawn", "render_ms", "cpu_ms", "bytes_sent"}) {
        EXPECT_TRUE(rj.contains(k)) << k;
      }
      bytes += rj["bytes_sent"].get<uint64_t>();
      busiest_cpu = std::max(busiest_cpu, rj["cpu_ms"].get<double>());
    }
    EXPECT_GT(bytes, 0u);
    // The renderers measured their own CPU time: someone drew something.
    EXPECT_GT(busiest_cpu, 0.0);
    EXPECT_DOUBLE_EQ(f["renderer_cpu_ms_max"].get<double>(), busiest_cpu);
  }
  const json& s = stats["summary"];
  for (const char* k : {"frames", "frame_ms_median", "composite_ms_median", "gaze_to_photon_ms_p50",
                        "gaze_to_photon_ms_p99", "bytes_per_frame", "levels"}) {
    EXPECT_TRUE(s.contains(k)) << k;
  }
  EXPECT_EQ(s["frames"], 4);

  for (uint64_t frame = 1; frame <= 4; ++frame) {
    auto img = scanout::readPng(scanout::wallFramePath(out, frame));
    ASSERT_TRUE(img.ok()) << img.error().message();
    EXPECT_EQ(img->width, 960);
    EXPECT_EQ(img->height, 720);
  }
  EXPECT_FALSE(fs::exists(scanout::wallFramePath(out, 5)));
  ASSERT_TRUE(fs::exists(out / "wall.mp4"));
  EXPECT_GT(fs::file_size(out / "wall.mp4"), 0u);
  if (const int frames = movieFrames(out / "wall.mp4"); frames >= 0) {
    EXPECT_EQ(frames, 4);
  }
  for (const char* log :
       {"stated", "renderd-0", "renderd-5", "compositord-0", "compositord-2", "handheld"}) {
    EXPECT_TRUE(fs::exists(out / "logs" / (std::string(log) + ".log"))) << log;
  }
  EXPECT_TRUE(fs::exists(out / "wall.textproto"));
  // The run's stream key, readable by its owner only.
  EXPECT_EQ(modeOf(out / "stream.key"), 0600u);
  EXPECT_EQ(fileText(out / "stream.key").size(), 65u);  // 64 hex digits and a newline
}

// The command lines of running processes that contain `text` (the daemons of one run name its
// wall copy), for "nothing is left running".
std::string processesMentioning(const std::string& text) {
  std::string found;
  for (const auto& entry : fs::directory_iterator("/proc")) {
    const std::string pid = entry.path().filename().string();
    if (pid.find_first_not_of("0123456789") != std::string::npos) continue;
    const std::string cmd = procCommandLine(entry.path());
    if (cmd.find(text) != std::string::npos) found += pid + ": " + cmd + "\n";
  }
  return found;
}

// The baseline: the same renderers each draw their share of the full LOD over the whole wall at
// s = 1, composited by the same compositors.
// Also: a run into an output directory of an earlier run makes a stream key of its own.
TEST_F(LaunchStackTest, FullresRunHasOneWholeWallViewportPerFrame) {
  REQUIRE_STACK();
  TempDir dir;
  const auto script = writeFile(dir.file("gaze.csv"), gazeScript());
  const fs::path out = dir.path() / "out";
  fs::create_directories(out);
  const std::string earlier_key = std::string(64, '7') + "\n";
  writeFile((out / "stream.key").string(), earlier_key);
  fs::permissions(out / "stream.key", fs::perms::owner_read | fs::perms::owner_write);
  auto r = runProgram(launchArgs(out, {"--gaze", script, "--frames", "2", "--mode", "fullres",
                                       "--no-progress", "--no-movie"}),
                      200);
  ASSERT_EQ(r.exit_code, 0) << r.out << r.err;
  std::ifstream in(out / "stats.json");
  const json stats = json::parse(in, nullptr, false);
  ASSERT_FALSE(stats.is_discarded());
  EXPECT_EQ(stats["mode"], "fullres");
  ASSERT_EQ(stats["frames"].size(), 2u);
  for (const json& f : stats["frames"]) {
    EXPECT_EQ(
        f["viewports"],
        json::array({json(
            {{"level", 0}, {"x", 0}, {"y", 0}, {"width", 960}, {"height", 720}, {"scale", 1}})}));
    ASSERT_EQ(f["renderers"].size(), 6u);
    for (const json& rj : f["renderers"]) EXPECT_GT(rj["bytes_sent"].get<uint64_t>(), 0u);
  }
  EXPECT_TRUE(fs::exists(scanout::wallFramePath(out, 2)));
  EXPECT_FALSE(fs::exists(out / "wall.mp4"));
  // The daemons ran on a new key (they proved it to each other: the frames are whole).
  const std::string key = fileText(out / "stream.key");
  EXPECT_EQ(key.size(), 65u) << key;
  EXPECT_NE(key, earlier_key);
  EXPECT_EQ(modeOf(out / "stream.key"), 0600u);
}

// --no-images: the compositors scan out to nothing; the frames are composited and counted.
TEST_F(LaunchStackTest, NoImagesRunWritesStatsButNoTilesFramesOrMovie) {
  REQUIRE_STACK();
  TempDir dir;
  const auto script = writeFile(dir.file("gaze.csv"), gazeScript());
  const fs::path out = dir.path() / "out";
  auto r = runProgram(
      launchArgs(out, {"--gaze", script, "--frames", "3", "--no-progress", "--no-images"}), 200);
  ASSERT_EQ(r.exit_code, 0) << r.out << r.err;
  std::ifstream in(out / "stats.json");
  const json stats = json::parse(in, nullptr, false);
  ASSERT_FALSE(stats.is_discarded());
  ASSERT_EQ(stats["frames"].size(), 3u);
  EXPECT_EQ(stats["summary"]["frames_degraded"], 0);
  for (const json& f : stats["frames"]) EXPECT_FALSE(f["degraded"].get<bool>());
  EXPECT_FALSE(fs::exists(out / "tiles"));
  EXPECT_FALSE(fs::exists(scanout::wallFramePath(out, 1)));
  EXPECT_FALSE(fs::exists(out / "wall.mp4"));
}

// --realtime: the handheld plays a trace (metawall-handheld trace) at its own times while the
// stack runs free, and stats.json says for each frame after the trace began where its gaze was
// at the swap, how far the drawn gaze was from it, and whether the fovea held it.
TEST_F(LaunchStackTest, ARealtimeRunRecordsTheTracesGazeAtEverySwap) {
  REQUIRE_STACK();
  TempDir dir;
  const std::string trace = dir.file("trace.csv");
  const auto made = runProgram({binPath("metawall-handheld"), "trace", "--wall", kDemoWall, "--out",
                                trace, "--seconds", "30", "--rate", "250"},
                               60);
  ASSERT_EQ(made.exit_code, 0) << made.err;
  const fs::path out = dir.path() / "out";
  // 200 frames: the demo wall runs at up to 200 fps here, and the trace begins 0.3 s into the
  // frames.
  auto r = runProgram(launchArgs(out, {"--gaze", trace, "--realtime", "--frames", "200",
                                       "--no-progress", "--no-images"}),
                      200);
  ASSERT_EQ(r.exit_code, 0) << r.out << r.err;
  EXPECT_NE(r.out.find("the trace's gaze at the swap in the fovea in "), std::string::npos)
      << r.out;
  std::ifstream in(out / "stats.json");
  const json stats = json::parse(in, nullptr, false);
  ASSERT_FALSE(stats.is_discarded());
  ASSERT_EQ(stats["frames"].size(), 200u);
  const json& rt = stats["summary"]["realtime"];
  ASSERT_TRUE(rt.is_object()) << stats["summary"].dump();
  EXPECT_GT(rt["frames"].get<int>(), 0);
  EXPECT_TRUE(rt["in_fovea_share"].is_number());
  size_t with_truth = 0;
  for (const json& f : stats["frames"]) {
    EXPECT_FALSE(f.contains("off_script"));  // nothing is frame-locked
    if (!f.contains("true_gaze_px")) continue;
    ++with_truth;
    EXPECT_TRUE(f["true_gaze_in_fovea"].is_boolean());
  }
  EXPECT_EQ(with_truth, rt["frames"].get<size_t>());
  // Started with the frames, on the launcher's clock, at its own times.
  std::ifstream log_in(out / "logs" / "handheld.log");
  const std::string handheld_log((std::istreambuf_iterator<char>(log_in)),
                                 std::istreambuf_iterator<char>());
  EXPECT_NE(handheld_log.find("sending to"), std::string::npos) << handheld_log;
}

// The pid of the running process whose command line (arguments joined by spaces) contains
// every one of `parts`; 0 when there is none.
pid_t pidOf(const std::vector<std::string>& parts) {
  for (const auto& entry : fs::directory_iterator("/proc")) {
    const std::string pid = entry.path().filename().string();
    if (pid.find_first_not_of("0123456789") != std::string::npos) continue;
    const std::string cmd = procCommandLine(entry.path());
    bool all = !cmd.empty();
    for (const auto& p : parts) all = all && cmd.find(p) != std::string::npos;
    if (all) return static_cast<pid_t>(std::stol(pid));
  }
  return 0;
}

// Waits up to `timeout` until none of `pids` runs; the time it took, or nullopt.
std::optional<double> secondsUntilGone(const std::vector<pid_t>& pids,
                                       std::chrono::milliseconds timeout) {
  const auto t0 = std::chrono::steady_clock::now();
  while (true) {
    const bool any = std::any_of(pids.begin(), pids.end(), isRunning);
    const auto now = std::chrono::steady_clock::now();
    if (!any) return std::chrono::duration<double>(now - t0).count();
    if (now - t0 > timeout) return std::nullopt;
    std::this_thread::sleep_for(5ms);
  }
}

// The command lines of `pids` still running, for a failure message.
std::string describeRunning(const std::vector<pid_t>& pids) {
  std::string out;
  for (pid_t p : pids) {
    if (!isRunning(p)) continue;
    const std::string cmd = procCommandLine(fmt::format("/proc/{}", p));
    out += fmt::format("{}: {}\n", p, cmd);
  }
  return out;
}

// The pid of the launcher writing to `out`.
pid_t launcherPid(const fs::path& out) {
  return pidOf({binPath("metawall-launch") + " ", "--out " + out.string()});
}

// Ctrl-C while frames run: every daemon exits within 2 s of it, by SIGTERM (none needs SIGKILL:
// the launcher reads their STOPPING=1 on the way out), and the frames made so far are written as a
// finished run's are: stats.json, the stitched frames and their movie.
TEST_F(LaunchStackTest, SigintStopsEveryDaemonWithinTwoSecondsAndWritesTheFramesMadeSoFar) {
  REQUIRE_STACK();
  TempDir dir;
  const fs::path out = dir.path() / "out";
  DaemonProcess launch(launchArgs(out, {"--frames", "100000", "--no-progress"}),
                       dir.path() / "launch.log");
  // Wait until every compositor presented 3 frames (one may run a frame ahead of the others),
  // then Ctrl-C.
  for (int c = 0; c < 3; ++c) {
    const auto stats = out / "stats" / fmt::format("compositor-{}.jsonl", c);
    ASSERT_TRUE(waitForLines(stats, 3, 120s)) << launch.log();
  }
  const pid_t launcher = launcherPid(out);
  ASSERT_GT(launcher, 0);
  const std::vector<pid_t> daemons = childrenOf(launcher);
  // stated, six renderd, three compositord and the handheld.
  ASSERT_EQ(daemons.size(), 11u) << launch.log();
  ASSERT_EQ(::kill(launcher, SIGINT), 0);
  const auto gone = secondsUntilGone(daemons, 2s);
  EXPECT_TRUE(gone.has_value()) << "still running 2 s after SIGINT:\n"
                                << describeRunning(daemons) << launch.log();
  const auto code = launch.wait(120s);
  ASSERT_TRUE(code.has_value()) << "did not stop: " << launch.log();
  EXPECT_EQ(*code, 130) << launch.log();
  const std::string log = launch.log();
  EXPECT_NE(log.find("stopping every daemon"), std::string::npos) << log;
  EXPECT_EQ(log.find("SIGKILL"), std::string::npos) << log;
  EXPECT_EQ(processesMentioning((out / "wall.textproto").string()), "");

  // stats.json says how far it got; the frames every compositor presented are stitched and in
  // the movie.
  std::ifstream in(out / "stats.json");
  const json stats = json::parse(in, nullptr, false);
  ASSERT_FALSE(stats.is_discarded());
  ASSERT_GE(stats["frames"].size(), 3u);
  size_t complete = 0;
  for (const json& f : stats["frames"]) {
    if (f["compositors"] != 3) continue;
    ++complete;
    const uint64_t n = f["number"];
    EXPECT_TRUE(fs::exists(scanout::wallFramePath(out, n))) << n;
  }
  EXPECT_GE(complete, 3u);
  EXPECT_NE(log.find(fmt::format("interrupted by SIGINT after {} of 100000 frames",
                                 stats["frames"].size())),
            std::string::npos)
      << log;
  EXPECT_NE(log.find(fmt::format("wall/ ({} frames), wall.mp4", complete)), std::string::npos)
      << log;
  ASSERT_TRUE(fs::exists(out / "wall.mp4"));
  EXPECT_GT(fs::file_size(out / "wall.mp4"), 0u);
  if (const int frames = movieFrames(out / "wall.mp4"); frames >= 0) {
    EXPECT_EQ(static_cast<size_t>(frames), complete);
  }
}

TEST_F(LaunchStackTest, KilledRendererIsRestartedAndRejoinsWhileFramesGoOn) {
  REQUIRE_STACK();
  TempDir dir;
  const fs::path out = dir.path() / "out";
  DaemonProcess launch(launchArgs(out, {"--frames", "300", "--no-progress", "--no-movie"}),
                       dir.path() / "launch.log");
  ASSERT_TRUE(waitForLines(out / "stats" / "compositor-0.jsonl", 5, 120s)) << launch.log();
  const pid_t victim = pidOf({"metawall-renderd", "--id 2 ", out.string()});
  ASSERT_GT(victim, 0);
  ASSERT_EQ(::kill(victim, SIGKILL), 0);
  const auto code = launch.wait(180s);
  ASSERT_TRUE(code.has_value()) << launch.log();
  EXPECT_EQ(*code, 0) << launch.log();
  EXPECT_NE(launch.log().find("renderd-2 was killed by signal 9"), std::string::npos)
      << launch.log();
  EXPECT_NE(launch.log().find("restart 1/3"), std::string::npos) << launch.log();
  std::ifstream log(out / "logs" / "renderd-2.log");
  const std::string text((std::istreambuf_iterator<char>(log)), std::istreambuf_iterator<char>());
  EXPECT_NE(text.find("start 2 of renderd-2"), std::string::npos);

  std::ifstream in(out / "stats.json");
  const json stats = json::parse(in, nullptr, false);
  ASSERT_FALSE(stats.is_discarded());
  ASSERT_EQ(stats["frames"].size(), 300u);
  size_t without_2 = 0;
  for (const json& f : stats["frames"]) {
    for (const json& m : f["missing_renderers"]) without_2 += m == 2 ? 1 : 0;
  }
  EXPECT_GT(without_2, 0u) << "no frame was marked as lacking renderer 2";
  // It came back: the last frames are whole again.
  EXPECT_FALSE(stats["frames"].back()["degraded"].get<bool>()) << stats["frames"].back().dump();
}

// A bin dir of the real programs with one of them replaced by `script`.
fs::path binDirWith(const TempDir& dir, const std::string& replaced, const std::string& script) {
  const fs::path bin = dir.path() / "bin";
  fs::create_directories(bin);
  for (const char* b :
       {"metawall-stated", "metawall-renderd", "metawall-compositord", "metawall-handheld"}) {
    if (b == replaced) {
      writeFile((bin / b).string(), script);
      fs::permissions(bin / b, fs::perms::owner_all);
    } else {
      fs::create_symlink(binPath(b), bin / b);
    }
  }
  return bin;
}

TEST_F(LaunchStackTest, NamesTheDaemonThatNeverSaysReadyAndShowsItsLog) {
  REQUIRE_STACK();
  TempDir dir;
  const auto bin = binDirWith(dir, "metawall-renderd",
                              "#!/bin/sh\necho \"renderd: GPU wedged ($*)\"\nexec sleep 300\n");
  auto r = runProgram(launchArgs(dir.path() / "out", {"--bin-dir", bin.string(), "--frames", "3",
                                                      "--ready-timeout", "6", "--no-progress"}),
                      120);
  EXPECT_EQ(r.exit_code, 1) << r.out << r.err;
  EXPECT_NE(r.err.find("renderd-0 did not say READY=1"), std::string::npos) << r.err;
  EXPECT_NE(r.err.find("renderd: GPU wedged"), std::string::npos) << r.err;
  EXPECT_EQ(r.err.find("compositord-0 did not say READY=1"), std::string::npos) << r.err;
}

TEST_F(LaunchStackTest, DaemonThatKeepsCrashingIsRestartedThenFailsTheRun) {
  REQUIRE_STACK();
  TempDir dir;
  const auto bin = binDirWith(dir, "metawall-renderd",
                              "#!/bin/sh\necho 'renderd: cannot open the partition'\nexit 4\n");
  auto r = runProgram(launchArgs(dir.path() / "out", {"--bin-dir", bin.string(), "--frames", "3",
                                                      "--ready-timeout", "60", "--no-progress"}),
                      120);
  EXPECT_EQ(r.exit_code, 1) << r.out << r.err;
  EXPECT_NE(r.err.find("restart 3/3"), std::string::npos) << r.err;
  EXPECT_NE(r.err.find("failed for good: it exited with status 4 after 3 restart(s)"),
            std::string::npos)
      << r.err;
  EXPECT_NE(r.err.find("cannot open the partition"), std::string::npos) << r.err;
}

// SIGTERM while the launcher waits for a daemon's READY=1 (stated's phase, then the renderers'
// and compositors', which come after the handheld's packets): every daemon it started is gone
// within 2 s, and it exits 143.
TEST_F(LaunchStackTest, SigtermDuringStartUpStopsEveryDaemonWithinTwoSeconds) {
  REQUIRE_STACK();
  struct Case {
    const char* never_ready;  // the program replaced by one that never says READY=1
    const char* last_log;     // the log of the last daemon the phase starts
    size_t daemons;           // the launcher's children by then
  };
  for (const Case& c : {Case{"metawall-stated", "stated.log", 1},
                        Case{"metawall-renderd", "compositord-2.log", 11}}) {
    SCOPED_TRACE(c.never_ready);
    TempDir dir;
    const auto bin =
        binDirWith(dir, c.never_ready, "#!/bin/sh\necho \"up ($*)\"\nexec sleep 300\n");
    const fs::path out = dir.path() / "out";
    DaemonProcess launch(launchArgs(out, {"--bin-dir", bin.string(), "--frames", "3",
                                          "--ready-timeout", "200", "--no-progress"}),
                         dir.path() / "launch.log");
    const auto by = std::chrono::steady_clock::now() + 90s;
    while (!fs::exists(out / "logs" / c.last_log) && std::chrono::steady_clock::now() < by) {
      std::this_thread::sleep_for(10ms);
    }
    ASSERT_TRUE(fs::exists(out / "logs" / c.last_log)) << launch.log();
    const pid_t launcher = launcherPid(out);
    ASSERT_GT(launcher, 0);
    std::vector<pid_t> daemons = childrenOf(launcher);
    const auto all_by = std::chrono::steady_clock::now() + 10s;
    while (daemons.size() < c.daemons && std::chrono::steady_clock::now() < all_by) {
      std::this_thread::sleep_for(10ms);
      daemons = childrenOf(launcher);
    }
    ASSERT_EQ(daemons.size(), c.daemons) << launch.log();
    ASSERT_EQ(::kill(launcher, SIGTERM), 0);
    const auto gone = secondsUntilGone(daemons, 2s);
    EXPECT_TRUE(gone.has_value()) << "still running 2 s after SIGTERM:\n"
                                  << describeRunning(daemons) << launch.log();
    const auto code = launch.wait(60s);
    ASSERT_TRUE(code.has_value()) << "did not stop: " << launch.log();
    EXPECT_EQ(*code, 143) << launch.log();
    EXPECT_NE(launch.log().find("interrupted by SIGTERM after 0 of 3 frames"), std::string::npos)
        << launch.log();
    EXPECT_EQ(launch.log().find("did not say READY=1"), std::string::npos) << launch.log();
  }
}

// A wall of many renderers: the launcher forks them a few per loop pass, so SIGTERM stops the
// starts at once (the rest are never forked) and every daemon started so far is gone within 2 s.
TEST_F(LaunchStackTest, SigtermWhileManyRenderersAreForkedStopsTheStarts) {
  REQUIRE_STACK();
  constexpr int kRenderers = 512;
  TempDir dir;
  std::string wall_text;
  {
    std::istringstream in(fileText(kDemoWall));
    std::string line;
    while (std::getline(in, line)) {
      if (line.rfind("renderers {", 0) == 0) continue;
      wall_text += line + "\n";
    }
    for (int i = 0; i < kRenderers; ++i) {
      wall_text += fmt::format("renderers {{ id: {} host: \"127.0.0.1\" }}\n", i);
    }
  }
  const auto wall = writeFile(dir.file("many.textproto"), wall_text);
  const fs::path data = dir.path() / "data";
  auto prep = runProgram({binPath("metawall-prep"), "--wall", wall, "--out", data.string(),
                          "--synthetic", "skeleton", "--triangles", "20000", "--quiet"},
                         120);
  ASSERT_EQ(prep.exit_code, 0) << prep.err;
  const auto bin = binDirWith(dir, "metawall-renderd", "#!/bin/sh\nexec sleep 300\n");
  const fs::path out = dir.path() / "out";
  DaemonProcess launch(
      {binPath("metawall-launch"), "--wall", wall, "--dataset", data.string(), "--out",
       out.string(), "--bin-dir", bin.string(), "--frames", "3", "--no-progress"},
      dir.path() / "launch.log");
  const auto by = std::chrono::steady_clock::now() + 90s;
  while (!fs::exists(out / "logs" / "renderd-0.log") && std::chrono::steady_clock::now() < by) {
    std::this_thread::sleep_for(2ms);
  }
  ASSERT_TRUE(fs::exists(out / "logs" / "renderd-0.log")) << launch.log();
  const pid_t launcher = launcherPid(out);
  ASSERT_GT(launcher, 0);
  ASSERT_EQ(::kill(launcher, SIGTERM), 0);
  // The daemons it had started when the signal came, and any it forked in the same pass.
  std::vector<pid_t> daemons = childrenOf(launcher);
  const auto gone = secondsUntilGone(daemons, 2s);
  EXPECT_TRUE(gone.has_value()) << "still running 2 s after SIGTERM:\n"
                                << describeRunning(daemons) << launch.log();
  const auto code = launch.wait(60s);
  ASSERT_TRUE(code.has_value()) << "did not stop: " << launch.log();
  EXPECT_EQ(*code, 143) << launch.log();
  size_t started = 0;
  for (const auto& entry : fs::directory_iterator(out / "logs")) {
    started += entry.path().filename().string().rfind("renderd-", 0) == 0 ? 1 : 0;
  }
  EXPECT_LT(started, static_cast<size_t>(kRenderers)) << "every renderer was forked first";
  EXPECT_EQ(processesMentioning((out / "wall.textproto").string()), "");
}

// A daemon that refuses its configuration at set-up (exit code 3, libs/daemon setupFailed) is not
// restarted: the same configuration would fail the same way. The run stops with its message.
TEST_F(LaunchStackTest, DaemonWithASetUpErrorStopsTheRunWithoutRestarts) {
  REQUIRE_STACK();
  TempDir dir;
  const auto bin = binDirWith(dir, "metawall-renderd",
                              "#!/bin/sh\necho 'metawall-renderd: 127.0.0.1:1: bind: Address "
                              "already in use' >&2\nexit 3\n");
  auto r = runProgram(launchArgs(dir.path() / "out", {"--bin-dir", bin.string(), "--frames", "3",
                                                      "--ready-timeout", "60", "--no-progress"}),
                      120);
  EXPECT_EQ(r.exit_code, 3) << r.out << r.err;
  EXPECT_EQ(r.err.find("restart 1/"), std::string::npos) << r.err;
  // Every renderer fails alike; whichever the supervisor hears first stops the run.
  EXPECT_TRUE(std::regex_search(r.err, std::regex("renderd-[0-9]+ exited with status 3, a set-up "
                                                  "error")))
      << r.err;
  EXPECT_NE(r.err.find("Address already in use"), std::string::npos) << r.err;
}

// A data set made for another wall is refused by the renderers' own check before any daemon
// starts: one message, no restarts.
TEST_F(LaunchStackTest, DatasetOfAnotherWallIsRefusedBeforeAnyDaemonStarts) {
  TempDir dir;
  std::string text = fileText(kDemoWall);
  const std::string from = "viewer_distance_m: 2.0";
  ASSERT_NE(text.find(from), std::string::npos);
  text.replace(text.find(from), from.size(), "viewer_distance_m: 2.5");
  text.replace(text.find("name: \"demo-3x3\""), 16, "name: \"near-3x3\"");
  const auto wall = writeFile(dir.file("near.textproto"), text);
  const fs::path out = dir.path() / "out";
  auto r = runProgram({binPath("metawall-launch"), "--wall", wall, "--dataset", dataset().string(),
                       "--out", out.string(), "--no-progress"},
                      30);
  EXPECT_EQ(r.exit_code, 3) << r.out << r.err;
  EXPECT_NE(r.err.find("data set made for wall 'demo-3x3'"), std::string::npos) << r.err;
  EXPECT_NE(r.err.find("this is wall 'near-3x3'"), std::string::npos) << r.err;
  EXPECT_EQ(r.err.find("restart 1/"), std::string::npos) << r.err;
  EXPECT_FALSE(fs::exists(out / "logs")) << "a daemon was started";
}

// A gaze script is read with the handheld's parser before anything starts: a row the handheld
// would refuse stops the launcher with its place and field, and no daemon runs.
TEST_F(LaunchStackTest, BadScriptRowStopsTheRunBeforeAnyDaemonStarts) {
  TempDir dir;
  writeFile(dir.file("gaze.csv"),
            "t_s,gaze_x,gaze_y,x_axis_x,x_axis_y,y_axis_x,y_axis_y,z_axis_x,z_axis_y,zoom\n"
            "  # an indented comment\n"
            "0,0.5,0.5,1,0,0,1,0,0,1\n"
            "0.1,0.5,1.5,1,0,0,1,0,0,1\n");
  auto r = runProgram(launchArgs(dir.path() / "out", {"--gaze", dir.file("gaze.csv")}), 30);
  EXPECT_EQ(r.exit_code, 3) << r.out << r.err;
  EXPECT_NE(r.err.find("--gaze: " + dir.file("gaze.csv") + ":4:"), std::string::npos) << r.err;
  EXPECT_NE(r.err.find("gaze_y: 1.5 is outside [0, 1]"), std::string::npos) << r.err;
  EXPECT_EQ(r.out.find("frames, median"), std::string::npos) << r.out;
  EXPECT_EQ(r.err.find("restart 1/"), std::string::npos) << r.err;
  EXPECT_FALSE(fs::exists(dir.path() / "out" / "logs")) << "a daemon was started";
}

// Without a display, a window (compositord --out window) and the handheld's touch UI (--ui) are
// a clear error, not a run on SDL's offscreen driver that shows nothing.
TEST(LaunchCliTest, WindowAndTouchUiWithoutADisplayAreAnError) {
  const std::vector<std::string> no_display = {"/usr/bin/env",    "-u", "DISPLAY",        "-u",
                                               "WAYLAND_DISPLAY", "-u", "SDL_VIDEODRIVER"};
  const auto with = [&](std::vector<std::string> argv) {
    argv.insert(argv.begin(), no_display.begin(), no_display.end());
    return runProgram(argv, 30);
  };
  const std::string expected = "no display (DISPLAY is not set)";
  TempDir dir;
  const auto key = writeFile(dir.file("stream.key"), std::string(64, '7') + "\n");
  fs::permissions(key, fs::perms::owner_read | fs::perms::owner_write);
  auto window = with({binPath("metawall-compositord"), "--wall", kDemoWall, "--id", "0", "--out",
                      "window", "--stream-key", key, "--port-file", dir.file("ports")});
  EXPECT_EQ(window.exit_code, 3) << window.out << window.err;
  EXPECT_NE(window.err.find("--out 'window': window: " + expected), std::string::npos)
      << window.err;
  EXPECT_FALSE(fs::exists(dir.file("ports"))) << "it started without its window";
  EXPECT_NE(window.err.find("SDL_VIDEODRIVER=offscreen"), std::string::npos) << window.err;
  if (!fs::exists(binPath("metawall-handheld"))) GTEST_SKIP() << "metawall-handheld is not built";
  auto ui = with({binPath("metawall-handheld"), "--server", "127.0.0.1:9", "--device", "1", "--ui",
                  "--wall", kDemoWall});
  EXPECT_EQ(ui.exit_code, 3) << ui.out << ui.err;
  EXPECT_NE(ui.err.find("ui: " + expected), std::string::npos) << ui.err;
  EXPECT_NE(ui.err.find("SDL_VIDEODRIVER=offscreen"), std::string::npos) << ui.err;
}

TEST(LaunchCliTest, HelpVersionAndBadArguments) {
  auto help = runProgram({binPath("metawall-launch"), "--help"}, 10);
  EXPECT_EQ(help.exit_code, 0);
  EXPECT_NE(help.out.find("--dataset"), std::string::npos);
  EXPECT_NE(help.out.find("units"), std::string::npos);
  auto version = runProgram({binPath("metawall-launch"), "--version"}, 10);
  EXPECT_EQ(version.exit_code, 0);
  EXPECT_NE(version.out.find("metawall-launch"), std::string::npos);
  EXPECT_EQ(runProgram({binPath("metawall-launch"), "--wall", kDemoWall}, 10).exit_code, 2);
  EXPECT_EQ(runProgram({binPath("metawall-launch"), "--wall", kDemoWall, "--dataset", "/x", "--out",
                        "/tmp/x", "--mode", "tiled"},
                       10)
                .exit_code,
            2);
  TempDir dir;
  auto no_data = runProgram({binPath("metawall-launch"), "--wall", kDemoWall, "--dataset",
                             dir.file("none"), "--out", dir.file("out")},
                            10);
  EXPECT_EQ(no_data.exit_code, 3);
  EXPECT_NE(no_data.err.find("no manifest.textproto"), std::string::npos) << no_data.err;
  EXPECT_EQ(no_data.err.find("warning"), std::string::npos) << no_data.err;
}

// A wall that runs, but not well (three levels on three renderers), is said before anything else:
// the warning with its plan, then the run goes on to its own checks.
TEST(LaunchCliTest, AWallThatRunsPoorlyIsWarnedWithItsPlan) {
  TempDir dir;
  std::string text =
      "name: \"t\" columns: 3 rows: 3 tile_width_px: 64 tile_height_px: 48\n"
      "width_m: 2.6 height_m: 1.95 viewer_distance_m: 2.0\n"
      "compositors { id: 0 listen: \"127.0.0.1:0\" tiles { column: 0 row: 0 } tiles { column: 1 "
      "row: 0 } tiles { column: 2 row: 0 } tiles { column: 0 row: 1 } tiles { column: 1 row: 1 } "
      "tiles { column: 2 row: 1 } tiles { column: 0 row: 2 } tiles { column: 1 row: 2 } tiles { "
      "column: 2 row: 2 } }\n";
  for (int i = 0; i < 3; ++i) text += "renderers { id: " + std::to_string(i) + " }\n";
  const auto wall = writeFile(dir.file("t.textproto"), text);
  auto r = runProgram({binPath("metawall-launch"), "--wall", wall, "--dataset", dir.file("none"),
                       "--out", dir.file("out")},
                      10);
  EXPECT_EQ(r.exit_code, 3) << r.err;
  EXPECT_NE(r.err.find("metawall-launch: " + wall +
                       ": warning: levels: 3 levels (scales 1/2/3, LOD 100/20/11 %) on 3 "
                       "renderers are planned 1/1/1"),
            std::string::npos)
      << r.err;
  EXPECT_NE(r.err.find("no manifest.textproto"), std::string::npos) << r.err;
}

// ---------------------------------------------------------------------------------------------
// deploy/systemd

// A wall over three hosts with a USB pointer and the web handheld (beside the master).
std::string clusterWallText() {
  std::ifstream in(kDemoWall);
  std::stringstream ss;
  ss << in.rdbuf();
  std::string text = ss.str();
  auto replace = [&](const std::string& from, const std::string& to) {
    for (size_t p = text.find(from); p != std::string::npos; p = text.find(from, p + to.size())) {
      text.replace(p, from.size(), to);
    }
  };
  replace("stated { udp: \"127.0.0.1:7700\" query: \"tcp:127.0.0.1:7701\"",
          "stated { udp: \"10.0.0.1:7700\" query: \"tcp:10.0.0.1:7701\"");
  replace("host: \"127.0.0.1\"", "host: \"10.0.0.2\"");
  replace("listen: \"127.0.0.1:", "listen: \"10.0.0.1:");
  text +=
      "usb_pointers { vendor_id: 0x046d product_id: 0xc077 kind: RELATIVE_MOUSE device_id: 50 }\n";
  text += "keys_file: \"keys.txt\"\n";  // signed: stated's drop-in loads it as a credential
  text += "web { listen: \"0.0.0.0:8080\" }\n";
  return text;
}

TEST(LaunchUnitsTest, GeneratedUnitsPassSystemdAnalyzeVerify) {
  auto probe = runProgram({"/usr/bin/env", "systemd-analyze", "--version"}, 20);
  if (probe.exit_code != 0) {
    GTEST_SKIP() << "systemd-analyze cannot run here: " << probe.err;
  }
  for (const char* b : {"metawall-stated", "metawall-renderd", "metawall-compositord"}) {
    if (!fs::exists(binPath(b))) GTEST_SKIP() << binPath(b) << " is not built yet";
  }
  TempDir dir;
  const auto wall = writeFile(dir.file("cluster.textproto"), clusterWallText());
  const fs::path bin_dir = fs::path(binPath("metawall-launch")).parent_path();
  for (const std::string node : {"10.0.0.1", "10.0.0.2"}) {
    SCOPED_TRACE(node);
    const fs::path out = dir.path() / node;
    auto r = runProgram(
        {binPath("metawall-launch"), "units", "--wall", wall, "--node", node, "--out", out.string(),
         "--bin-dir", bin_dir.string(), "--config-dir", (out / "metawall").string()},
        20);
    ASSERT_EQ(r.exit_code, 0) << r.out << r.err;
    std::vector<std::string> units;
    if (node == "10.0.0.1") {
      EXPECT_NE(r.out.find("metawall-stated.service metawall-compositord@0.service "
                           "metawall-compositord@1.service metawall-compositord@2.service"),
                std::string::npos)
          << r.out;
      EXPECT_TRUE(fs::exists(out / "udev/70-metawall-usb-pointers.rules"));
      EXPECT_TRUE(fs::exists(out / "systemd/metawall-stated.service.d/keys.conf"));
      // Only stated reads the device keys: the hint to install them is for its node alone.
      EXPECT_NE(r.out.find("keys: install keys.txt"), std::string::npos) << r.out;
      units = {"metawall-stated.service", "metawall-compositord@0.service",
               "metawall-compositord@2.service"};
      // The web handheld beside the master, which writes it the wall's thumbnail.
      EXPECT_NE(r.out.find("metawall-webd.service"), std::string::npos) << r.out;
      EXPECT_TRUE(fs::exists(out / "systemd/metawall-compositord@0.service.d/thumbnail.conf"));
      EXPECT_NE(r.out.find("executable: webd"), std::string::npos) << r.out;
      // systemd-analyze verify wants the program the unit runs.
      if (fs::exists(binPath("metawall-webd"))) units.push_back("metawall-webd.service");
    } else {
      EXPECT_NE(r.out.find("metawall-renderd@5.service"), std::string::npos) << r.out;
      EXPECT_FALSE(fs::exists(out / "systemd/metawall-compositord@.service"));
      EXPECT_EQ(r.out.find("keys:"), std::string::npos) << r.out;
      EXPECT_FALSE(fs::exists(out / "systemd/metawall-stated.service.d"));
      EXPECT_FALSE(fs::exists(out / "systemd/metawall-webd.service"));
      units = {"metawall-renderd@0.service", "metawall-renderd@5.service"};
    }
    EXPECT_TRUE(fs::exists(out / "metawall/wall.textproto"));
    // The wall's stream key beside the wall copy, and every daemon unit loads it.
    const fs::path key = out / "metawall" / "stream.key";
    EXPECT_EQ(modeOf(key), 0600u);
    const std::string key_text = fileText(key);
    EXPECT_EQ(key_text.size(), 65u);
    EXPECT_NE(r.out.find("stream key: made " + key.string()), std::string::npos) << r.out;
    for (const auto& entry : fs::directory_iterator(out / "systemd")) {
      if (entry.path().extension() != ".service") continue;
      EXPECT_NE(fileText(entry.path()).find("LoadCredential=stream-key:" + key.string() + "\n"),
                std::string::npos)
          << entry.path();
    }
    // Run again: the wall's key is kept (its other nodes hold a copy), the units written anew.
    auto again = runProgram(
        {binPath("metawall-launch"), "units", "--wall", wall, "--node", node, "--out", out.string(),
         "--bin-dir", bin_dir.string(), "--config-dir", (out / "metawall").string()},
        20);
    ASSERT_EQ(again.exit_code, 0) << again.out << again.err;
    EXPECT_NE(again.out.find("stream key: kept " + key.string()), std::string::npos) << again.out;
    EXPECT_EQ(fileText(key), key_text);
    std::string cmd = fmt::format(
        "cd '{}' && SYSTEMD_UNIT_PATH='{}:' systemd-analyze verify "
        "--man=no metawall.target",
        (out / "systemd").string(), (out / "systemd").string());
    for (const auto& u : units) cmd += " " + u;
    auto v = runProgram({"/bin/sh", "-c", cmd + " 2>&1"}, 60);
    EXPECT_EQ(v.exit_code, 0) << cmd << "\n" << v.out;
    // Warnings (an unknown directive, a bad value) do not fail verify: none may name our units.
    EXPECT_EQ(v.out.find("metawall"), std::string::npos) << cmd << "\n" << v.out;
  }
  // The check is real: a broken unit fails it.
  const fs::path broken = dir.path() / "10.0.0.2" / "systemd" / "metawall-renderd@.service";
  std::string text;
  {
    std::ifstream in(broken);
    std::stringstream ss;
    ss << in.rdbuf();
    text = ss.str();
  }
  text.replace(text.find("Type=notify"), 11, "Type=notifyy");
  writeFile(broken.string(), text);
  auto v = runProgram({"/bin/sh", "-c",
                       fmt::format("cd '{}' && systemd-analyze verify --man=no "
                                   "metawall-renderd@1.service 2>&1",
                                   broken.parent_path().string())},
                      60);
  EXPECT_NE(v.out.find("metawall-renderd@.service"), std::string::npos) << v.out;
}

}  // namespace
}  // namespace metawall::testing

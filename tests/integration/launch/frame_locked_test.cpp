// Frame-locked launcher runs that must show their script frame for frame: stated killed (SIGKILL,
// and SIGTERM) in the middle of a run, which the launcher restarts and the handheld follows with
// its window again, and a run longer than the 4,096 packets stated keeps pending per device. Each
// check reads the frames' state_frame from the compositors' own stats lines and holds the run's
// summary (frames_off_script) to them: a frame that showed another frame's state is counted, and
// a run that had one never says 0 degraded.
#include <gtest/gtest.h>
#include <signal.h>

#include <algorithm>
#include <chrono>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <map>
#include <sstream>
#include <string>
#include <thread>
#include <tuple>
#include <vector>

#include <fmt/format.h>
#include <nlohmann/json.hpp>

#include "compositord_harness.h"
#include "launch_support.h"
#include "run_program.h"
#include "temp_dir.h"

namespace metawall::testing {
namespace {

namespace fs = std::filesystem;
using namespace std::chrono_literals;
using nlohmann::json;

const std::string kDemoWall = std::string(METAWALL_SOURCE_DIR) + "/deploy/walls/demo-3x3.textproto";

// One tile of 64 x 48, one renderer, one compositor: thousands of frames in seconds.
constexpr const char* kTinyWall = R"(name: "tiny"
columns: 1
rows: 1
tile_width_px: 64
tile_height_px: 48
width_m: 2.0
height_m: 1.5
viewer_distance_m: 2.0
acuity { preset: COREN }
stated { udp: "127.0.0.1:7700" query: "tcp:127.0.0.1:7701" http: "127.0.0.1:7702" }
renderers { id: 0 host: "127.0.0.1" }
compositors { id: 0 listen: "127.0.0.1:7710" tiles { column: 0 row: 0 } }
frames_in_flight: 2
frame_deadline_ms: 500
)";

size_t countOf(const std::string& text, const std::string& what) {
  size_t n = 0;
  for (size_t at = text.find(what); at != std::string::npos; at = text.find(what, at + 1)) ++n;
  return n;
}

// Per frame, the state the compositors' stats lines say it showed (the smallest over their
// lines, as the merge takes it): every line of every start under out/stats.
std::map<uint64_t, uint64_t> stateFrames(const fs::path& out) {
  std::map<uint64_t, uint64_t> frames;
  for (const auto& file : fs::directory_iterator(out / "stats")) {
    std::ifstream in(file.path());
    std::string line;
    while (std::getline(in, line)) {
      const json j = json::parse(line, nullptr, false);
      if (j.is_discarded() || !j.contains("state_frame")) continue;
      const uint64_t frame = std::stoull(j["frame"].get<std::string>());
      const uint64_t state = std::stoull(j["state_frame"].get<std::string>());
      const auto [it, added] = frames.emplace(frame, state);
      if (!added) it->second = std::min(it->second, state);
    }
  }
  return frames;
}

size_t lineCount(const fs::path& path) {
  std::ifstream in(path);
  return static_cast<size_t>(
      std::count(std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>(), '\n'));
}

// The pid of the run's stated (its command line names the run's wall copy); 0 when none runs.
pid_t statedOf(const fs::path& out) {
  const std::string wall = (out / "wall.textproto").string();
  for (const auto& entry : fs::directory_iterator("/proc")) {
    const std::string pid = entry.path().filename().string();
    if (pid.find_first_not_of("0123456789") != std::string::npos) continue;
    std::string cmd = fileText(entry.path() / "cmdline");
    std::replace(cmd.begin(), cmd.end(), '\0', ' ');
    if (cmd.find("metawall-stated ") != std::string::npos && cmd.find(wall) != std::string::npos) {
      return static_cast<pid_t>(std::stol(pid));
    }
  }
  return 0;
}

json readStats(const fs::path& out) {
  std::ifstream in(out / "stats.json");
  return json::parse(in, nullptr, false);
}

class FrameLockedTest : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    data_ = new TempDir();
    writeFile(data_->file("tiny.textproto"), kTinyWall);
    for (const auto& [wall, out, triangles] :
         {std::tuple{kDemoWall, "demo", "20000"},
          std::tuple{data_->file("tiny.textproto"), "tiny", "2000"}}) {
      auto r = runProgram(
          {binPath("metawall-prep"), "--wall", wall, "--out", (data_->path() / out).string(),
           "--synthetic", "skeleton", "--triangles", triangles, "--quiet"},
          120);
      if (r.exit_code != 0) prep_err_ += r.err;
    }
  }
  static void TearDownTestSuite() {
    delete data_;
    data_ = nullptr;
  }
  void SetUp() override { ASSERT_TRUE(prep_err_.empty()) << prep_err_; }

  static std::vector<std::string> launchArgs(const std::string& wall, const std::string& data,
                                             const fs::path& out, std::vector<std::string> more) {
    std::vector<std::string> argv = {binPath("metawall-launch"),
                                     "--wall",
                                     wall,
                                     "--dataset",
                                     (data_->path() / data).string(),
                                     "--out",
                                     out.string(),
                                     "--no-progress",
                                     "--no-images",
                                     "--no-movie"};
    argv.insert(argv.end(), more.begin(), more.end());
    return argv;
  }

  // A 600-frame orbit on the demo wall whose stated gets `signo` once 60 frames were presented.
  void killStatedMidRun(int signo);

  static TempDir* data_;
  static std::string prep_err_;
};
TempDir* FrameLockedTest::data_ = nullptr;
std::string FrameLockedTest::prep_err_;

void FrameLockedTest::killStatedMidRun(int signo) {
  constexpr uint64_t kFrames = 600;
  TempDir dir;
  const fs::path out = dir.path() / "out";
  DaemonProcess launch(launchArgs(kDemoWall, "demo", out, {"--frames", std::to_string(kFrames)}),
                       dir.file("launch.log"));
  const auto deadline = std::chrono::steady_clock::now() + 120s;
  pid_t stated = 0;
  while (std::chrono::steady_clock::now() < deadline && launch.running()) {
    if (lineCount(out / "stats" / "compositor-0.jsonl") >= 60 && (stated = statedOf(out)) > 0) {
      break;
    }
    std::this_thread::sleep_for(5ms);
  }
  ASSERT_GT(stated, 0) << "the run never reached frame 60:\n" << launch.log();
  ASSERT_EQ(::kill(stated, signo), 0);
  const auto code = launch.wait(180s);
  ASSERT_TRUE(code.has_value()) << launch.log();
  ASSERT_EQ(*code, 0) << launch.log();
  EXPECT_NE(launch.log().find("stated"), std::string::npos);

  const json stats = readStats(out);
  ASSERT_FALSE(stats.is_discarded());
  ASSERT_EQ(stats["summary"]["frames"], kFrames);
  // What the frames really showed: frame N of the orbit expects orbit frame N's state.
  const auto shown = stateFrames(out);
  ASSERT_EQ(shown.size(), kFrames);
  std::vector<uint64_t> wrong;
  for (const auto& [frame, state] : shown) {
    if (state != frame) wrong.push_back(frame);
  }
  SCOPED_TRACE(fmt::format("off-script frames: {}", fmt::join(wrong, ",")));
  ASSERT_TRUE(stats["summary"]["frames_off_script"].is_number());
  EXPECT_EQ(stats["summary"]["frames_off_script"].get<size_t>(), wrong.size());
  EXPECT_GE(stats["summary"]["frames_degraded"].get<size_t>(), wrong.size());
  for (const json& f : stats["frames"]) {
    const uint64_t n = f["number"];
    EXPECT_EQ(f["state_frame"].get<uint64_t>(), shown.at(n));
    EXPECT_EQ(f["off_script"].get<bool>(), shown.at(n) != n) << f.dump();
  }
  const std::string line =
      fmt::format("{} degraded ({} off-script)", stats["summary"]["frames_degraded"].get<size_t>(),
                  wrong.size());
  EXPECT_NE(launch.log().find(line), std::string::npos) << launch.log();

  // stated was away for a while: the frames drawn meanwhile showed the last state known before.
  ASSERT_FALSE(wrong.empty());
  // They are one stretch: every frame before the kill and every frame after stated came back and
  // the handheld sent its window again is right, so the run recovered well before its end.
  EXPECT_EQ(wrong.back() - wrong.front() + 1, wrong.size());
  EXPECT_GT(wrong.front(), 60u);
  EXPECT_LT(wrong.back(), kFrames);
  // Of them, those the restarted stated latched before the handheld's window reached it (a state
  // not from before the kill: none, or a packet of the old window sent again meanwhile) are few:
  // the handheld dials stated again as soon as the renderers do. How few depends on how soon the
  // handheld's process runs again on a loaded machine (30-66 measured): at most a fifth of the run.
  size_t latched_early = 0;
  for (uint64_t frame : wrong) latched_early += shown.at(frame) >= wrong.front() ? 1 : 0;
  for (uint64_t frame : wrong) latched_early += shown.at(frame) == 0 ? 1 : 0;
  EXPECT_LE(latched_early, kFrames / 5);
  fmt::print(
      "{} of {} frames off-script (frames {}..{}), {} of them latched by the restarted "
      "stated before the handheld's window reached it\n",
      wrong.size(), kFrames, wrong.front(), wrong.back(), latched_early);
  // The handheld followed the restarted stated: a second stream, and its window sent again.
  const std::string handheld = fileText(out / "logs" / "handheld.log");
  EXPECT_GE(countOf(handheld, "following the wall through stated"), 2u) << handheld;
}

TEST_F(FrameLockedTest, StatedKilledMidRunIsFollowedAndItsOffScriptFramesAreCounted) {
  REQUIRE_STACK();
  killStatedMidRun(SIGKILL);
}

TEST_F(FrameLockedTest, StatedStoppedMidRunIsFollowedAndItsOffScriptFramesAreCounted) {
  REQUIRE_STACK();
  killStatedMidRun(SIGTERM);
}

// More frames than stated keeps pending per device (4,096): the handheld sends only its window
// ahead of the newest latched frame, so every frame finds its own packet and stated's pending
// packets stay bounded by the window.
TEST_F(FrameLockedTest, ARunLongerThanStatedsPendingPacketsShowsEveryFramesOwnState) {
  REQUIRE_STACK();
  constexpr uint64_t kFrames = 4500;
  TempDir dir;
  const fs::path out = dir.path() / "out";
  DaemonProcess launch(
      launchArgs(data_->file("tiny.textproto"), "tiny", out, {"--frames", std::to_string(kFrames)}),
      dir.file("launch.log"));
  // stated's pending packets while the run goes, from its /metrics (the wall copy's port).
  double most_pending = -1;
  const auto deadline = std::chrono::steady_clock::now() + 150s;
  uint16_t metrics_port = 0;
  while (std::chrono::steady_clock::now() < deadline && launch.running()) {
    if (metrics_port == 0) {
      const std::string copy = fileText(out / "wall.textproto");
      const size_t at = copy.find("http: \"127.0.0.1:");
      if (at != std::string::npos) {
        metrics_port = static_cast<uint16_t>(std::stoi(copy.substr(at + 17)));
      }
    }
    if (metrics_port != 0 && lineCount(out / "stats" / "compositor-0.jsonl") > 0) {
      std::istringstream metrics(fetchMetrics(metrics_port));
      const std::string name = "metawall_stated_pending_packets ";
      for (std::string line; std::getline(metrics, line);) {
        if (line.rfind(name, 0) == 0) {
          most_pending = std::max(most_pending, std::stod(line.substr(name.size())));
        }
      }
    }
    std::this_thread::sleep_for(50ms);
  }
  const auto code = launch.wait(30s);
  ASSERT_TRUE(code.has_value()) << launch.log();
  ASSERT_EQ(*code, 0) << launch.log();

  const json stats = readStats(out);
  ASSERT_FALSE(stats.is_discarded());
  ASSERT_EQ(stats["frames"].size(), kFrames);
  for (const json& f : stats["frames"]) {
    ASSERT_EQ(f["state_frame"], f["number"]) << f.dump();
    ASSERT_FALSE(f["off_script"].get<bool>()) << f.dump();
  }
  EXPECT_EQ(stats["summary"]["frames_off_script"], 0);
  const auto shown = stateFrames(out);
  ASSERT_EQ(shown.size(), kFrames);
  for (const auto& [frame, state] : shown) ASSERT_EQ(state, frame);
  EXPECT_NE(launch.log().find("(0 off-script)"), std::string::npos) << launch.log();
  // The window (512 by default) and the few packets kept for the frames that can still be
  // latched, far from the 4,096 of stated's cap.
  ASSERT_GE(most_pending, 0) << "stated's /metrics never answered with its pending packets";
  fmt::print("{} frames; stated held at most {} pending packets\n", kFrames, most_pending);
  EXPECT_LE(most_pending, 1024);
}

}  // namespace
}  // namespace metawall::testing

// The whole stack on loopback: metawall-launch runs 1 stated, 10 renderd and 9
// compositord on the paper's 3x3 wall at 128 x 96 tiles with a frame-locked scripted handheld;
// stats.json and the stitched frames are checked; then faults, each its own run: a renderer
// killed with SIGKILL, a compositor killed and restarted, stated flooded with garbage, the
// handheld stopped. Every wait is bounded; every run is stopped at the end.
#include <arpa/inet.h>
#include <gtest/gtest.h>
#include <netinet/in.h>
#include <signal.h>
#include <sys/socket.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <cmath>
#include <fstream>
#include <random>
#include <set>
#include <thread>

#include <fmt/format.h>

#include "metawall/state/packet_codec.h"
#include "metawall/state/query_client.h"
#include "metawall/state/state_service.h"
#include "stack_support.h"

namespace metawall::testing {
namespace {

namespace fs = std::filesystem;
using namespace std::chrono_literals;
using nlohmann::json;

constexpr int kTileW = 128, kTileH = 96;  // a 384 x 288 wall
constexpr int kWallW = 3 * kTileW, kWallH = 3 * kTileH;

// Rows of the scripts: gaze x, y, the three axis images, zoom.
std::vector<double> row(double gx, double gy, double angle = 0, double zoom = 1) {
  const double c = std::cos(angle), s = std::sin(angle);
  return {gx, gy, c, s, -s, c, 0.3, 0.3, zoom};
}

std::vector<std::vector<double>> walkingScript(int n) {
  std::vector<std::vector<double>> rows;
  for (int i = 0; i < n; ++i) {
    const double t = n > 1 ? static_cast<double>(i) / (n - 1) : 0;
    rows.push_back(row(0.15 + 0.7 * t, 0.2 + 0.6 * t, 0.4 * t, 1.0 + 0.3 * t));
  }
  return rows;
}

class StackTest : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    if (haveStackBinaries()) data_ = new StackData(makeStackData(kTileW, kTileH, 20000));
  }
  static void TearDownTestSuite() {
    delete data_;
    data_ = nullptr;
  }
  void SetUp() override {
    if (data_ == nullptr) GTEST_SKIP() << "the stack's programs are not all built (build/bin)";
    ASSERT_TRUE(data_->error.empty()) << data_->error;
  }
  static const StackData& data() { return *data_; }
  void killAndRestartCompositor(uint32_t id);
  static StackData* data_;
  TempDir dir_;
};
StackData* StackTest::data_ = nullptr;

// A run that goes on until interrupted: the compositors wait for more frames than any test
// reaches, the handheld holds the script's last row.
std::unique_ptr<LaunchRun> openEndedRun(const StackData& data, const TempDir& dir, int rows,
                                        int deadline_ms) {
  const auto script = writeFile(dir.file("gaze.csv"), gazeScriptText(walkingScript(rows)));
  return std::make_unique<LaunchRun>(
      data, dir.path() / "out",
      std::vector<std::string>{"--gaze", script, "--frames", "1000000", "--deadline-ms",
                               std::to_string(deadline_ms)});
}

bool containsId(const json& ids, uint32_t id) {
  if (!ids.is_array()) return false;
  for (const auto& v : ids) {
    if (v.get<uint32_t>() == id) return true;
  }
  return false;
}

// The master's lines from frame `from` on, in frame order.
std::vector<v1::FrameStats> linesFrom(const std::vector<v1::FrameStats>& lines, uint64_t from) {
  std::vector<v1::FrameStats> out;
  for (const auto& l : lines) {
    if (l.frame() >= from) out.push_back(l);
  }
  std::sort(out.begin(), out.end(),
            [](const v1::FrameStats& a, const v1::FrameStats& b) { return a.frame() < b.frame(); });
  return out;
}

// True when the last `n` master lines are whole frames (not degraded, every renderer present).
bool lastFramesWhole(const std::vector<v1::FrameStats>& lines, size_t n) {
  if (lines.size() < n) return false;
  for (size_t i = lines.size() - n; i < lines.size(); ++i) {
    if (lines[i].degraded() || lines[i].renderers_size() != 10) return false;
  }
  return true;
}

TEST_F(StackTest, TenRenderersAndNineCompositorsRenderEveryScriptedFrameWhole) {
  constexpr int kFrames = 12;
  const auto rows = walkingScript(kFrames);
  const auto script = writeFile(dir_.file("gaze.csv"), gazeScriptText(rows));
  // A generous deadline: on a loaded machine a slow frame must not read as a degraded one.
  LaunchRun run(data(), dir_.path() / "out", {"--gaze", script, "--deadline-ms", "20000"});
  const auto code = run.wait(180s);
  ASSERT_TRUE(code.has_value()) << "metawall-launch did not finish in 180 s:\n" << run.log();
  ASSERT_EQ(*code, 0) << run.log();

  const json stats = readStatsJson(run.out());
  ASSERT_FALSE(stats.is_discarded());
  EXPECT_EQ(stats["mode"], "foveated");
  ASSERT_EQ(stats["frames"].size(), static_cast<size_t>(kFrames));
  for (int i = 0; i < kFrames; ++i) {
    const json& f = stats["frames"][i];
    SCOPED_TRACE(fmt::format("frame {}", i + 1));
    EXPECT_EQ(f["number"], i + 1);
    EXPECT_EQ(f["degraded"], false);
    EXPECT_EQ(f["compositors"], 9);
    EXPECT_TRUE(f["missing_renderers"].empty());
    // Row i drives frame i + 1.
    ASSERT_TRUE(f["gaze_px"].is_array());
    const double gx = rows[i][0] * kWallW, gy = rows[i][1] * kWallH;
    EXPECT_NEAR(f["gaze_px"][0].get<double>(), gx, 0.5);
    EXPECT_NEAR(f["gaze_px"][1].get<double>(), gy, 0.5);
    ASSERT_EQ(f["viewports"].size(), 3u);
    for (int level = 0; level < 3; ++level) {
      const json& v = f["viewports"][level];
      EXPECT_EQ(v["level"], level);
      EXPECT_EQ(v["scale"], level + 1);
      EXPECT_EQ(v["width"], kTileW * (level + 1));
      EXPECT_EQ(v["height"], kTileH * (level + 1));
    }
    // The fovea is centred on the gaze, clamped to the wall.
    const wall::Rect fovea = viewportRect(f["viewports"][0]);
    EXPECT_NEAR(fovea.x, std::clamp(gx - kTileW / 2.0, 0.0, double{kWallW - kTileW}), 1.0);
    EXPECT_NEAR(fovea.y, std::clamp(gy - kTileH / 2.0, 0.0, double{kWallH - kTileH}), 1.0);
    EXPECT_GE(f["composite_ms"].get<double>(), 0.0);
    EXPECT_GT(f["gaze_to_photon_ms"].get<double>(), 0.0);
    if (i > 0) {
      EXPECT_GT(f["frame_ms"].get<double>(), 0.0);
    }
    // Every renderer, 7/2/1 over the levels.
    ASSERT_EQ(f["renderers"].size(), 10u);
    std::map<int, int> per_level;
    uint64_t bytes = 0, triangles = 0;
    for (const json& r : f["renderers"]) {
      per_level[r["level"].get<int>()]++;
      bytes += r["bytes_sent"].get<uint64_t>();
      triangles += r["triangles_drawn"].get<uint64_t>();
      EXPECT_GE(r["render_ms"].get<double>(), 0.0);
    }
    EXPECT_EQ(per_level, (std::map<int, int>{{0, 7}, {1, 2}, {2, 1}}));
    EXPECT_GT(bytes, 0u);
    EXPECT_GT(triangles, 0u);
    // The stitched frame: the whole wall, not only background.
    auto img = wallFrame(run.out(), data().geometry, i + 1);
    ASSERT_TRUE(img.has_value());
    EXPECT_EQ(img->width, kWallW);
    EXPECT_EQ(img->height, kWallH);
    std::set<uint32_t> colours;
    for (int y = 0; y < img->height; y += 3) {
      for (int x = 0; x < img->width; x += 3) colours.insert(img->pixel(x, y));
    }
    EXPECT_GT(colours.size(), 20u) << "the stitched frame is nearly uniform";
  }
  const json& s = stats["summary"];
  EXPECT_EQ(s["frames"], kFrames);
  EXPECT_EQ(s["frames_degraded"], 0);
  for (const char* k : {"frame_ms_median", "composite_ms_median", "gaze_to_photon_ms_p50",
                        "gaze_to_photon_ms_p99", "bytes_per_frame"}) {
    EXPECT_TRUE(s.contains(k)) << k;
  }
}

TEST_F(StackTest, KilledRendererLeavesDegradedFramesThenRestartsAndRejoins) {
  auto run = openEndedRun(data(), dir_, 8, 3000);
  ASSERT_TRUE(run->waitForFrames(10, 120s)) << run->log();
  const auto pid = run->daemonPid("metawall-renderd", 3);
  ASSERT_TRUE(pid.has_value());
  const uint64_t killed_at = run->masterFrames();
  ASSERT_EQ(::kill(*pid, SIGKILL), 0);

  // Frames keep coming, the ones without renderer 3 flagged degraded...
  uint64_t first_degraded = 0;
  ASSERT_TRUE(waitUntil(
      [&] {
        for (const auto& l : linesFrom(run->masterLines(), killed_at)) {
          if (l.degraded() && std::find(l.missing_renderers().begin(), l.missing_renderers().end(),
                                        3u) != l.missing_renderers().end()) {
            first_degraded = l.frame();
            return true;
          }
        }
        return false;
      },
      60s))
      << "no degraded frame without renderer 3 after its SIGKILL\n"
      << run->log();
  // ...until it is back (the launcher restarts it) and later frames are whole again.
  ASSERT_TRUE(waitUntil(
      [&] {
        const auto np = run->daemonPid("metawall-renderd", 3);
        return np.has_value() && *np != *pid &&
               lastFramesWhole(linesFrom(run->masterLines(), first_degraded), 10);
      },
      90s))
      << "renderer 3 did not rejoin\n"
      << run->log();
  ASSERT_TRUE(run->interrupt(60s).has_value()) << "metawall-launch did not stop on SIGINT";
  EXPECT_NE(run->log().find("renderd-3 was killed by signal 9"), std::string::npos) << run->log();

  const json stats = readStatsJson(run->out());
  ASSERT_FALSE(stats.is_discarded());
  // Frames every compositor reported (the interrupt may cut the last ones short).
  size_t degraded = 0;
  const json* last = nullptr;
  for (const json& f : stats["frames"]) {
    if (f["compositors"] != 9) continue;
    last = &f;
    if (!f["degraded"].get<bool>()) continue;
    // A degraded frame says who was missing.
    EXPECT_FALSE(f["missing_renderers"].empty()) << f.dump();
    if (containsId(f["missing_renderers"], 3)) ++degraded;
  }
  EXPECT_GE(degraded, 1u);
  ASSERT_NE(last, nullptr);
  EXPECT_FALSE((*last)["degraded"].get<bool>()) << last->dump();
  EXPECT_EQ((*last)["renderers"].size(), 10u) << last->dump();
  fmt::print("renderer 3 killed after frame {}: {} frames without it, back by frame {}\n",
             killed_at, degraded, (*last)["number"].get<uint64_t>());
}

// Kills compositor `id` with SIGKILL mid-run; the launcher restarts it, it rejoins the swap
// barrier (the master: it grants again, numbering on from the renderers' frames), and the wall
// goes on with every tile.
void StackTest::killAndRestartCompositor(uint32_t id) {
  auto run = openEndedRun(data(), dir_, 8, 3000);
  ASSERT_TRUE(run->waitForFrames(10, 120s)) << run->log();
  const auto pid = run->daemonPid("metawall-compositord", static_cast<int>(id));
  ASSERT_TRUE(pid.has_value());
  const uint64_t killed_at = run->masterFrames();
  ASSERT_EQ(::kill(*pid, SIGKILL), 0);

  // The launcher restarts it; it presents frames again, and the master's frames go on.
  const fs::path restart_stats =
      run->out() / "stats" / fmt::format("compositor-{}.restart1.jsonl", id);
  ASSERT_TRUE(waitUntil([&] { return readJsonLines(restart_stats).size() >= 10; }, 120s))
      << "compositor " << id << " did not come back\n"
      << run->log();
  const auto back = readJsonLines(restart_stats);
  const uint64_t first_back = back.front().frame();
  EXPECT_GT(first_back, killed_at);
  ASSERT_TRUE(run->waitForFrames(back.back().frame() + 1, 60s)) << run->log();
  ASSERT_TRUE(run->interrupt(60s).has_value()) << "metawall-launch did not stop on SIGINT";

  // Every frame the master presented is in stats.json; the restarted compositor's frames have
  // all nine tiles and can be stitched.
  const json stats = readStatsJson(run->out());
  ASSERT_FALSE(stats.is_discarded());
  std::map<uint64_t, json> by_number;
  for (const json& f : stats["frames"]) by_number[f["number"].get<uint64_t>()] = f;
  size_t whole = 0;
  for (const auto& l : back) {
    const uint64_t n = l.frame();
    if (n == back.back().frame()) break;  // may be cut by the interrupt
    ASSERT_TRUE(by_number.count(n)) << n;
    EXPECT_EQ(by_number[n]["compositors"], 9) << by_number[n].dump();
    if (!by_number[n]["degraded"].get<bool>()) ++whole;
    EXPECT_TRUE(wallFrame(run->out(), data().geometry, n).has_value()) << "frame " << n;
  }
  EXPECT_GE(whole, 5u);
  // The master never stopped: frames before the kill and after the restart are all there.
  for (uint64_t n = 1; n <= back.back().frame(); ++n) {
    EXPECT_TRUE(by_number.count(n)) << "frame " << n << " missing";
  }
  fmt::print("compositor {} killed after frame {}, back from frame {}\n", id, killed_at,
             first_back);
}

TEST_F(StackTest, RestartedCompositorRejoinsAndTheWallGoesOn) {
  killAndRestartCompositor(4);
}

// A restarted master grants again from frame 1 — compositord's rule: a follower that sees a grant
// at or below its last presented frame starts over — so frame numbers repeat after the restart
// (the renderers draw those frames with the last known state: stated has released their
// snapshots). What must hold: the wall goes on, every follower presenting the new master's frames
// with every renderer's fragments.
// Frame numbers of `lines` (stats lines of one compositor, every start in order) that are not
// above the one before: empty when the numbers only ever increase.
std::vector<uint64_t> framesNotIncreasing(const std::vector<v1::FrameStats>& lines) {
  std::vector<uint64_t> out;
  for (size_t i = 1; i < lines.size(); ++i) {
    if (lines[i].frame() <= lines[i - 1].frame()) {
      out.push_back(lines[i].frame());
    }
  }
  return out;
}

TEST_F(StackTest, RestartedMasterCompositorGrantsAgainAndEveryTileFollows) {
  auto run = openEndedRun(data(), dir_, 8, 3000);
  ASSERT_TRUE(run->waitForFrames(10, 120s)) << run->log();
  const auto pid = run->daemonPid("metawall-compositord", 0);
  ASSERT_TRUE(pid.has_value());
  ASSERT_EQ(::kill(*pid, SIGKILL), 0);
  // Every frame any compositor presented before the kill (a follower may still present one the
  // dead master released just before: those only raise what the new master must stay above).
  uint64_t before_kill = 0;
  for (uint32_t c = 0; c < 9; ++c) {
    for (const auto& l : run->compositorLines(c)) {
      before_kill = std::max(before_kill, l.frame());
    }
  }
  ASSERT_GE(before_kill, 10u);
  const fs::path restart_stats = run->out() / "stats" / "compositor-0.restart1.jsonl";
  ASSERT_TRUE(waitUntil([&] { return readJsonLines(restart_stats).size() >= 12; }, 120s))
      << "the master did not come back\n"
      << run->log();
  // The restarted master numbers its frames after every frame its peers saw: none repeats.
  const auto first_back = readJsonLines(restart_stats).front().frame();
  EXPECT_GT(first_back, before_kill) << run->log();
  // A follower's lines after the restart: those above every frame before the kill.
  auto afterRestart = [&](const std::vector<v1::FrameStats>& lines) {
    std::vector<v1::FrameStats> out;
    for (const auto& l : lines) {
      if (l.frame() > before_kill) out.push_back(l);
    }
    return out;
  };
  for (uint32_t c = 1; c < 9; ++c) {
    ASSERT_TRUE(waitUntil(
        [&] {
          const auto lines = afterRestart(run->compositorLines(c));
          return lines.size() >= 10 && lastFramesWhole(lines, 3);
        },
        60s))
        << "compositor " << c << " did not follow the restarted master\n"
        << run->log();
  }
  const auto back = readJsonLines(restart_stats);
  EXPECT_TRUE(lastFramesWhole(back, 3)) << back.back().ShortDebugString();
  ASSERT_TRUE(run->interrupt(60s).has_value()) << "metawall-launch did not stop on SIGINT";
  EXPECT_NE(run->log().find("compositord-0 was killed by signal 9"), std::string::npos);

  // Frame numbers keep increasing across the restart on every compositor, the master's two
  // starts together included.
  for (uint32_t c = 0; c < 9; ++c) {
    const auto lines = run->compositorLines(c);
    const auto repeated = framesNotIncreasing(lines);
    EXPECT_TRUE(repeated.empty()) << "compositor " << c << " presented frame " << repeated.front()
                                  << " again or out of order";
  }
  // stats.json keeps one entry per frame number, so a repeated number would lose frames: it
  // holds at least every frame the master presented (the numbers of its lines are distinct, see
  // above), in increasing order.
  const json stats = readStatsJson(run->out());
  ASSERT_FALSE(stats.is_discarded());
  EXPECT_GE(stats["frames"].size(), run->masterLines().size());
  uint64_t previous = 0;
  for (const auto& f : stats["frames"]) {
    const auto n = f["number"].get<uint64_t>();
    EXPECT_GT(n, previous) << "stats.json: frame " << n << " after frame " << previous;
    previous = n;
  }
}

// A UDP socket sending to stated's ingest address "HOST:PORT".
class DatagramsTo {
 public:
  explicit DatagramsTo(const std::string& udp) {
    const auto colon = udp.rfind(':');
    to_.sin_family = AF_INET;
    to_.sin_port = htons(static_cast<uint16_t>(std::stoi(udp.substr(colon + 1))));
    ::inet_pton(AF_INET, udp.substr(0, colon).c_str(), &to_.sin_addr);
  }
  ~DatagramsTo() { ::close(fd_); }
  DatagramsTo(const DatagramsTo&) = delete;
  DatagramsTo& operator=(const DatagramsTo&) = delete;
  void send(const void* data, size_t size) {
    ::sendto(fd_, data, size, 0, reinterpret_cast<const sockaddr*>(&to_), sizeof(to_));
  }

 private:
  int fd_ = ::socket(AF_INET, SOCK_DGRAM, 0);
  sockaddr_in to_{};
};

// Every compositor and renderer restarts while stated runs on (after a new data set, say): the
// frames are numbered from 1 again, far below what stated has latched. After a pause stated takes
// them as a new run of frames: the wall shows the handheld's state of now, never a snapshot the
// old run latched for the same frame number (nor, for as many frames as the old run lasted,
// no snapshot at all).
TEST_F(StackTest, WallRestartedUnderARunningStatedShowsTheStateOfNow) {
  constexpr int kRows = 8;
  auto run = openEndedRun(data(), dir_, kRows, 3000);
  // More frames than stated keeps latched, all showing the script's last row from frame kRows:
  // 40 more, so that the restarted wall (after the launcher's 500 ms before a restart) takes
  // longer than the pause that starts a new run (state::kNewRunAfterIdleUs) to number its
  // frames up into the old run's newest 64.
  ASSERT_TRUE(run->waitForFrames(state::kKeptSnapshots + 40, 180s)) << run->log();
  // The handheld moves on: stopped, and a packet of its device id with a new boot id (as if it
  // restarted) puts the gaze elsewhere, sent again and again so the device stays fresh.
  const auto handheld = run->daemonPid("metawall-handheld");
  ASSERT_TRUE(handheld.has_value());
  ASSERT_EQ(::kill(*handheld, SIGSTOP), 0);
  constexpr double kNowX = 0.3, kNowY = 0.6;
  std::atomic<bool> sending{true};
  std::thread mover([&, udp = run->statedUdp()] {
    DatagramsTo stated(udp);
    v1::HandheldPacket packet;
    packet.set_version(state::kWireVersion);
    packet.set_device_id(1);
    packet.set_boot_id(0x5eed);
    packet.set_gaze_x(static_cast<float>(kNowX));
    packet.set_gaze_y(static_cast<float>(kNowY));
    packet.set_zoom(1);
    std::string sealed;
    for (uint64_t seq = 1; sending; ++seq) {
      packet.set_sequence(seq);
      state::sealPacket(packet, nullptr, sealed);
      stated.send(sealed.data(), sealed.size());
      std::this_thread::sleep_for(100ms);
    }
  });
  std::this_thread::sleep_for(300ms);
  for (const auto& [program, count] :
       {std::pair{"metawall-compositord", 9}, std::pair{"metawall-renderd", 10}}) {
    for (int id = 0; id < count; ++id) {
      const auto pid = run->daemonPid(program, id);
      ASSERT_TRUE(pid.has_value()) << program << " " << id;
      ASSERT_EQ(::kill(*pid, SIGKILL), 0);
    }
  }
  const fs::path restart_stats = run->out() / "stats" / "compositor-0.restart1.jsonl";
  const auto near = [](const v1::FrameStats& l, double x, double y) {
    return l.gaze_px_size() == 2 && std::abs(l.gaze_px(0) - x * kWallW) < 0.5 &&
           std::abs(l.gaze_px(1) - y * kWallH) < 0.5;
  };
  const auto follows = [&](const v1::FrameStats& l) {
    return !l.degraded() && l.renderers_size() == 10 && near(l, kNowX, kNowY);
  };
  const bool back = waitUntil(
      [&] {
        const auto lines = readJsonLines(restart_stats);
        return lines.size() >= 3 && std::all_of(lines.end() - 3, lines.end(), follows);
      },
      120s);
  sending = false;
  mover.join();
  ::kill(*handheld, SIGCONT);  // lets it take the launcher's SIGTERM
  ASSERT_TRUE(back) << "the restarted wall does not show the handheld's gaze\n" << run->log();
  const auto lines = readJsonLines(restart_stats);
  // Numbered from 1 again (no peer remembered the old frames), below what stated kept.
  EXPECT_LT(lines.front().frame(), state::kKeptSnapshots);
  const auto old = walkingScript(kRows).back();
  for (const auto& l : lines) {
    EXPECT_FALSE(near(l, old[0], old[1])) << "frame " << l.frame() << " of the new run shows "
                                          << "the old run's snapshot";
  }
  ASSERT_TRUE(run->interrupt(60s).has_value()) << "metawall-launch did not stop on SIGINT";
  std::ifstream stated_log(run->out() / "logs" / "stated.log");
  const std::string log_text((std::istreambuf_iterator<char>(stated_log)),
                             std::istreambuf_iterator<char>());
  EXPECT_NE(log_text.find("a new run of frames"), std::string::npos) << log_text;
}

// Garbage of every kind: random bytes, truncated and oversized datagrams, empty ones.
void flood(const std::string& udp, int datagrams) {
  DatagramsTo stated(udp);
  std::mt19937 rng(6);
  std::vector<uint8_t> buf(9000);
  for (int i = 0; i < datagrams; ++i) {
    const size_t len = i % 17 == 0 ? 0 : i % 13 == 0 ? 8000 : rng() % 200;
    for (size_t k = 0; k < len; ++k) buf[k] = static_cast<uint8_t>(rng());
    if (i % 5 == 0 && len > 2) buf[0] = 0x0a;  // looks like SignedPacket.body
    stated.send(buf.data(), len);
    if (i % 100 == 99) std::this_thread::sleep_for(1ms);  // let stated drain its socket buffer
  }
}

TEST_F(StackTest, StatedFloodedWithGarbageCountsTheDropsAndFramesKeepComing) {
  auto run = openEndedRun(data(), dir_, 8, 5000);
  ASSERT_TRUE(run->waitForFrames(5, 120s)) << run->log();
  auto client = run->queryStated(5000);
  ASSERT_TRUE(client) << client.error().message();
  auto before = client->stats();
  ASSERT_TRUE(before);
  const uint64_t frames_before = run->masterFrames();

  constexpr int kDatagrams = 20000;
  flood(run->statedUdp(), kDatagrams);

  // Frames keep coming during and after the flood.
  ASSERT_TRUE(run->waitForFrames(frames_before + 10, 60s)) << run->log();
  auto after = client->stats();
  ASSERT_TRUE(after) << after.error().message();
  uint64_t dropped = 0;
  for (const auto& [reason, n] : after->dropped()) {
    const auto it = before->dropped().find(reason);
    dropped += n - (it == before->dropped().end() ? 0 : it->second);
  }
  // Loopback loses datagrams when stated's socket buffer is full (a loaded machine); most arrive.
  EXPECT_GE(dropped, kDatagrams / 10u) << after->DebugString();
  EXPECT_GE(after->packets_received() - before->packets_received(), dropped);
  // stated still answers, and the handheld's device is still there.
  auto snap = client->current();
  ASSERT_TRUE(snap) << snap.error().message();
  EXPECT_EQ(snap->devices_size(), 1);
  ASSERT_TRUE(run->interrupt(60s).has_value());
  const json stats = readStatsJson(run->out());
  ASSERT_FALSE(stats.is_discarded());
  EXPECT_GE(stats["frames"].size(), frames_before + 10);
  std::string reasons;
  for (const auto& [reason, n] : after->dropped()) reasons += fmt::format(" {}={}", reason, n);
  fmt::print("stated: {} garbage datagrams sent, {} dropped:{}\n", kDatagrams, dropped, reasons);
}

TEST_F(StackTest, StoppedHandheldGoesStaleAndTheWallKeepsItsLastView) {
  constexpr int kRows = 6;
  auto run = openEndedRun(data(), dir_, kRows, 5000);
  ASSERT_TRUE(run->waitForFrames(kRows + 3, 120s)) << run->log();
  const auto handheld = run->daemonPid("metawall-handheld");
  ASSERT_TRUE(handheld.has_value());
  ASSERT_EQ(::kill(*handheld, SIGSTOP), 0);  // silent, not gone: the launcher does not restart it

  auto client = run->queryStated(5000);
  ASSERT_TRUE(client) << client.error().message();
  v1::Snapshot snap;
  ASSERT_TRUE(waitUntil(
      [&] {
        auto s = client->current();
        if (!s || s->devices_size() != 1) return false;
        snap = *s;
        return s->devices(0).stale();
      },
      60s))
      << "the handheld's device did not go stale: " << snap.DebugString();
  // The stale device still drives the view with its last state.
  EXPECT_EQ(snap.primary_device_id(), snap.devices(0).device_id());
  const auto last = walkingScript(kRows).back();
  EXPECT_NEAR(snap.devices(0).packet().gaze_x(), last[0], 1e-6);
  EXPECT_NEAR(snap.devices(0).packet().gaze_y(), last[1], 1e-6);

  const uint64_t stale_from = run->masterFrames() + 1;
  ASSERT_TRUE(run->waitForFrames(stale_from + 8, 60s)) << run->log();
  const auto code = run->interrupt(60s);
  ::kill(*handheld, SIGCONT);  // lets it take the launcher's SIGTERM
  ASSERT_TRUE(code.has_value());

  const json stats = readStatsJson(run->out());
  ASSERT_FALSE(stats.is_discarded());
  std::map<uint64_t, json> by_number;
  for (const json& f : stats["frames"]) by_number[f["number"].get<uint64_t>()] = f;
  // Frame kRows is the script's last row; every later frame, stale ones included, shows it.
  ASSERT_TRUE(by_number.count(kRows));
  const json& ref = by_number[kRows];
  auto ref_img = wallFrame(run->out(), data().geometry, kRows);
  ASSERT_TRUE(ref_img.has_value());
  for (uint64_t n = stale_from; n < stale_from + 8; ++n) {
    SCOPED_TRACE(fmt::format("frame {}", n));
    ASSERT_TRUE(by_number.count(n));
    EXPECT_EQ(by_number[n]["gaze_px"], ref["gaze_px"]);
    EXPECT_EQ(by_number[n]["viewports"], ref["viewports"]);
    EXPECT_EQ(by_number[n]["degraded"], false);
    auto img = wallFrame(run->out(), data().geometry, n);
    ASSERT_TRUE(img.has_value());
    EXPECT_TRUE(img->rgba == ref_img->rgba) << "the wall changed while the handheld was silent";
  }
}

// A head tracker joins a running wall as a device of its own (a bridge's packets: the head only,
// in the wall's frame): every renderer draws from the tracked eye, so the wall's image changes
// while the gaze and the model stay the handheld's; when the tracker goes quiet its device goes
// stale and the wall is drawn from the viewing position again, pixel for pixel as before.
TEST_F(StackTest, AHeadTrackerMovesThePerspectiveAndItsSilenceBringsItBack) {
  constexpr int kRows = 6;
  auto run = openEndedRun(data(), dir_, kRows, 5000);
  ASSERT_TRUE(run->waitForFrames(kRows + 3, 120s)) << run->log();
  const uint64_t before = run->masterFrames();

  // 50 cm to the left of the wall's centre, at the wall's viewing distance, 50 packets a second
  // for as long as 6 frames take.
  DatagramsTo stated(run->statedUdp());
  v1::HandheldPacket head;
  head.set_version(state::kWireVersion);
  head.set_device_id(40);
  head.set_boot_id(99);
  head.set_carries(v1::CARRIES_HEAD);
  head.mutable_head()->set_x_m(-0.5f);
  head.mutable_head()->set_z_m(static_cast<float>(data().geometry.viewer_distance_m));
  uint64_t tracked_from = 0, tracked_to = 0;
  const auto until = std::chrono::steady_clock::now() + 60s;
  for (uint64_t sequence = 1; std::chrono::steady_clock::now() < until; ++sequence) {
    head.set_sequence(sequence);
    head.set_send_time_us(
        static_cast<uint64_t>(std::chrono::duration_cast<std::chrono::microseconds>(
                                  std::chrono::system_clock::now().time_since_epoch())
                                  .count()));
    const std::string bytes = state::sealPacket(head, {});
    stated.send(bytes.data(), bytes.size());
    // Frames granted a moment after the first packet are drawn with it.
    if (sequence == 10) tracked_from = run->masterFrames() + 3;
    if (tracked_from != 0 && run->masterFrames() >= tracked_from + 3) {
      tracked_to = run->masterFrames();
      break;
    }
    std::this_thread::sleep_for(20ms);
  }
  ASSERT_NE(tracked_to, 0u) << run->log();
  // Silent now: once the device is stale (the wall's stale_after_ms), frames are drawn without it.
  auto client = run->queryStated(5000);
  ASSERT_TRUE(client) << client.error().message();
  ASSERT_TRUE(waitUntil(
      [&] {
        auto snap = client->current();
        if (!snap) return false;
        for (const auto& d : snap->devices()) {
          if (d.device_id() == 40) return d.stale();
        }
        return false;
      },
      60s));
  const uint64_t untracked_from = run->masterFrames() + 3;
  ASSERT_TRUE(run->waitForFrames(untracked_from + 1, 60s)) << run->log();
  ASSERT_TRUE(run->interrupt(60s).has_value());

  auto ref = wallFrame(run->out(), data().geometry, before);
  auto tracked = wallFrame(run->out(), data().geometry, tracked_from);
  auto back = wallFrame(run->out(), data().geometry, untracked_from);
  ASSERT_TRUE(ref && tracked && back);
  size_t differ = 0;
  for (size_t i = 0; i < ref->rgba.size(); ++i) differ += ref->rgba[i] != tracked->rgba[i];
  EXPECT_GT(differ, ref->rgba.size() / 100) << "the tracked head did not change the wall";
  EXPECT_TRUE(back->rgba == ref->rgba) << "the wall did not go back to the viewing position";
  const json stats = readStatsJson(run->out());
  for (const json& f : stats["frames"]) {
    const uint64_t n = f["number"].get<uint64_t>();
    if (n == before || n == tracked_from || n == untracked_from) {
      EXPECT_EQ(f["degraded"], false) << n;
    }
  }
}

}  // namespace
}  // namespace metawall::testing

// metawall-renderd as real processes on 127.0.0.1: a small data set made
// by metawall-prep for the demo-3x3 wall, a real metawall-stated, real metawall-compositord
// processes writing png: tiles and per-frame stats, and six real renderers drawing with EGL on
// llvmpipe, every one holding the run's stream key. Every port is picked by the kernel; the wall
// file the renderers read is written once the compositors and stated have bound (addresses are
// not part of the wall's fingerprint, so the data set made for deploy/walls/demo-3x3.textproto
// stays valid). Every process is killed at the end.
//
// The handshake tests put one real renderer between compositors of the test's own: listening
// sockets on the test's thread that speak the accepting side of the handshake with the real
// auth::ServerHandshake, or fail it as a fake master would.
#include <arpa/inet.h>
#include <netinet/in.h>
#include <poll.h>
#include <sys/socket.h>
#include <sys/un.h>
#include <unistd.h>

#include <chrono>
#include <csignal>
#include <filesystem>
#include <fstream>
#include <memory>
#include <optional>
#include <string>
#include <thread>
#include <vector>

#include <fmt/format.h>
#include <google/protobuf/text_format.h>
#include <google/protobuf/util/json_util.h>
#include <gtest/gtest.h>

#include "compositord_harness.h"
#include "metawall/auth/handshake.h"
#include "metawall/auth/stream_key.h"
#include "metawall/pacing/frame_pacing.h"
#include "metawall/scanout/png_io.h"
#include "metawall/scanout/png_tile_sink.h"
#include "metawall/v1/frame_stats.pb.h"
#include "metawall/v1/handheld.pb.h"
#include "metawall/v1/manifest.pb.h"
#include "metawall/wall/from_wall_file.h"
#include "metawall/wall/wall_file.h"
#include "run_program.h"

namespace metawall::testing {
namespace {

namespace fs = std::filesystem;
using namespace std::chrono_literals;

const std::string kDemoWall = std::string(METAWALL_SOURCE_DIR) + "/deploy/walls/demo-3x3.textproto";
constexpr int kRenderers = 6;    // demo-3x3: 4 / 1 / 1 over the three levels
constexpr int kCompositors = 3;  // one row of tiles each
constexpr int kExitSetup = 3;
constexpr uint32_t kVictim = 2;  // the renderer the rejoin test kills: one of the fovea's    //
                                 // metawall-renderd's exit code for a start-up error

std::string renderdPath() {
  return binPath("metawall-renderd");
}
std::string statedPath() {
  return binPath("metawall-stated");
}

// The data set every test shares: made once per test program (metawall-prep takes well under a
// second for 20k triangles).
class DataSet {
 public:
  static const DataSet& get() {
    static DataSet d;
    return d;
  }
  fs::path dir() const { return tmp_.path() / "data"; }
  const std::string& error() const { return error_; }

 private:
  DataSet() {
    auto r = runProgram({binPath("metawall-prep"), "--wall", kDemoWall, "--out", dir().string(),
                         "--synthetic", "skeleton", "--triangles", "20000", "--quiet"},
                        120);
    if (r.exit_code != 0) error_ = "metawall-prep failed: " + r.err;
  }
  TempDir tmp_;
  std::string error_;
};

// A datagram socket standing in for systemd's NOTIFY_SOCKET, to see READY=1.
class NotifySocket {
 public:
  explicit NotifySocket(const fs::path& path) : path_(path) {
    fd_ = socket(AF_UNIX, SOCK_DGRAM | SOCK_CLOEXEC, 0);
    sockaddr_un addr{};
    addr.sun_family = AF_UNIX;
    std::snprintf(addr.sun_path, sizeof(addr.sun_path), "%s", path.c_str());
    bind(fd_, reinterpret_cast<sockaddr*>(&addr), sizeof(addr));
  }
  ~NotifySocket() {
    if (fd_ >= 0) ::close(fd_);
  }
  std::string env() const { return "NOTIFY_SOCKET=" + path_.string(); }
  // Reads what arrived within `timeout`; true once some message held READY=1.
  bool waitReady(std::chrono::milliseconds timeout) {
    const auto end = std::chrono::steady_clock::now() + timeout;
    while (!ready_) {
      const auto left = std::chrono::duration_cast<std::chrono::milliseconds>(
          end - std::chrono::steady_clock::now());
      if (left.count() <= 0) break;
      pollfd p{fd_, POLLIN, 0};
      if (poll(&p, 1, static_cast<int>(left.count())) <= 0) continue;
      receiveOne();
    }
    return ready_;
  }
  // Every message that arrived within `timeout`, in order.
  std::vector<std::string> collect(std::chrono::milliseconds timeout) {
    const auto end = std::chrono::steady_clock::now() + timeout;
    while (std::chrono::steady_clock::now() < end) {
      pollfd p{fd_, POLLIN, 0};
      if (poll(&p, 1, 10) > 0) receiveOne();
    }
    return messages_;
  }

 private:
  void receiveOne() {
    char buf[4096];
    const ssize_t n = recv(fd_, buf, sizeof(buf), MSG_DONTWAIT);
    if (n <= 0) return;
    messages_.emplace_back(buf, static_cast<size_t>(n));
    if (messages_.back().find("READY=1") != std::string::npos) ready_ = true;
  }

  fs::path path_;
  int fd_ = -1;
  bool ready_ = false;
  std::vector<std::string> messages_;
};

uint16_t freeTcpPort() {
  const int fd = socket(AF_INET, SOCK_STREAM | SOCK_CLOEXEC, 0);
  sockaddr_in addr{};
  addr.sin_family = AF_INET;
  addr.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  bind(fd, reinterpret_cast<sockaddr*>(&addr), sizeof(addr));
  socklen_t len = sizeof(addr);
  getsockname(fd, reinterpret_cast<sockaddr*>(&addr), &len);
  ::close(fd);
  return ntohs(addr.sin_port);
}

struct StatsLine {
  uint64_t frame = 0;
  bool degraded = false;
  std::vector<uint32_t> missing;
  std::string gaze;  // "[x,y]" with one decimal each, or "null"
  uint64_t max_triangles = 0;
};

// One stats line, read as the launcher reads it (frame_stats.proto in the JSON mapping). A line
// that is not one (the last line while it is being written) gives frame 0, which no test waits
// for.
StatsLine parseStats(const std::string& line) {
  StatsLine s;
  v1::FrameStats m;
  if (!google::protobuf::util::JsonStringToMessage(line, &m).ok()) return s;
  s.frame = m.frame();
  s.degraded = m.degraded();
  s.missing.assign(m.missing_renderers().begin(), m.missing_renderers().end());
  s.gaze = m.gaze_px_size() == 2 ? fmt::format("[{:.1f},{:.1f}]", m.gaze_px(0), m.gaze_px(1))
                                 : std::string("null");
  for (const auto& r : m.renderers()) {
    s.max_triangles = std::max<uint64_t>(s.max_triangles, r.triangles_drawn());
  }
  return s;
}

std::vector<StatsLine> readStats(const fs::path& path) {
  std::vector<StatsLine> out;
  for (const auto& l : readLines(path)) out.push_back(parseStats(l));
  return out;
}

// Polls the stats file until `pred` holds for some line; returns that line.
std::optional<StatsLine> waitForStats(const fs::path& path,
                                      const std::function<bool(const StatsLine&)>& pred,
                                      std::chrono::milliseconds timeout) {
  const auto end = std::chrono::steady_clock::now() + timeout;
  do {
    for (const auto& s : readStats(path)) {
      if (pred(s)) return s;
    }
    std::this_thread::sleep_for(20ms);
  } while (std::chrono::steady_clock::now() < end);
  return std::nullopt;
}

// The whole stack on loopback: stated, three compositors, six renderers, one stream key.
class Stack {
 public:
  Stack() {
    auto w = wall::loadWallFile(kDemoWall);
    if (w) wall = *w;
    auto k = auth::writeNewStreamKey(keyPath());
    if (!k) key_error = k.error().message();
  }

  fs::path keyPath() const { return path("stream.key"); }

  fs::path path(const std::string& name) const { return dir.path() / name; }

  // Starts stated, its query endpoint on `query_port` (0: the kernel's pick).
  bool startStated(uint16_t query_port = 0) {
    stated = std::make_unique<DaemonProcess>(
        std::vector<std::string>{statedPath(), "--wall", kDemoWall, "--udp", "127.0.0.1:0",
                                 "--query", fmt::format("tcp:127.0.0.1:{}", query_port), "--http",
                                 "127.0.0.1:0", "--port-file", path("stated.ports").string(),
                                 "--stream-key", keyPath().string()},
        path("stated.log"));
    auto ports = waitForPortFile(path("stated.ports"), {"query", "udp"}, 10s);
    auto q = ports ? ports->get("query") : std::nullopt;
    auto u = ports ? ports->get("udp") : std::nullopt;
    if (!q || !u) return false;
    stated_query = *q;
    stated_udp = *u;
    return true;
  }

  // Starts the compositors: the master grants `frames` frames (0: until stopped).
  bool startCompositors(uint64_t frames, bool png) {
    for (int c = 0; c < kCompositors; ++c) {
      std::vector<std::string> argv = {compositordPath(),
                                       "--wall",
                                       kDemoWall,
                                       "--id",
                                       std::to_string(c),
                                       "--listen",
                                       "127.0.0.1:0",
                                       "--port-file",
                                       path(fmt::format("c{}.ports", c)).string(),
                                       "--stats",
                                       stats(c).string(),
                                       "--frames",
                                       std::to_string(frames),
                                       "--mode",
                                       mode,
                                       "--stream-key",
                                       keyPath().string()};
      if (png) argv.push_back("--out=png:" + tiles().string());
      if (c > 0) argv.push_back(fmt::format("--master=127.0.0.1:{}", compositor_ports[0]));
      compositors.push_back(
          std::make_unique<DaemonProcess>(argv, path(fmt::format("compositord{}.log", c))));
      auto p = waitForPortFile(path(fmt::format("c{}.ports", c)), 10s);
      if (!p) return false;
      compositor_ports.push_back(p->listen);
    }
    return true;
  }

  // The renderers' wall file: the demo wall with the bound compositor and stated addresses.
  void writeRunWall(const std::string& query) {
    v1::WallFile w = wall;
    for (auto& c : *w.mutable_compositors()) {
      c.set_listen(fmt::format("127.0.0.1:{}", compositor_ports[c.id()]));
    }
    w.mutable_stated()->set_query(query);
    std::string text;
    google::protobuf::TextFormat::PrintToString(w, &text);
    writeFile(runWall().string(), text);
  }

  std::unique_ptr<DaemonProcess> startRenderer(int id, NotifySocket* notify = nullptr) {
    std::vector<std::string> env;
    if (notify != nullptr) env.push_back(notify->env());
    return std::make_unique<DaemonProcess>(
        std::vector<std::string>{renderdPath(), "--wall", runWall().string(), "--id",
                                 std::to_string(id), "--dataset", DataSet::get().dir().string(),
                                 "--metrics", "127.0.0.1:0", "--port-file",
                                 path(fmt::format("r{}.ports", id)).string(), "--mode", mode,
                                 "--stream-key", keyPath().string()},
        path(fmt::format("renderd{}-{}.log", id, ++starts)), env);
  }

  void startRenderers() {
    for (int r = 0; r < kRenderers; ++r) renderers.push_back(startRenderer(r));
  }

  std::string logs() const {
    std::string all;
    auto add = [&](const std::string& name, const std::unique_ptr<DaemonProcess>& p) {
      if (p) all += "--- " + name + "\n" + p->log();
    };
    add("stated", stated);
    for (size_t i = 0; i < compositors.size(); ++i)
      add(fmt::format("compositor {}", i), compositors[i]);
    for (size_t i = 0; i < renderers.size(); ++i) add(fmt::format("renderer {}", i), renderers[i]);
    return all.size() > 20000 ? all.substr(all.size() - 20000) : all;
  }

  fs::path stats(int c) const { return path(fmt::format("stats{}.jsonl", c)); }
  fs::path tiles() const { return path("tiles"); }
  fs::path runWall() const { return path("run.textproto"); }

  TempDir dir;
  std::string key_error;          // why the stream key could not be written
  std::string mode = "foveated";  // of the compositors and renderers
  v1::WallFile wall;
  std::unique_ptr<DaemonProcess> stated;
  std::string stated_query, stated_udp;
  std::vector<std::unique_ptr<DaemonProcess>> compositors;
  std::vector<uint16_t> compositor_ports;
  std::vector<std::unique_ptr<DaemonProcess>> renderers;
  int starts = 0;
};

// Pixels of a tile image that are not the background (demo-3x3: black).
int nonBackground(const scanout::Image& img) {
  int n = 0;
  for (int y = 0; y < img.height; ++y) {
    for (int x = 0; x < img.width; ++x) n += (img.pixel(x, y) & 0xFFFFFF) != 0 ? 1 : 0;
  }
  return n;
}

class RenderdTest : public ::testing::Test {
 protected:
  void SetUp() override {
    ASSERT_TRUE(DataSet::get().error().empty()) << DataSet::get().error();
    if (!fs::exists(statedPath())) GTEST_SKIP() << "metawall-stated is not built";
  }
};

TEST_F(RenderdTest, WholeChainDrawsTheModelIntoTheTiles) {
  Stack s;
  ASSERT_TRUE(s.key_error.empty()) << s.key_error;
  ASSERT_TRUE(s.startStated()) << s.logs();
  constexpr uint64_t kFrames = 4;
  ASSERT_TRUE(s.startCompositors(kFrames, /*png=*/true)) << s.logs();
  s.writeRunWall(s.stated_query);
  s.startRenderers();
  for (int c = 0; c < kCompositors; ++c) {
    ASSERT_EQ(s.compositors[c]->wait(40s), 0) << s.logs();
  }
  for (int c = 0; c < kCompositors; ++c) {
    const auto lines = readStats(s.stats(c));
    ASSERT_EQ(lines.size(), kFrames) << s.logs();
    for (const auto& l : lines) {
      EXPECT_FALSE(l.degraded) << "compositor " << c << " frame " << l.frame << "\n" << s.logs();
      // No device: the centre gaze of the 960 x 720 wall.
      EXPECT_EQ(l.gaze, "[480.0,360.0]");
      EXPECT_GT(l.max_triangles, 0u);
    }
  }
  // The model sits at the wall's centre: the centre tile shows it, the corner tile does not.
  auto centre = scanout::readPng(scanout::tileFramePath(s.tiles(), 1, 1, kFrames));
  auto corner = scanout::readPng(scanout::tileFramePath(s.tiles(), 0, 0, kFrames));
  ASSERT_TRUE(centre) << centre.error().message();
  ASSERT_TRUE(corner) << corner.error().message();
  const int centre_px = nonBackground(*centre);
  EXPECT_GT(centre_px, 320 * 240 / 50) << "the centre tile is (nearly) background";
  EXPECT_LT(nonBackground(*corner), centre_px);

  // The renderers keep running without a master, waiting for the next grant; SIGTERM ends them.
  for (auto& r : s.renderers) EXPECT_EQ(r->stop(SIGTERM, 10s), 0) << r->log();
}

// Runs the whole stack in `mode` for `frames` frames and returns the centre tile of the last one.
std::optional<scanout::Image> centreTileOfRun(const std::string& mode, uint64_t frames,
                                              std::string* failure) {
  Stack s;
  s.mode = mode;
  if (!s.key_error.empty() || !s.startStated() || !s.startCompositors(frames, /*png=*/true)) {
    *failure = "start-up: " + s.logs();
    return std::nullopt;
  }
  s.writeRunWall(s.stated_query);
  s.startRenderers();
  for (int c = 0; c < kCompositors; ++c) {
    if (s.compositors[c]->wait(40s) != 0) {
      *failure = fmt::format("compositor {} did not finish: {}", c, s.logs());
      return std::nullopt;
    }
    const auto lines = readLines(s.stats(c));
    // The last frame is whole, and in fullres every renderer's viewport is the wall at s = 1.
    if (lines.size() != frames || parseStats(lines.back()).degraded ||
        (mode == "fullres" && (lines.back().find("\"scale\":2") != std::string::npos ||
                               lines.back().find("\"viewport_x\":320") != std::string::npos))) {
      *failure = fmt::format("compositor {}: {}\n{}", c,
                             lines.empty() ? std::string("no stats") : lines.back(), s.logs());
      return std::nullopt;
    }
  }
  auto img = scanout::readPng(scanout::tileFramePath(s.tiles(), 1, 1, frames));
  if (!img) {
    *failure = img.error().message();
    return std::nullopt;
  }
  return *img;
}

TEST_F(RenderdTest, FullresRenderersDrawTheWholeWallAndAgreeWithTheFovea) {
  // Sort-last exactness across modes: inside the fovea (the centre tile without its seam band)
  // the foveated wall shows the full LOD, exactly what the fullres baseline composites from six
  // partitions drawn over the whole wall.
  std::string failure;
  auto foveated = centreTileOfRun("foveated", 3, &failure);
  ASSERT_TRUE(foveated) << failure;
  auto fullres = centreTileOfRun("fullres", 3, &failure);
  ASSERT_TRUE(fullres) << failure;
  ASSERT_EQ(foveated->width, fullres->width);
  ASSERT_EQ(foveated->height, fullres->height);
  constexpr int kBand = 4;  // demo-3x3's border_band_px
  int total = 0, differ = 0, model = 0;
  for (int y = kBand; y < foveated->height - kBand; ++y) {
    for (int x = kBand; x < foveated->width - kBand; ++x) {
      const uint32_t a = foveated->pixel(x, y), b = fullres->pixel(x, y);
      int worst = 0;
      for (int c = 0; c < 3; ++c) {
        worst = std::max(worst, std::abs(static_cast<int>((a >> (8 * c)) & 0xFF) -
                                         static_cast<int>((b >> (8 * c)) & 0xFF)));
      }
      ++total;
      differ += worst > 24 ? 1 : 0;
      model += (a & 0xFFFFFF) != 0 ? 1 : 0;
    }
  }
  RecordProperty("model_pixels", model);
  RecordProperty("differing_pixels", differ);
  EXPECT_GT(model, total / 50) << "the fovea shows (nearly) nothing";
  EXPECT_LT(differ, total / 100) << differ << " of " << total << " pixels differ";
}

TEST_F(RenderdTest, GazeFromStatedReachesTheFragmentsAfterStatedComesUpLate) {
  Stack s;
  ASSERT_TRUE(s.key_error.empty()) << s.key_error;
  const uint16_t query_port = freeTcpPort();
  const std::string query = fmt::format("tcp:127.0.0.1:{}", query_port);
  ASSERT_TRUE(s.startCompositors(0, /*png=*/false)) << s.logs();
  s.writeRunWall(query);
  NotifySocket notify(s.path("notify.sock"));
  s.renderers.push_back(s.startRenderer(0, &notify));
  for (int r = 1; r < kRenderers; ++r) s.renderers.push_back(s.startRenderer(r));
  // READY without stated: the renderer retries in the background and draws the default view.
  ASSERT_TRUE(notify.waitReady(30s)) << s.logs();
  ASSERT_TRUE(waitForStats(
      s.stats(0), [](const StatsLine& l) { return l.frame >= 3; }, 30s))
      << s.logs();
  auto ports = waitForPortFile(s.path("r0.ports"), {"metrics"}, 5s);
  auto port = ports ? ports->port("metrics") : std::nullopt;
  ASSERT_TRUE(port);
  const std::string before = fetchMetrics(*port);
  EXPECT_GT(metricValue(before,
                        "metawall_renderer_frames_without_snapshot_total{reason=\"stated_"
                        "unreachable\"}"),
            0)
      << before;
  EXPECT_EQ(metricValue(before, "metawall_renderer_stated_connected"), 0);

  ASSERT_TRUE(s.startStated(query_port)) << s.logs();
  // A handheld looking at a quarter of the wall's width.
  auto udp = core::parseHostPort(s.stated_udp);
  ASSERT_TRUE(udp);
  const int sock = socket(AF_INET, SOCK_DGRAM | SOCK_CLOEXEC, 0);
  sockaddr_in to{};
  to.sin_family = AF_INET;
  to.sin_port = htons(udp->port);
  to.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  std::optional<StatsLine> seen;
  const auto end = std::chrono::steady_clock::now() + 30s;
  for (uint64_t seq = 1; !seen && std::chrono::steady_clock::now() < end; ++seq) {
    v1::HandheldPacket p;
    p.set_version(1);
    p.set_device_id(1);
    p.set_boot_id(0x1234);
    p.set_sequence(seq);
    p.set_send_time_us(
        static_cast<uint64_t>(std::chrono::duration_cast<std::chrono::microseconds>(
                                  std::chrono::system_clock::now().time_since_epoch())
                                  .count()));
    p.set_gaze_x(0.25f);
    p.set_gaze_y(0.5f);
    p.set_zoom(1.0f);
    v1::SignedPacket sp;
    sp.set_body(p.SerializeAsString());
    const std::string bytes = sp.SerializeAsString();
    sendto(sock, bytes.data(), bytes.size(), 0, reinterpret_cast<sockaddr*>(&to), sizeof(to));
    seen = waitForStats(
        s.stats(0), [](const StatsLine& l) { return l.gaze == "[240.0,360.0]"; }, 100ms);
  }
  ::close(sock);
  ASSERT_TRUE(seen) << "the handheld's gaze never reached the compositor's stats\n" << s.logs();
  // Renderer 0 too is back on stated once its backoff (at most 2 s) has run out.
  std::string after;
  const auto until = std::chrono::steady_clock::now() + 20s;
  do {
    after = fetchMetrics(*port);
    if (metricValue(after, "metawall_renderer_snapshots_total") > 0) break;
    std::this_thread::sleep_for(50ms);
  } while (std::chrono::steady_clock::now() < until);
  EXPECT_EQ(metricValue(after, "metawall_renderer_stated_connected"), 1) << after;
  EXPECT_GT(metricValue(after, "metawall_renderer_snapshots_total"), 0) << after;
  EXPECT_GT(metricValue(after, "metawall_renderer_frames_rendered_total"), 0);
  EXPECT_GT(metricValue(after, "metawall_renderer_bytes_sent_total"), 0);
  EXPECT_GT(metricValue(after, "metawall_renderer_triangles_drawn_total"), 0);
  EXPECT_GT(metricValue(after, "metawall_renderer_clusters_tested_total"), 0);
  EXPECT_NE(after.find("metawall_renderer_cull_ratio "), std::string::npos);
  EXPECT_GT(metricValue(after, "metawall_renderer_render_seconds_count"), 0);
  EXPECT_GT(metricValue(after, "metawall_renderer_readback_seconds_count"), 0);
}

TEST_F(RenderdTest, KilledRendererDegradesFramesAndRejoinsWhenRestarted) {
  Stack s;
  ASSERT_TRUE(s.key_error.empty()) << s.key_error;
  ASSERT_TRUE(s.startStated()) << s.logs();
  ASSERT_TRUE(s.startCompositors(0, /*png=*/false)) << s.logs();
  s.writeRunWall(s.stated_query);
  s.startRenderers();
  ASSERT_TRUE(waitForStats(
      s.stats(0), [](const StatsLine& l) { return l.frame >= 3 && !l.degraded; }, 30s))
      << s.logs();

  ASSERT_EQ(s.renderers[kVictim]->stop(SIGKILL, 5s), -1);
  auto degraded = waitForStats(
      s.stats(1),
      [](const StatsLine& l) {
        return l.degraded &&
               std::find(l.missing.begin(), l.missing.end(), kVictim) != l.missing.end();
      },
      20s);
  ASSERT_TRUE(degraded) << s.logs();

  NotifySocket notify(s.path("notify.sock"));
  s.renderers[kVictim] = s.startRenderer(kVictim, &notify);
  ASSERT_TRUE(notify.waitReady(30s)) << s.logs();
  const uint64_t after = degraded->frame;
  for (int c = 0; c < kCompositors; ++c) {
    EXPECT_TRUE(waitForStats(
        s.stats(c), [after](const StatsLine& l) { return l.frame > after && !l.degraded; }, 30s))
        << "compositor " << c << "\n"
        << s.logs();
  }
  // Connected and drawing granted frames, each renderer exits soon after SIGTERM: at most the
  // frame it is drawing (milliseconds here) plus the tear-down; 2 s is the loaded machine's
  // margin, well inside the launcher's and systemd's 5 s before SIGKILL.
  for (int r = 0; r < kRenderers; ++r) {
    const auto t0 = std::chrono::steady_clock::now();
    EXPECT_EQ(s.renderers[r]->stop(SIGTERM, 10s), 0) << s.renderers[r]->log();
    const auto took = std::chrono::steady_clock::now() - t0;
    EXPECT_LT(took, 2s) << "renderer " << r << " took "
                        << std::chrono::duration_cast<std::chrono::milliseconds>(took).count()
                        << " ms to exit after SIGTERM\n"
                        << s.renderers[r]->log();
  }
}

TEST_F(RenderdTest, PingsTheWatchdogWhileWaitingForGrantsAndStopsOnSigint) {
  Stack s;
  ASSERT_TRUE(s.key_error.empty()) << s.key_error;
  // Nothing listens at these addresses: the renderer waits for compositors and stated forever.
  s.compositor_ports = {freeTcpPort(), freeTcpPort(), freeTcpPort()};
  s.writeRunWall(fmt::format("tcp:127.0.0.1:{}", freeTcpPort()));
  NotifySocket notify(s.path("notify.sock"));
  auto r = std::make_unique<DaemonProcess>(
      std::vector<std::string>{renderdPath(), "--wall", s.runWall().string(), "--id", "4",
                               "--dataset", DataSet::get().dir().string(), "--stream-key",
                               s.keyPath().string()},
      s.path("renderd.log"), std::vector<std::string>{notify.env(), "WATCHDOG_USEC=200000"});
  ASSERT_TRUE(notify.waitReady(20s)) << r->log();
  const auto messages = notify.collect(1500ms);
  int pings = 0;
  bool status = false;
  for (const auto& m : messages) {
    pings += m.find("WATCHDOG=1") != std::string::npos ? 1 : 0;
    status = status || m.find("STATUS=frames 0") != std::string::npos;
  }
  EXPECT_GE(pings, 3) << "pings every 100 ms while idle";
  EXPECT_TRUE(status);
  // Idle (reconnecting to compositors and stated that are not there), it exits at once.
  const auto t0 = std::chrono::steady_clock::now();
  EXPECT_EQ(r->stop(SIGINT, 10s), 0) << r->log();
  const auto took = std::chrono::steady_clock::now() - t0;
  EXPECT_LT(took, 2s) << std::chrono::duration_cast<std::chrono::milliseconds>(took).count()
                      << " ms to exit after SIGINT\n"
                      << r->log();
}

// A compositor of the test's own for the handshake tests: a listening socket on 127.0.0.1 and
// the one stream renderd opens to it, read and written from the test's thread with timeouts.
// handshake() is the accepting side as compositord does it (auth::ServerHandshake, and the
// renderer it accepts); a test may instead answer anything else, as a fake master would.
class FakeCompositor {
 public:
  explicit FakeCompositor(uint32_t id) : id_(id), listener_(TestListener::listen()) {}

  uint32_t id() const { return id_; }
  uint16_t port() const { return listener_ ? listener_->port() : 0; }

  // Takes renderd's next connection, closing the one before.
  bool accept(std::chrono::milliseconds timeout) {
    stream_ = listener_ ? listener_->accept(timeout) : nullptr;
    return stream_ != nullptr;
  }

  bool send(const v1::StreamMessage& m) { return stream_ && stream_->send(m); }

  // The next message within `timeout`; nullopt on timeout or once renderd closed the stream.
  std::optional<v1::StreamMessage> receive(std::chrono::milliseconds timeout) {
    return stream_ ? stream_->receive(timeout) : std::nullopt;
  }

  // Every message until renderd closes the stream or `timeout` passes; `closed` says which.
  std::vector<v1::StreamMessage> receiveUntilClosed(std::chrono::milliseconds timeout,
                                                    bool* closed) {
    std::vector<v1::StreamMessage> out;
    const auto end = std::chrono::steady_clock::now() + timeout;
    while (stream_ && !stream_->closed() && std::chrono::steady_clock::now() < end) {
      auto m = receive(std::chrono::duration_cast<std::chrono::milliseconds>(
          end - std::chrono::steady_clock::now()));
      if (m) out.push_back(std::move(*m));
    }
    // What arrived before the end of the stream is delivered first.
    while (stream_) {
      auto m = stream_->receive(0ms);
      if (!m) break;
      out.push_back(std::move(*m));
    }
    *closed = stream_ && stream_->closed();
    return out;
  }

  // The accepting side of the handshake, as compositord does it: renderd's Hello (checked by
  // auth::ServerHandshake, and that it is `renderer`), our Challenge, renderd's Proof. The Hello
  // it accepted; nullopt (the test failed) when any step fails.
  std::optional<v1::Hello> handshake(const auth::StreamKey& key, uint64_t fingerprint,
                                     uint32_t renderer) {
    auto hello = receive(20s);
    if (!hello || !hello->has_hello()) {
      ADD_FAILURE() << "compositor " << id_ << ": no Hello";
      return std::nullopt;
    }
    auth::ServerHandshake server(key, auth::Party{v1::Hello::COMPOSITOR, id_}, fingerprint,
                                 pacing::kMaxFrameNumber);
    v1::StreamMessage challenge;
    if (auto refusal = server.onHello(hello->hello(), *challenge.mutable_challenge())) {
      ADD_FAILURE() << "compositor " << id_ << " refused renderd's Hello: " << refusal->message;
      return std::nullopt;
    }
    EXPECT_EQ(hello->hello().role(), v1::Hello::RENDERER);
    EXPECT_EQ(hello->hello().id(), renderer);
    send(challenge);
    auto proof = receive(10s);
    if (!proof || !proof->has_proof()) {
      ADD_FAILURE() << "compositor " << id_ << ": no Proof after the Challenge";
      return std::nullopt;
    }
    if (auto refusal = server.onProof(proof->proof())) {
      ADD_FAILURE() << "compositor " << id_ << ": renderd's Proof: " << refusal->message;
      return std::nullopt;
    }
    return hello->hello();
  }

  void closeStream() { stream_.reset(); }

 private:
  uint32_t id_;
  std::unique_ptr<TestListener> listener_;
  std::unique_ptr<TestStream> stream_;
};

v1::StreamMessage grantOf(uint64_t frame) {
  v1::StreamMessage m;
  m.mutable_grant()->set_frame(frame);
  return m;
}

// One real renderer (renderer 0, of the fovea) between three compositors of the test's own.
// stated's address is one nobody listens on, so frames are drawn with the default view.
class RenderdHandshakeTest : public ::testing::Test {
 protected:
  static constexpr uint32_t kRenderer = 0;
  static constexpr uint32_t kLinks = kCompositors;

  void SetUp() override {
    ASSERT_TRUE(DataSet::get().error().empty()) << DataSet::get().error();
    auto k = auth::writeNewStreamKey(dir / "stream.key");
    ASSERT_TRUE(k) << k.error().message();
    key.emplace(std::move(*k));
    auto w = wall::loadWallFile(kDemoWall);
    ASSERT_TRUE(w) << w.error().message();
    fingerprint = wall::wallFingerprint(*w);
    for (uint32_t c = 0; c < kLinks; ++c) {
      compositors.push_back(std::make_unique<FakeCompositor>(c));
      w->mutable_compositors(static_cast<int>(c))
          ->set_listen(fmt::format("127.0.0.1:{}", compositors.back()->port()));
    }
    w->mutable_stated()->set_query(fmt::format("tcp:127.0.0.1:{}", freeTcpPort()));
    std::string text;
    google::protobuf::TextFormat::PrintToString(*w, &text);
    writeFile((dir / "run.textproto").string(), text);
    renderer = std::make_unique<DaemonProcess>(
        std::vector<std::string>{renderdPath(), "--wall", (dir / "run.textproto").string(), "--id",
                                 std::to_string(kRenderer), "--dataset",
                                 DataSet::get().dir().string(), "--metrics", "127.0.0.1:0",
                                 "--port-file", (dir / "r.ports").string(), "--stream-key",
                                 (dir / "stream.key").string()},
        dir / "renderd.log");
  }

  FakeCompositor& master() { return *compositors[0]; }

  // Compositors 1 and 2 accept renderd's streams and shake hands (renderd says Hello to them
  // first: the master hears from it once every compositor is reached).
  void joinFollowers() {
    for (uint32_t c = 1; c < kLinks; ++c) {
      ASSERT_TRUE(compositors[c]->accept(30s)) << "compositor " << c << "\n" << renderer->log();
      ASSERT_TRUE(compositors[c]->handshake(*key, fingerprint, kRenderer)) << renderer->log();
    }
  }
  // The master accepts renderd's next stream and shakes hands; the Hello it accepted.
  std::optional<v1::Hello> joinMaster() {
    if (!master().accept(30s)) {
      ADD_FAILURE() << "renderd never dialled the master\n" << renderer->log();
      return std::nullopt;
    }
    return master().handshake(*key, fingerprint, kRenderer);
  }

  // The next Fragment compositor `c` receives within `timeout`, skipping nothing else (renderd
  // sends compositors nothing but fragments after the handshake).
  std::optional<v1::Fragment> nextFragment(uint32_t c, std::chrono::milliseconds timeout) {
    auto m = compositors[c]->receive(timeout);
    if (!m) return std::nullopt;
    EXPECT_TRUE(m->has_fragment()) << m->DebugString();
    return m->has_fragment() ? std::optional<v1::Fragment>(m->fragment()) : std::nullopt;
  }

  std::string metrics() {
    auto ports = waitForPortFile(dir / "r.ports", {"metrics"}, 30s);
    auto port = ports ? ports->port("metrics") : std::nullopt;
    return port ? fetchMetrics(*port) : std::string();
  }

  // Polls renderd's /metrics until `sample` is at least `at_least`; its last value.
  double waitForMetric(const std::string& sample, double at_least) {
    double v = 0;
    const auto end = std::chrono::steady_clock::now() + 10s;
    do {
      v = metricValue(metrics(), sample);
      if (v >= at_least) break;
      std::this_thread::sleep_for(20ms);
    } while (std::chrono::steady_clock::now() < end);
    return v;
  }

  bool logHas(const std::string& text) {
    const auto end = std::chrono::steady_clock::now() + 10s;
    do {
      if (renderer->log().find(text) != std::string::npos) return true;
      std::this_thread::sleep_for(20ms);
    } while (std::chrono::steady_clock::now() < end);
    return false;
  }

  TempDir dir;
  std::optional<auth::StreamKey> key;
  uint64_t fingerprint = 0;
  std::vector<std::unique_ptr<FakeCompositor>> compositors;
  std::unique_ptr<DaemonProcess> renderer;
};

TEST_F(RenderdHandshakeTest, JoinsWithTheKeyAndSendsEveryCompositorItsFragments) {
  joinFollowers();
  const auto hello = joinMaster();
  ASSERT_TRUE(hello) << renderer->log();
  EXPECT_EQ(hello->last_frame(), 0u);
  EXPECT_EQ(waitForMetric("metawall_renderer_connected_compositors", 3), 3) << renderer->log();
  for (uint64_t frame = 1; frame <= 2; ++frame) {
    ASSERT_TRUE(master().send(grantOf(frame)));
    for (uint32_t c = 0; c < kLinks; ++c) {
      const auto f = nextFragment(c, 30s);
      ASSERT_TRUE(f) << "compositor " << c << " frame " << frame << "\n" << renderer->log();
      EXPECT_EQ(f->frame(), frame);
      EXPECT_EQ(f->renderer_id(), kRenderer);
      // The fovea's viewport is the centre tile, compositor 1's row: the model is drawn there.
      EXPECT_EQ(f->empty(), c != 1) << "compositor " << c;
    }
  }
  EXPECT_EQ(metricValue(metrics(), "metawall_auth_failures_total{reason=\"bad_server\"}"), 0);
}

TEST_F(RenderdHandshakeTest, FakeMasterWithoutTheKeyGetsNoProofAndNoFragment) {
  joinFollowers();
  ASSERT_TRUE(master().accept(30s)) << renderer->log();
  auto hello = master().receive(20s);
  ASSERT_TRUE(hello && hello->has_hello()) << renderer->log();
  // All a master without the key can answer: a Challenge of random bytes, and a grant.
  v1::StreamMessage fake;
  fake.mutable_challenge()->set_role(v1::Hello::COMPOSITOR);
  fake.mutable_challenge()->set_id(0);
  const auto nonce = auth::randomNonce();
  const auto mac = auth::randomNonce();
  fake.mutable_challenge()->set_nonce(std::string(nonce.begin(), nonce.end()));
  fake.mutable_challenge()->set_mac(std::string(mac.begin(), mac.end()));
  ASSERT_TRUE(master().send(fake));
  master().send(grantOf(1));
  bool closed = false;
  const auto answers = master().receiveUntilClosed(10s, &closed);
  EXPECT_TRUE(closed) << renderer->log();
  ASSERT_EQ(answers.size(), 1u) << renderer->log();
  ASSERT_TRUE(answers[0].has_refused()) << answers[0].DebugString();  // a Refused, no Proof
  EXPECT_NE(answers[0].refused().reason().find("does not hold the wall's stream key"),
            std::string::npos)
      << answers[0].refused().reason();
  EXPECT_EQ(waitForMetric("metawall_auth_failures_total{reason=\"bad_server\"}", 1), 1);
  EXPECT_TRUE(logHas("compositor 0 at 127.0.0.1:" + std::to_string(master().port()) +
                     ": authentication failed"))
      << renderer->log();
  // Its grant was never drawn: the other compositors get nothing.
  for (uint32_t c = 1; c < kLinks; ++c) {
    EXPECT_FALSE(compositors[c]->receive(1500ms)) << "compositor " << c;
  }

  // The real master comes: renderd dials again after its backoff and joins it.
  const auto joined = joinMaster();
  ASSERT_TRUE(joined) << renderer->log();
  EXPECT_EQ(joined->last_frame(), 0u);
  ASSERT_TRUE(master().send(grantOf(1)));
  for (uint32_t c = 0; c < kLinks; ++c) {
    const auto f = nextFragment(c, 30s);
    ASSERT_TRUE(f) << "compositor " << c << "\n" << renderer->log();
    EXPECT_EQ(f->frame(), 1u);
  }
}

TEST_F(RenderdHandshakeTest, GrantBeyondTheLargestFrameOrNotFromTheMasterIsIgnored) {
  joinFollowers();
  ASSERT_TRUE(joinMaster()) << renderer->log();
  // Compositor 1, proven but not the master, grants a frame: dropped.
  ASSERT_TRUE(compositors[1]->send(grantOf(3)));
  // The master (it proved itself) grants 2^64 - 1, then a normal frame.
  ASSERT_TRUE(master().send(grantOf(UINT64_MAX)));
  ASSERT_TRUE(master().send(grantOf(pacing::kMaxFrameNumber + 1)));
  ASSERT_TRUE(master().send(grantOf(5)));
  for (uint32_t c = 0; c < kLinks; ++c) {
    const auto f = nextFragment(c, 30s);
    ASSERT_TRUE(f) << "compositor " << c << "\n" << renderer->log();
    EXPECT_EQ(f->frame(), 5u) << "compositor " << c;
  }
  const std::string text = metrics();
  EXPECT_EQ(
      metricValue(text, "metawall_renderer_input_dropped_total{reason=\"grant_frame_too_large\"}"),
      2)
      << text;
  EXPECT_EQ(metricValue(text, "metawall_renderer_input_dropped_total{reason=\"grant_not_master\"}"),
            1)
      << text;

  // The master restarts: renderd's Hello names the newest frame it was given, which a master
  // accepts (a Hello naming 2^64 - 1 would be refused for good).
  master().closeStream();
  const auto again = joinMaster();
  ASSERT_TRUE(again) << renderer->log();
  EXPECT_EQ(again->last_frame(), 5u);
  ASSERT_TRUE(master().send(grantOf(6)));
  for (uint32_t c = 0; c < kLinks; ++c) {
    const auto f = nextFragment(c, 30s);
    ASSERT_TRUE(f) << "compositor " << c << "\n" << renderer->log();
    EXPECT_EQ(f->frame(), 6u);
  }
}

TEST_F(RenderdHandshakeTest, CompositorThatRefusesUsIsLoggedWithItsReasonAndDialledAgain) {
  joinFollowers();
  ASSERT_TRUE(master().accept(30s)) << renderer->log();
  auto hello = master().receive(20s);
  ASSERT_TRUE(hello && hello->has_hello()) << renderer->log();
  ASSERT_TRUE(master().send(auth::refusedMessage("protocol version 1, this build speaks 2")));
  EXPECT_TRUE(logHas("compositor 0 refused us: protocol version 1, this build speaks 2"))
      << renderer->log();
  EXPECT_EQ(waitForMetric("metawall_auth_failures_total{reason=\"refused\"}", 1), 1);

  // Dialled again after the backoff. This time the master grants before its Challenge: a
  // protocol error, the stream is closed and nothing is drawn.
  ASSERT_TRUE(master().accept(10s)) << renderer->log();
  hello = master().receive(20s);
  ASSERT_TRUE(hello && hello->has_hello()) << renderer->log();
  ASSERT_TRUE(master().send(grantOf(1)));
  bool closed = false;
  const auto answers = master().receiveUntilClosed(10s, &closed);
  EXPECT_TRUE(closed) << renderer->log();
  EXPECT_TRUE(answers.empty()) << answers.front().DebugString();
  EXPECT_EQ(
      waitForMetric("metawall_renderer_input_dropped_total{reason=\"grant_before_proof\"}", 1), 1);
  for (uint32_t c = 1; c < kLinks; ++c) {
    EXPECT_FALSE(compositors[c]->receive(1000ms)) << "compositor " << c;
  }
  // And the next stream, that shakes hands, is joined.
  ASSERT_TRUE(joinMaster()) << renderer->log();
  ASSERT_TRUE(master().send(grantOf(1)));
  const auto f = nextFragment(1, 30s);
  ASSERT_TRUE(f) << renderer->log();
  EXPECT_EQ(f->frame(), 1u);
}

// Start-up errors: a clear message and exit code 3, and never READY=1.
class RenderdStartupTest : public ::testing::Test {
 protected:
  void SetUp() override {
    ASSERT_TRUE(DataSet::get().error().empty()) << DataSet::get().error();
    auto k = auth::writeNewStreamKey(key);
    ASSERT_TRUE(k) << k.error().message();
    fs::create_directories(no_credentials);
  }

  // Runs renderd to its exit; expects the start-up error code, `message` in stderr, no READY.
  // The renderer gets the stream key unless `with_key` is false; never a systemd credential.
  void expectRefused(const std::vector<std::string>& args, const std::string& message,
                     bool with_key = true) {
    NotifySocket notify(dir.path() / fmt::format("n{}.sock", ++runs));
    std::vector<std::string> argv = {renderdPath()};
    argv.insert(argv.end(), args.begin(), args.end());
    if (with_key) argv.insert(argv.end(), {"--stream-key", key.string()});
    DaemonProcess p(argv, dir.path() / fmt::format("refused{}.log", runs),
                    {notify.env(), "CREDENTIALS_DIRECTORY=" + no_credentials.string()});
    const auto code = p.wait(30s);
    ASSERT_TRUE(code) << "still running: " << p.log();
    EXPECT_EQ(*code, kExitSetup) << p.log();
    EXPECT_NE(p.log().find(message), std::string::npos) << "expected '" << message << "' in:\n"
                                                        << p.log();
    EXPECT_FALSE(notify.waitReady(0ms)) << p.log();
  }

  // A copy of the shared data set that a test may break.
  fs::path copyDataSet() {
    const fs::path copy = dir.path() / fmt::format("data{}", ++copies);
    fs::copy(DataSet::get().dir(), copy, fs::copy_options::recursive);
    return copy;
  }

  TempDir dir;
  const fs::path key = dir / "stream.key";
  const fs::path no_credentials = dir / "credentials";  // holds no stream-key
  int runs = 0, copies = 0;
};

TEST_F(RenderdStartupTest, RendererWithoutTheStreamKeyRefusesToStart) {
  expectRefused({"--wall", kDemoWall, "--id", "0", "--dataset", DataSet::get().dir().string()},
                "metawall-renderd needs the wall's stream key: give --stream-key FILE",
                /*with_key=*/false);
  // A key file others may read is no key.
  const fs::path loose = dir / "loose.key";
  writeFile(loose.string(), std::string(64, 'a') + "\n");
  fs::permissions(loose, fs::perms::owner_read | fs::perms::owner_write | fs::perms::group_read |
                             fs::perms::others_read);
  expectRefused({"--wall", kDemoWall, "--id", "0", "--dataset", DataSet::get().dir().string(),
                 "--stream-key", loose.string()},
                "loose.key: mode 0644 lets others read it", /*with_key=*/false);
}

TEST_F(RenderdStartupTest, UnknownRendererIdIsRefused) {
  expectRefused({"--wall", kDemoWall, "--id", "9", "--dataset", DataSet::get().dir().string()},
                "renderer 9 is not in the wall file (ids 0..5)");
}

TEST_F(RenderdStartupTest, DataSetForAnotherWallIsRefused) {
  // The same wall seen from further away: another fingerprint.
  auto w = wall::loadWallFile(kDemoWall);
  ASSERT_TRUE(w);
  w->set_viewer_distance_m(3.0);
  std::string text;
  google::protobuf::TextFormat::PrintToString(*w, &text);
  const std::string other = writeFile((dir.path() / "other.textproto").string(), text);
  expectRefused({"--wall", other, "--id", "0", "--dataset", DataSet::get().dir().string()},
                "data set made for wall 'demo-3x3'");
}

TEST_F(RenderdStartupTest, MissingPartitionIsRefused) {
  const fs::path data = copyDataSet();
  fs::remove(data / "foveated" / "renderer_03.mwpart");
  expectRefused({"--wall", kDemoWall, "--id", "3", "--dataset", data.string()},
                "renderer_03.mwpart: cannot open");
}

TEST_F(RenderdStartupTest, PartitionOfAnotherRendererIsRefused) {
  const fs::path data = copyDataSet();
  fs::copy_file(data / "foveated" / "renderer_01.mwpart", data / "foveated" / "renderer_00.mwpart",
                fs::copy_options::overwrite_existing);
  expectRefused({"--wall", kDemoWall, "--id", "0", "--dataset", data.string()},
                "not the partition the manifest lists");
}

TEST_F(RenderdStartupTest, FullresModeNeedsItsLayout) {
  const fs::path data = copyDataSet();
  auto text = readLines(data / "manifest.textproto");
  // Rename the fullres layout: the manifest then has none.
  std::string all;
  for (auto& l : text) {
    if (l.find("name: \"fullres\"") != std::string::npos) l = "  name: \"other\"";
    all += l + "\n";
  }
  writeFile((data / "manifest.textproto").string(), all);
  expectRefused({"--wall", kDemoWall, "--id", "0", "--dataset", data.string(), "--mode", "fullres"},
                "no layout 'fullres' (the data set has: foveated, other)");
}

TEST_F(RenderdStartupTest, BrokenManifestIsRefusedWithItsLine) {
  const fs::path data = copyDataSet();
  writeFile((data / "manifest.textproto").string(), "version: 1\nwall_fingerprint: banana\n");
  expectRefused({"--wall", kDemoWall, "--id", "0", "--dataset", data.string()},
                "manifest.textproto:2:");
}

TEST_F(RenderdStartupTest, ContextThatCannotBeMadeIsRefused) {
  expectRefused({"--wall", kDemoWall, "--id", "0", "--dataset", DataSet::get().dir().string(),
                 "--egl-device", "device:99"},
                "GL context (--egl-device device:99)");
}

// Whether this machine has a GPU's device nodes: the software-renderer tests below are only
// meaningful on one that has none (CI, the development machine: llvmpipe).
bool hasGpuNodes() {
  std::error_code ec;
  for (fs::directory_iterator it("/dev/dri", ec), end; !ec && it != end; it.increment(ec)) {
    if (it->path().filename().string().starts_with("renderD")) return true;
  }
  return fs::exists("/dev/nvidiactl", ec);
}

TEST_F(RenderdStartupTest, GpuDeviceIsRefusedWhereOnlyTheSoftwareRendererIs) {
  if (hasGpuNodes()) GTEST_SKIP() << "this machine has a GPU";
  expectRefused({"--wall", kDemoWall, "--id", "0", "--dataset", DataSet::get().dir().string(),
                 "--egl-device", "gpu"},
                "GL context (--egl-device gpu): no GPU: only Mesa's software renderer");
}

TEST_F(RenderdStartupTest, LogsWhichRendererTheContextGot) {
  if (hasGpuNodes()) GTEST_SKIP() << "this machine has a GPU";
  NotifySocket notify(dir.path() / "n.sock");
  DaemonProcess p({renderdPath(), "--wall", kDemoWall, "--id", "0", "--dataset",
                   DataSet::get().dir().string(), "--stream-key", key.string()},
                  dir.path() / "context.log",
                  {notify.env(), "CREDENTIALS_DIRECTORY=" + no_credentials.string()});
  // READY=1 comes after the context is made and its line logged.
  ASSERT_TRUE(notify.waitReady(60s)) << p.log();
  const std::string log = p.log();
  const size_t at = log.find("GL context: EGL vendor '");
  ASSERT_NE(at, std::string::npos) << log;
  const std::string line = log.substr(at, log.find('\n', at) - at);
  EXPECT_NE(line.find("GL_RENDERER 'llvmpipe"), std::string::npos) << line;
  EXPECT_NE(line.find("GL_VERSION '4.5"), std::string::npos) << line;
  EXPECT_NE(line.find("(software)"), std::string::npos) << line;
  // No GPU nodes here: falling back to llvmpipe is expected, not warned about.
  EXPECT_EQ(log.find("fell back to Mesa's software renderer"), std::string::npos) << log;
  EXPECT_EQ(p.stop(SIGTERM, 10s), std::optional<int>(0)) << p.log();
}

TEST_F(RenderdStartupTest, CommandLine) {
  auto help = runProgram({renderdPath(), "--help"}, 10);
  EXPECT_EQ(help.exit_code, 0);
  EXPECT_NE(help.out.find("--dataset"), std::string::npos);
  EXPECT_NE(help.out.find("--egl-device"), std::string::npos);
  auto version = runProgram({renderdPath(), "--version"}, 10);
  EXPECT_EQ(version.exit_code, 0);
  EXPECT_NE(version.out.find("metawall-renderd "), std::string::npos);
  auto bad = runProgram({renderdPath(), "--wall", kDemoWall, "--id", "0", "--dataset",
                         DataSet::get().dir().string(), "--mode", "sideways"},
                        10);
  EXPECT_EQ(bad.exit_code, 2);
}

}  // namespace
}  // namespace metawall::testing

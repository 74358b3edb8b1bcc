// metawall-launch --live as a real process under Xvfb, on demo-3x3 with a tiny data set: it
// prints the handheld page's address and the state command once ready, shows the whole wall in
// one window (read back from the X server, as someone looking at the screen would see it), follows
// a handheld's gaze (the overlay's marker and the fovea's outline move in the window, stated's
// state says the same), keeps a thumbnail of the wall, and stops at Ctrl-C with 130, no daemon
// left behind.
#include <gtest/gtest.h>
#include <signal.h>

#include <arpa/inet.h>
#include <netinet/in.h>
#include <sys/socket.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <filesystem>
#include <functional>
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
#include "metawall/core/host_port.h"
#include "metawall/pixels/image.h"
#include "metawall/pixels/overlay.h"
#include "metawall/scanout/png_io.h"
#include "metawall/state/packet_codec.h"
#include "metawall/v1/handheld.pb.h"
#include "metawall/wall/wall_file.h"
#include "run_program.h"
#include "temp_dir.h"
#include "x11_window_grab.h"

namespace metawall::testing {
namespace {

namespace fs = std::filesystem;
using namespace std::chrono_literals;
using nlohmann::json;

const std::string kDemoWall = std::string(METAWALL_SOURCE_DIR) + "/deploy/walls/demo-3x3.textproto";
// demo-3x3: 3 x 3 tiles of 320 x 240, no bezels; the window shows it at scale 1 (it fits
// 1280 x 720).
constexpr int kWallW = 960, kWallH = 720;

// An Xvfb of its own (-displayfd picks a free display), killed with the test.
std::string startXvfb(std::optional<DaemonProcess>& xvfb, const fs::path& dir) {
  xvfb.emplace(std::vector<std::string>{"/usr/bin/Xvfb", "-displayfd", "1", "-nolisten", "tcp",
                                        "-screen", "0", "1280x800x24"},
               dir / "xvfb.log");
  const auto end = std::chrono::steady_clock::now() + 10s;
  while (std::chrono::steady_clock::now() < end) {
    std::this_thread::sleep_for(20ms);
    std::istringstream in(xvfb->log());
    for (std::string line; std::getline(in, line);) {
      if (!line.empty() && line.find_first_not_of("0123456789") == std::string::npos) {
        return ":" + line;
      }
    }
  }
  return {};
}

bool isOverlay(uint32_t p) {
  if (p == pixels::kOverlayGazeRgba || p == pixels::kOverlayOutlineRgba) return true;
  for (uint32_t level = 0; level < 5; ++level) {
    if (p == pixels::overlayLevelRgba(level)) return true;
  }
  return false;
}

// Pixels of the model: neither the background (black) nor the overlay.
size_t modelPixels(const Shot& s) {
  return static_cast<size_t>(std::count_if(s.pixels.begin(), s.pixels.end(), [](uint32_t p) {
    return (p & 0xFFFFFF) != 0 && !isOverlay(p);
  }));
}

// The centre of the gaze marker's pixels; nullopt without any.
std::optional<std::pair<double, double>> markerCentre(const Shot& s) {
  double sx = 0, sy = 0;
  size_t n = 0;
  for (int y = 0; y < s.height; ++y) {
    for (int x = 0; x < s.width; ++x) {
      if (s.at(x, y) != pixels::kOverlayGazeRgba) continue;
      sx += x;
      sy += y;
      ++n;
    }
  }
  if (n < 20) return std::nullopt;
  return std::pair{sx / static_cast<double>(n), sy / static_cast<double>(n)};
}

// Sends a handheld's packets (unsigned: the demo wall has no keys) to stated at 50 Hz from a
// thread of its own, with the gaze the test sets.
class PacketSender {
 public:
  PacketSender(const std::string& udp, uint32_t device) : device_(device) {
    auto hp = core::parseHostPort(udp);
    if (!hp) return;
    addr_.sin_family = AF_INET;
    addr_.sin_port = htons(hp->port);
    inet_pton(AF_INET, hp->host.c_str(), &addr_.sin_addr);
    fd_ = ::socket(AF_INET, SOCK_DGRAM | SOCK_CLOEXEC, 0);
    thread_ = std::thread([this] { loop(); });
  }
  ~PacketSender() {
    stop_ = true;
    if (thread_.joinable()) thread_.join();
    if (fd_ >= 0) ::close(fd_);
  }
  void gaze(float x, float y) {
    x_ = x;
    y_ = y;
  }
  bool ok() const { return fd_ >= 0; }

 private:
  void loop() {
    v1::HandheldPacket p;
    p.set_version(1);
    p.set_device_id(device_);
    p.set_boot_id(0x5eed0000ULL + device_);
    p.set_zoom(1);
    for (const auto& [ax, ay] : {std::pair{1.0f, 0.0f}, {0.0f, 1.0f}, {0.3f, 0.3f}}) {
      auto* a = p.add_axes();
      a->set_x(ax);
      a->set_y(ay);
    }
    uint64_t sequence = 0;
    while (!stop_) {
      p.set_sequence(++sequence);
      p.set_send_time_us(
          static_cast<uint64_t>(std::chrono::duration_cast<std::chrono::microseconds>(
                                    std::chrono::system_clock::now().time_since_epoch())
                                    .count()));
      p.set_gaze_x(x_);
      p.set_gaze_y(y_);
      const std::string bytes = state::sealPacket(p, {});
      ::sendto(fd_, bytes.data(), bytes.size(), 0, reinterpret_cast<const sockaddr*>(&addr_),
               sizeof(addr_));
      std::this_thread::sleep_for(20ms);
    }
  }

  uint32_t device_;
  int fd_ = -1;
  sockaddr_in addr_{};
  std::atomic<float> x_{0.5f}, y_{0.5f};
  std::atomic<bool> stop_{false};
  std::thread thread_;
};

// The gaze stated holds for `device` (`metawall-ctl --query ADDR state`, as the launcher prints
// it), or nullopt.
std::optional<std::pair<double, double>> statedGaze(const std::string& query, uint32_t device) {
  auto r = runProgram({binPath("metawall-ctl"), "--query", query, "state"}, 20);
  if (r.exit_code != 0) return std::nullopt;
  const json state = json::parse(r.out, nullptr, false);
  if (state.is_discarded() || !state.contains("devices")) return std::nullopt;
  std::function<std::optional<std::pair<double, double>>(const json&)> find =
      [&](const json& j) -> std::optional<std::pair<double, double>> {
    if (j.is_object()) {
      if (j.contains("gaze_x") && j.contains("gaze_y") && j["gaze_x"].is_number()) {
        return std::pair{j["gaze_x"].get<double>(), j["gaze_y"].get<double>()};
      }
      for (const auto& [k, v] : j.items()) {
        if (auto g = find(v)) return g;
      }
    }
    return std::nullopt;
  };
  for (const json& d : state["devices"]) {
    if (d.value("device_id", 0u) == device) return find(d);
  }
  return std::nullopt;
}

class LaunchLiveTest : public DemoDataSetTest {};

TEST_F(LaunchLiveTest, ShowsTheWallFollowsTheGazeAndStopsAtCtrlC) {
  REQUIRE_STACK();
  if (!fs::exists("/usr/bin/Xvfb")) GTEST_SKIP() << "Xvfb is not installed";
  TempDir dir;
  std::optional<DaemonProcess> xvfb;
  const std::string display = startXvfb(xvfb, dir.path());
  if (display.empty()) GTEST_SKIP() << "Xvfb did not start: " << xvfb->log();
  const fs::path out = dir.path() / "out";
  std::vector<std::string> argv = {binPath("metawall-launch"),
                                   "--live",
                                   "--overlay",
                                   "--wall",
                                   kDemoWall,
                                   "--dataset",
                                   dataset().string(),
                                   "--out",
                                   out.string(),
                                   "--ready-timeout",
                                   "60",
                                   "--web-listen",
                                   "127.0.0.1:0"};
  DaemonProcess launch(argv, dir.path() / "launch.log",
                       {"DISPLAY=" + display, "SDL_VIDEODRIVER=x11"});

  // Ready: the state line (after the pairing, when there is one).
  const std::regex state_line(
      R"((^|\n)state: metawall-ctl --query (tcp:127\.0\.0\.1:\d+) state\n)");
  std::smatch m;
  std::string log;
  const auto ready_by = std::chrono::steady_clock::now() + 60s;
  while (std::chrono::steady_clock::now() < ready_by) {
    log = launch.log();
    if (std::regex_search(log, m, state_line) || !launch.running()) break;
    std::this_thread::sleep_for(50ms);
  }
  ASSERT_FALSE(m.empty()) << "no state line:\n" << log;
  const std::string query = m[2];
  auto wall = wall::loadWallFile((out / "wall.textproto").string());
  ASSERT_TRUE(wall) << wall.error().message();
  EXPECT_EQ(query, wall->stated().query());
  const std::regex page(R"((^|\n)handheld page: (http://127\.0\.0\.1:(\d+)/\S*)\n)");
  std::smatch p;
  ASSERT_TRUE(std::regex_search(log, p, page)) << log;
  EXPECT_NE(p[3], "0") << log;
  EXPECT_LT(log.find("handheld page: "), log.find("state: ")) << log;

  // The whole wall in one window, drawn: model pixels, and the gaze marker at the wall's centre
  // (no device yet).
  X11WindowGrab x(display, "metawall compositor 0");
  ASSERT_TRUE(x.open()) << "cannot open display " << display;
  for (int i = 0; i < 100 && !x.found(); ++i) {
    if (!x.find()) std::this_thread::sleep_for(50ms);
  }
  ASSERT_TRUE(x.found()) << "no window 'metawall compositor 0'\n" << launch.log();
  auto waitFor = [&](const std::function<bool(const Shot&)>& ok) {
    Shot last;
    const auto until = std::chrono::steady_clock::now() + 15s;
    while (std::chrono::steady_clock::now() < until) {
      if (auto s = x.grab()) {
        last = std::move(*s);
        if (ok(last)) break;
      }
      std::this_thread::sleep_for(50ms);
    }
    return last;
  };
  auto near = [](std::optional<std::pair<double, double>> c, double gx, double gy) {
    return c && std::abs(c->first - gx) <= 2 && std::abs(c->second - gy) <= 2;
  };
  const Shot first = waitFor([&](const Shot& s) {
    return s.width == kWallW && modelPixels(s) > 2000 && near(markerCentre(s), 480, 360);
  });
  ASSERT_EQ(first.width, kWallW);
  ASSERT_EQ(first.height, kWallH);
  EXPECT_GT(modelPixels(first), 2000u);
  EXPECT_TRUE(near(markerCentre(first), 480, 360));
  // The pairing's QR code on the wall, 16 pixels in from the top-left corner (metawall-ctl pair
  // --png, 4 pixels a module, quiet zone included): white and black modules there, and nowhere
  // else a pure white (the model's shading never reaches it).
  const auto whiteIn = [](const Shot& s, int x0, int y0, int x1, int y1) {
    size_t n = 0;
    for (int y = y0; y < std::min(y1, s.height); ++y) {
      for (int px = x0; px < std::min(x1, s.width); ++px)
        n += s.at(px, y) == pixels::packRgba(255, 255, 255);
    }
    return n;
  };
  const Shot qr = waitFor([&](const Shot& s) { return whiteIn(s, 16, 16, 32, 32) == 16 * 16; });
  EXPECT_EQ(whiteIn(qr, 16, 16, 32, 32), 16u * 16u) << "the QR code's quiet zone\n" << launch.log();
  EXPECT_GT(whiteIn(qr, 0, 0, 260, 260), 5000u);
  EXPECT_LT(whiteIn(qr, 0, 0, 260, 260), 200u * 200u) << "black modules too";
  EXPECT_EQ(whiteIn(qr, 300, 0, kWallW, kWallH), 0u);
  EXPECT_TRUE(fs::exists(out / "pair.png"));

  // A handheld looks at (0.25, 0.3): the marker and the fovea's outline (320 x 240 around it)
  // move there, and stated says so.
  PacketSender sender(wall->stated().udp(), 1);
  ASSERT_TRUE(sender.ok());
  sender.gaze(0.25f, 0.3f);
  const double gx = 0.25 * kWallW, gy = 0.3 * kWallH;  // 240, 216
  const uint32_t fovea = pixels::overlayLevelRgba(0);
  const Shot moved = waitFor([&](const Shot& s) {
    return s.width == kWallW && near(markerCentre(s), gx, gy) &&
           s.at(static_cast<int>(gx) - 160, static_cast<int>(gy) + 40) == fovea;
  });
  EXPECT_TRUE(near(markerCentre(moved), gx, gy)) << launch.log();
  ASSERT_EQ(moved.width, kWallW);
  EXPECT_EQ(moved.at(static_cast<int>(gx) - 160, static_cast<int>(gy) + 40), fovea);
  EXPECT_EQ(moved.at(static_cast<int>(gx) + 159, static_cast<int>(gy) - 40), fovea);
  EXPECT_NE(moved.at(480 - 160, 360 + 40), fovea);  // no longer around the centre
  EXPECT_GT(modelPixels(moved), 2000u);
  const auto g = statedGaze(query, 1);
  ASSERT_TRUE(g.has_value()) << "metawall-ctl --query " << query << " state: no device 1";
  EXPECT_NEAR(g->first, 0.25, 1e-6);
  EXPECT_NEAR(g->second, 0.3, 1e-6);
  // The thumbnail shows the wall too.
  auto thumb = scanout::readPng(out / "thumbnail.png");
  ASSERT_TRUE(thumb) << thumb.error().message();
  EXPECT_EQ(thumb->width, 360);
  EXPECT_EQ(thumb->height, 270);
  {
    // Kept for a person to look at.
    std::error_code ec;
    fs::create_directories(METAWALL_LAUNCH_ARTIFACT_DIR, ec);
    const std::span<const uint8_t> bytes(reinterpret_cast<const uint8_t*>(moved.pixels.data()),
                                         moved.pixels.size() * 4);
    (void)scanout::writePngAtomic(fs::path(METAWALL_LAUNCH_ARTIFACT_DIR) / "live_window.png",
                                  moved.width, moved.height, bytes,
                                  static_cast<size_t>(moved.width) * 4);
  }

  // The key 'o' in the window turns the overlay off, and again on.
  ASSERT_TRUE(x.typeKey('o'));
  const Shot off = waitFor([&](const Shot& s) { return s.width == kWallW && !markerCentre(s); });
  EXPECT_FALSE(markerCentre(off).has_value()) << launch.log();
  EXPECT_GT(modelPixels(off), 2000u);
  ASSERT_TRUE(x.typeKey('o'));
  const Shot on = waitFor([&](const Shot& s) { return near(markerCentre(s), gx, gy); });
  EXPECT_TRUE(near(markerCentre(on), gx, gy)) << launch.log();

  // Ctrl-C: 130, every daemon gone within 2 s.
  const std::vector<pid_t> daemons = childrenOf(launch.pid());
  EXPECT_GE(daemons.size(), 9u) << launch.log();  // stated, 6 renderd, compositord, webd
  ASSERT_EQ(::kill(launch.pid(), SIGINT), 0);
  const auto t0 = std::chrono::steady_clock::now();
  while (std::any_of(daemons.begin(), daemons.end(), isRunning) &&
         std::chrono::steady_clock::now() - t0 < 3s) {
    std::this_thread::sleep_for(5ms);
  }
  const double gone = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  EXPECT_LT(gone, 2.0) << launch.log();
  const auto code = launch.wait(30s);
  ASSERT_TRUE(code.has_value()) << launch.log();
  EXPECT_EQ(*code, 130) << launch.log();
  EXPECT_NE(launch.log().find("live run stopped by SIGINT after"), std::string::npos)
      << launch.log();
  EXPECT_TRUE(fs::exists(out / "stats.json"));
}

}  // namespace
}  // namespace metawall::testing

// metawall-handheld as a real process against a real metawall-stated on 127.0.0.1: what the
// handheld sends is what stated's query endpoint (QueryClient) and metawall-ctl report.
#include <arpa/inet.h>
#include <gtest/gtest.h>
#include <netinet/in.h>
#include <poll.h>
#include <stdlib.h>
#include <sys/socket.h>
#include <unistd.h>

#include <array>
#include <atomic>
#include <chrono>
#include <cmath>
#include <csignal>
#include <filesystem>
#include <fstream>
#include <map>
#include <nlohmann/json.hpp>
#include <optional>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include <fmt/format.h>

#include "compositord_harness.h"
#include "metawall/handheld/orbit.h"
#include "metawall/handheld/script.h"
#include "metawall/scanout/png_io.h"
#include "metawall/state/query_client.h"
#include "metawall/wall/hypervolume.h"
#include "run_program.h"
#include "temp_dir.h"

namespace metawall::testing {
namespace {

namespace fs = std::filesystem;
using namespace std::chrono_literals;
using handheld::orbitState;

constexpr std::string_view kKeyHex =
    "00112233445566778899aabbccddeeff0123456789abcdef0011223344556677";
constexpr std::string_view kOtherKeyHex =
    "ffeeddccbbaa99887766554433221100ffeeddccbbaa99887766554433221100";

// 3x2 tiles with wide bezels, so that the UI's miniature shows them.
std::string wallText() {
  std::string t =
      "name: \"handheld-test\"\ncolumns: 3\nrows: 2\ntile_width_px: 640\ntile_height_px: 480\n"
      "bezel_x_px: 40\nbezel_y_px: 40\nwidth_m: 3.0\nheight_m: 1.5\nviewer_distance_m: 2.0\n"
      "stated { udp: \"127.0.0.1:0\" query: \"tcp:127.0.0.1:0\" http: \"127.0.0.1:0\" }\n"
      "levels { scale: 1 }\nlevels { scale: 4 }\nrenderers { id: 0 }\nrenderers { id: 1 }\n";
  t += "compositors { id: 0 listen: \"127.0.0.1:0\"";
  for (int row = 0; row < 2; ++row) {
    for (int col = 0; col < 3; ++col) t += fmt::format(" tiles {{ column: {} row: {} }}", col, row);
  }
  return t + " }\n";
}

struct StatedPorts {
  std::string udp;    // HOST:PORT
  std::string query;  // tcp:HOST:PORT
};

// A metawall-stated of its own: wall file, optional keys, ports from its --port-file.
class Stated {
 public:
  Stated(const TempDir& dir, std::optional<std::string> keys_path = std::nullopt) {
    wall_ = writeFile(dir.file("wall.textproto"), wallText());
    std::vector<std::string> argv{binPath("metawall-stated"),
                                  "--wall",
                                  wall_,
                                  "--udp",
                                  "127.0.0.1:0",
                                  "--query",
                                  "tcp:127.0.0.1:0",
                                  "--http",
                                  "127.0.0.1:0",
                                  "--port-file",
                                  dir.file("stated.ports")};
    if (keys_path) {
      argv.push_back("--keys");
      argv.push_back(*keys_path);
    }
    process_ = std::make_unique<DaemonProcess>(argv, dir.path() / "stated.log");
    const auto end = std::chrono::steady_clock::now() + 20s;
    while (std::chrono::steady_clock::now() < end && (ports_.udp.empty() || ports_.query.empty())) {
      std::this_thread::sleep_for(20ms);
      for (const std::string& line : readLines(dir.path() / "stated.ports")) {
        if (line.rfind("udp=", 0) == 0) ports_.udp = line.substr(4);
        if (line.rfind("query=tcp:", 0) == 0) ports_.query = line.substr(6);
      }
      if (!process_->running()) break;
    }
  }
  ~Stated() { process_->stop(SIGTERM, 5s); }

  bool up() const { return !ports_.udp.empty() && !ports_.query.empty(); }
  const StatedPorts& ports() const { return ports_; }
  const std::string& wall() const { return wall_; }
  std::string log() const { return process_->log(); }

  core::Result<state::QueryClient> client() const {
    return state::QueryClient::connect(ports_.query, 5000);
  }

 private:
  std::string wall_;
  std::unique_ptr<DaemonProcess> process_;
  StatedPorts ports_;
};

const v1::DeviceState* deviceIn(const v1::Snapshot& snapshot, uint32_t id) {
  for (const v1::DeviceState& d : snapshot.devices()) {
    if (d.device_id() == id) return &d;
  }
  return nullptr;
}

// Polls stated's current snapshot until `accept(device)` holds for device `id`, or 20 s pass.
// Returns the last state seen (nullopt when the device never appeared).
template <class F>
std::optional<v1::DeviceState> waitForDevice(const Stated& stated, uint32_t id, F accept) {
  auto client = stated.client();
  if (!client) return std::nullopt;
  std::optional<v1::DeviceState> last;
  const auto end = std::chrono::steady_clock::now() + 20s;
  while (std::chrono::steady_clock::now() < end) {
    auto snapshot = client->current();
    if (!snapshot) return last;
    if (const v1::DeviceState* d = deviceIn(*snapshot, id)) {
      last = *d;
      if (accept(*d)) return last;
    }
    std::this_thread::sleep_for(20ms);
  }
  return last;
}

std::vector<std::string> handheldArgs(const Stated& stated, uint32_t device,
                                      std::vector<std::string> more) {
  std::vector<std::string> argv{binPath("metawall-handheld"), "--udp", stated.ports().udp,
                                "--device", std::to_string(device)};
  argv.insert(argv.end(), more.begin(), more.end());
  return argv;
}

// The first JSON object (depth-first) that has `device_id` (or `deviceId`) == id.
const nlohmann::json* findDeviceJson(const nlohmann::json& j, uint32_t id) {
  if (j.is_object()) {
    for (const char* key : {"device_id", "deviceId"}) {
      if (j.contains(key) && j[key].is_number() && j[key].get<uint32_t>() == id) {
        if (j.contains("packet") || j.contains("gaze_x") || j.contains("gazeX")) return &j;
      }
    }
  }
  if (j.is_structured()) {
    for (const auto& child : j) {
      if (const nlohmann::json* found = findDeviceJson(child, id)) return found;
    }
  }
  return nullptr;
}

double gazeFromJson(const nlohmann::json& device, const char* snake, const char* camel) {
  const nlohmann::json& p = device.contains("packet") ? device["packet"] : device;
  if (p.contains(snake)) return p[snake].get<double>();
  if (p.contains(camel)) return p[camel].get<double>();
  return std::nan("");
}

TEST(HandheldIntegration, ScriptStateReachesStatedAndCtl) {
  TempDir dir;
  Stated stated(dir);
  ASSERT_TRUE(stated.up()) << stated.log();

  std::vector<handheld::ScriptRow> rows(3);
  rows[0].state.gaze_x = 0.2;
  rows[0].state.gaze_y = 0.3;
  rows[1].t_s = 0.15;
  rows[1].state.gaze_x = 0.4;
  rows[2].t_s = 0.3;
  rows[2].state.gaze_x = 0.8;
  rows[2].state.gaze_y = 0.65;
  rows[2].state.axes = {{{0.6, 0.8}, {-0.8, 0.6}, {0.0, 0.0}}};  // turned 53 degrees about z
  rows[2].state.zoom = 1.75;
  const std::string script = writeFile(dir.file("gaze.csv"), handheld::formatScript(rows));

  const ProgramResult run = runProgram(
      handheldArgs(stated, 5, {"--script", script, "--rate", "50", "--exit-at-end"}), 60);
  ASSERT_EQ(run.exit_code, 0) << run.err;

  // The last row is the state stated keeps.
  const auto device = waitForDevice(
      stated, 5, [](const v1::DeviceState& d) { return d.packet().gaze_x() == 0.8f; });
  ASSERT_TRUE(device) << stated.log();
  const v1::HandheldPacket& p = device->packet();
  EXPECT_EQ(p.gaze_x(), 0.8f);
  EXPECT_EQ(p.gaze_y(), 0.65f);
  ASSERT_EQ(p.axes_size(), 3);
  EXPECT_EQ(p.axes(0).x(), 0.6f);
  EXPECT_EQ(p.axes(0).y(), 0.8f);
  EXPECT_EQ(p.axes(1).x(), -0.8f);
  EXPECT_EQ(p.zoom(), 1.75f);
  EXPECT_EQ(p.frame(), 0u);
  EXPECT_GE(p.sequence(), 3u);  // the script took at least 0.3 s at 50 Hz: ~16 packets
  EXPECT_EQ(device->source(), "udp");

  // metawall-ctl shows the same gaze.
  const ProgramResult ctl =
      runProgram({binPath("metawall-ctl"), "--stated", stated.ports().query, "state"}, 30);
  ASSERT_EQ(ctl.exit_code, 0) << ctl.err;
  const nlohmann::json json = nlohmann::json::parse(ctl.out, nullptr, false);
  ASSERT_FALSE(json.is_discarded()) << ctl.out;
  const nlohmann::json* d = findDeviceJson(json, 5);
  ASSERT_NE(d, nullptr) << ctl.out;
  EXPECT_NEAR(gazeFromJson(*d, "gaze_x", "gazeX"), 0.8, 1e-6) << ctl.out;
  EXPECT_NEAR(gazeFromJson(*d, "gaze_y", "gazeY"), 0.65, 1e-6) << ctl.out;
}

// Given the wall file alone, the handheld sends where the wall says stated is (stated.udp); the
// old spellings of the flags (--server, --key) still work.
TEST(HandheldIntegration, FindsStatedFromTheWallFile) {
  TempDir dir;
  Stated stated(dir);
  ASSERT_TRUE(stated.up()) << stated.log();
  std::string wall = wallText();
  const std::string unbound = "udp: \"127.0.0.1:0\"";
  wall.replace(wall.find(unbound), unbound.size(), "udp: \"" + stated.ports().udp + "\"");
  const std::string wall_path = writeFile(dir.file("bound.textproto"), wall);
  const ProgramResult run =
      runProgram({binPath("metawall-handheld"), "--wall", wall_path, "--device", "6", "--orbit",
                  "--frames", "3", "--rate", "100", "--exit-at-end"},
                 60);
  ASSERT_EQ(run.exit_code, 0) << run.err;
  EXPECT_TRUE(waitForDevice(stated, 6, [](const v1::DeviceState&) { return true; }))
      << stated.log();
  const std::string keys = writeFile(dir.file("keys.txt"), fmt::format("7 {}\n", kKeyHex));
  const ProgramResult old =
      runProgram({binPath("metawall-handheld"), "--server", stated.ports().udp, "--key", keys,
                  "--device", "7", "--orbit", "--frames", "3", "--rate", "100", "--exit-at-end"},
                 60);
  ASSERT_EQ(old.exit_code, 0) << old.err;
  EXPECT_TRUE(waitForDevice(stated, 7, [](const v1::DeviceState&) { return true; }))
      << stated.log();
}

TEST(HandheldIntegration, SignedFrameLockedOrbitLatchesFrameForFrame) {
  TempDir dir;
  const std::string keys =
      writeFile(dir.file("keys.txt"), fmt::format("# test keys\n3 {}\n", kKeyHex));
  Stated stated(dir, keys);
  ASSERT_TRUE(stated.up()) << stated.log();

  const ProgramResult run =
      runProgram(handheldArgs(stated, 3,
                              {"--orbit", "--frame-locked", "--frames", "40", "--keys", keys,
                               "--rate", "100", "--exit-at-end"}),
                 60);
  ASSERT_EQ(run.exit_code, 0) << run.err;
  // Frame-locked packets wait in stated until a snapshot latches their frame: wait until all 40
  // were accepted.
  auto client = stated.client();
  ASSERT_TRUE(client) << client.error().message();
  const auto end = std::chrono::steady_clock::now() + 20s;
  uint64_t accepted = 0;
  while (accepted < 40 && std::chrono::steady_clock::now() < end) {
    auto stats = client->stats();
    ASSERT_TRUE(stats) << stats.error().message();
    accepted = stats->packets_accepted();
    if (accepted < 40) std::this_thread::sleep_for(20ms);
  }
  ASSERT_GE(accepted, 40u) << stated.log();
  for (const uint64_t frame : {1, 10, 25, 40}) {
    auto snapshot = client->snapshot(frame);
    ASSERT_TRUE(snapshot) << snapshot.error().message();
    const v1::DeviceState* d = deviceIn(*snapshot, 3);
    ASSERT_NE(d, nullptr) << snapshot->DebugString();
    const handheld::HandheldState expected = orbitState(static_cast<int>(frame) - 1);
    EXPECT_EQ(d->packet().frame(), frame);
    EXPECT_EQ(d->packet().gaze_x(), static_cast<float>(expected.gaze_x)) << frame;
    EXPECT_EQ(d->packet().gaze_y(), static_cast<float>(expected.gaze_y)) << frame;
    EXPECT_EQ(d->packet().zoom(), static_cast<float>(expected.zoom)) << frame;
    EXPECT_EQ(d->packet().axes(1).y(), static_cast<float>(expected.axes[1].y)) << frame;
  }
  auto stats = client->stats();
  ASSERT_TRUE(stats) << stats.error().message();
  EXPECT_GE(stats->packets_accepted(), 40u);
  EXPECT_EQ(stats->dropped().count("bad_mac") ? stats->dropped().at("bad_mac") : 0u, 0u);
}

TEST(HandheldIntegration, WrongKeyAndUnsignedPacketsAreDropped) {
  TempDir dir;
  const std::string keys = writeFile(dir.file("keys.txt"), fmt::format("3 {}\n", kKeyHex));
  const std::string wrong = writeFile(dir.file("wrong.txt"), fmt::format("3 {}\n", kOtherKeyHex));
  Stated stated(dir, keys);
  ASSERT_TRUE(stated.up()) << stated.log();

  for (const std::vector<std::string>& key_args :
       {std::vector<std::string>{"--keys", wrong}, std::vector<std::string>{}}) {
    std::vector<std::string> args{"--orbit", "--frames", "5", "--rate", "100", "--exit-at-end"};
    args.insert(args.end(), key_args.begin(), key_args.end());
    const ProgramResult run = runProgram(handheldArgs(stated, 3, args), 60);
    ASSERT_EQ(run.exit_code, 0) << run.err;
  }
  auto client = stated.client();
  ASSERT_TRUE(client);
  std::map<std::string, uint64_t> dropped;
  const auto end = std::chrono::steady_clock::now() + 20s;
  while (std::chrono::steady_clock::now() < end) {
    auto stats = client->stats();
    ASSERT_TRUE(stats) << stats.error().message();
    dropped = {stats->dropped().begin(), stats->dropped().end()};
    if (dropped["bad_mac"] >= 5 && dropped["unsigned"] >= 5) break;
    std::this_thread::sleep_for(20ms);
  }
  EXPECT_GE(dropped["bad_mac"], 5u);
  EXPECT_GE(dropped["unsigned"], 5u);
  auto current = client->current();
  ASSERT_TRUE(current);
  EXPECT_EQ(deviceIn(*current, 3), nullptr) << current->DebugString();
}

// A UDP tap between handhelds and stated: forwards every datagram and keeps the first one, as
// an outsider on the wall's network would record it.
class Tap {
 public:
  explicit Tap(const std::string& stated_udp) {
    in_ = ::socket(AF_INET, SOCK_DGRAM, 0);
    out_ = ::socket(AF_INET, SOCK_DGRAM, 0);
    sockaddr_in any{};
    any.sin_family = AF_INET;
    any.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
    ::bind(in_, reinterpret_cast<sockaddr*>(&any), sizeof(any));
    socklen_t length = sizeof(any);
    ::getsockname(in_, reinterpret_cast<sockaddr*>(&any), &length);
    port_ = ntohs(any.sin_port);
    stated_ =
        loopback(static_cast<uint16_t>(std::stoi(stated_udp.substr(stated_udp.rfind(':') + 1))));
    thread_ = std::thread([this] {
      char buf[2048];
      while (running_) {
        pollfd p{in_, POLLIN, 0};
        if (::poll(&p, 1, 50) <= 0) continue;
        const ssize_t n = ::recv(in_, buf, sizeof(buf), 0);
        if (n <= 0) continue;
        if (first_.empty()) first_.assign(buf, static_cast<size_t>(n));
        ++forwarded_;
        send(std::string(buf, static_cast<size_t>(n)));
      }
    });
  }
  ~Tap() {
    running_ = false;
    thread_.join();
    ::close(in_);
    ::close(out_);
  }
  std::string address() const { return fmt::format("127.0.0.1:{}", port_); }
  uint64_t forwarded() const { return forwarded_; }
  // The first datagram seen; call once forwarded() > 0.
  const std::string& first() const { return first_; }
  void send(const std::string& datagram) {
    ::sendto(out_, datagram.data(), datagram.size(), 0, reinterpret_cast<const sockaddr*>(&stated_),
             sizeof(stated_));
  }

 private:
  static sockaddr_in loopback(uint16_t port) {
    sockaddr_in a{};
    a.sin_family = AF_INET;
    a.sin_port = htons(port);
    a.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
    return a;
  }
  int in_ = -1, out_ = -1;
  uint16_t port_ = 0;
  sockaddr_in stated_{};
  std::atomic<bool> running_{true};
  std::atomic<uint64_t> forwarded_{0};
  std::string first_;
  std::thread thread_;
};

uint64_t droppedFor(const v1::StatedStats& stats, const std::string& reason) {
  const auto it = stats.dropped().find(reason);
  return it == stats.dropped().end() ? 0 : it->second;
}

// On a wall with device keys: a signed packet recorded from the handheld and replayed after the
// handheld has restarted 9 times (each run of metawall-handheld is a boot of its own) is refused
// as an old boot, and the live handheld goes on being accepted.
TEST(HandheldIntegration, ARecordedPacketReplayedAfterNineRebootsStaysAReplay) {
  TempDir dir;
  const std::string keys = writeFile(dir.file("keys.txt"), fmt::format("3 {}\n", kKeyHex));
  Stated stated(dir, keys);
  ASSERT_TRUE(stated.up()) << stated.log();
  auto client = stated.client();
  ASSERT_TRUE(client) << client.error().message();
  const auto accepted = [&] {
    auto stats = client->stats();
    EXPECT_TRUE(stats) << stats.error().message();
    return stats ? stats->packets_accepted() : 0;
  };

  // Boot 1, through the tap, which records its first packet.
  std::string recorded;
  {
    Tap tap(stated.ports().udp);
    std::vector<std::string> args{binPath("metawall-handheld"),
                                  "--server",
                                  tap.address(),
                                  "--device",
                                  "3",
                                  "--orbit",
                                  "--frames",
                                  "5",
                                  "--key",
                                  keys,
                                  "--rate",
                                  "100",
                                  "--exit-at-end"};
    const ProgramResult run = runProgram(args, 60);
    ASSERT_EQ(run.exit_code, 0) << run.err;
    const auto end = std::chrono::steady_clock::now() + 10s;
    while (tap.forwarded() < 5 && std::chrono::steady_clock::now() < end) {
      std::this_thread::sleep_for(10ms);
    }
    ASSERT_GE(tap.forwarded(), 5u);
    recorded = tap.first();
  }
  // Nine restarts of the handheld.
  for (int boot = 2; boot <= 10; ++boot) {
    const ProgramResult run = runProgram(handheldArgs(stated, 3,
                                                      {"--orbit", "--frames", "3", "--keys", keys,
                                                       "--rate", "100", "--exit-at-end"}),
                                         60);
    ASSERT_EQ(run.exit_code, 0) << run.err;
  }
  // The live handheld: an endless orbit.
  DaemonProcess live(handheldArgs(stated, 3, {"--orbit", "--keys", keys, "--rate", "100"}),
                     dir.path() / "live.log");
  const auto first_live = waitForDevice(
      stated, 3, [](const v1::DeviceState& d) { return d.packet().sequence() >= 10; });
  ASSERT_TRUE(first_live && first_live->packet().sequence() >= 10) << live.log();
  const uint64_t live_boot = first_live->packet().boot_id();
  const uint64_t before = accepted();

  // The replay, sent straight to stated.
  Tap replay(stated.ports().udp);
  replay.send(recorded);
  v1::StatedStats stats;
  const auto end = std::chrono::steady_clock::now() + 10s;
  while (std::chrono::steady_clock::now() < end) {
    auto s = client->stats();
    ASSERT_TRUE(s) << s.error().message();
    stats = *s;
    if (droppedFor(stats, "old_boot") > 0) break;
    std::this_thread::sleep_for(20ms);
  }
  EXPECT_EQ(droppedFor(stats, "old_boot"), 1u) << stated.log();
  EXPECT_EQ(droppedFor(stats, "replayed"), 0u);
  EXPECT_EQ(droppedFor(stats, "clock_skew"), 0u);
  // The live handheld keeps being accepted, its boot unchanged.
  const uint64_t seen = first_live->packet().sequence();
  const auto later = waitForDevice(
      stated, 3, [&](const v1::DeviceState& d) { return d.packet().sequence() >= seen + 20; });
  ASSERT_TRUE(later && later->packet().sequence() >= seen + 20) << live.log();
  EXPECT_EQ(later->packet().boot_id(), live_boot);
  EXPECT_GT(accepted(), before);
  EXPECT_EQ(live.stop(SIGTERM, 10s), 0) << live.log();
}

TEST(HandheldIntegration, SignalsEndAnEndlessOrbitCleanly) {
  TempDir dir;
  Stated stated(dir);
  ASSERT_TRUE(stated.up()) << stated.log();
  uint32_t device = 20;
  for (const int signo : {SIGTERM, SIGINT}) {
    DaemonProcess handheld(handheldArgs(stated, device, {"--orbit", "--rate", "100"}),
                           dir.path() / fmt::format("handheld-{}.log", device));
    // It keeps sending: the sequence grows past one orbit's start.
    ASSERT_TRUE(waitForDevice(stated, device, [](const v1::DeviceState& d) {
      return d.packet().sequence() >= 20;
    })) << handheld.log();
    EXPECT_EQ(handheld.stop(signo, 10s), 0) << handheld.log();
    ++device;
  }
}

TEST(HandheldIntegration, CommandLineErrorsAreClear) {
  TempDir dir;
  const std::string handheld = binPath("metawall-handheld");
  const ProgramResult help = runProgram({handheld, "--help"}, 30);
  EXPECT_EQ(help.exit_code, 0);
  EXPECT_NE(help.out.find("--frame-locked"), std::string::npos) << help.out;
  const ProgramResult version = runProgram({handheld, "--version"}, 30);
  EXPECT_EQ(version.exit_code, 0);
  EXPECT_NE(version.out.find("metawall-handheld"), std::string::npos);

  const ProgramResult nowhere = runProgram({handheld, "--device", "1", "--orbit"}, 30);
  EXPECT_EQ(nowhere.exit_code, 2);
  EXPECT_NE(nowhere.err.find("metawall-handheld: where is stated? Give --wall FILE (its "
                             "stated.udp) or --udp HOST:PORT\nRun 'metawall-handheld --help'"),
            std::string::npos)
      << nowhere.err;

  const std::vector<std::string> base{handheld, "--udp", "127.0.0.1:9", "--device", "1"};
  const auto run = [&](std::vector<std::string> more) {
    std::vector<std::string> argv = base;
    argv.insert(argv.end(), more.begin(), more.end());
    return runProgram(argv, 30);
  };
  EXPECT_EQ(run({}).exit_code, 2);                                // no mode
  EXPECT_EQ(run({"--orbit", "--script", "x.csv"}).exit_code, 2);  // two modes
  const ProgramResult realtime = run({"--orbit", "--realtime"});
  EXPECT_EQ(realtime.exit_code, 2);
  EXPECT_NE(realtime.err.find("--realtime plays a --script"), std::string::npos) << realtime.err;
  const ProgramResult ui = run({"--ui"});
  EXPECT_EQ(ui.exit_code, 2);
  EXPECT_NE(ui.err.find("--ui needs --wall FILE"), std::string::npos) << ui.err;

  const std::string bad = writeFile(
      dir.file("bad.csv"), std::string(handheld::kScriptHeader) + "\n0,0.5,2,1,0,0,1,0,0,1\n");
  const ProgramResult script = run({"--script", bad});
  EXPECT_EQ(script.exit_code, 3);
  EXPECT_NE(script.err.find(bad + ":2:7: gaze_y: 2 is outside [0, 1]"), std::string::npos)
      << script.err;

  const std::string keys = writeFile(dir.file("keys.txt"), fmt::format("4 {}\n", kKeyHex));
  const ProgramResult key = run({"--orbit", "--keys", keys});
  EXPECT_EQ(key.exit_code, 3);
  EXPECT_NE(key.err.find(keys + ": no key for device 1"), std::string::npos) << key.err;
}

// An Xvfb of its own (-displayfd picks a free display), killed at the end.
class Xvfb {
 public:
  explicit Xvfb(const TempDir& dir)
      : process_({"/usr/bin/Xvfb", "-displayfd", "1", "-nolisten", "tcp", "-screen", "0",
                  "1280x1024x24"},
                 dir.path() / "xvfb.log") {
    const auto end = std::chrono::steady_clock::now() + 10s;
    while (display_.empty() && std::chrono::steady_clock::now() < end) {
      std::this_thread::sleep_for(20ms);
      std::istringstream in(process_.log());
      std::string line;
      while (std::getline(in, line)) {
        if (!line.empty() && line.find_first_not_of("0123456789") == std::string::npos) {
          display_ = ":" + line;
        }
      }
    }
  }
  const std::string& display() const { return display_; }
  std::string log() const { return process_.log(); }

 private:
  DaemonProcess process_;
  std::string display_;
};

// "NAME v1 v2 ..." lines of the UI's --ui-layout file.
std::map<std::string, std::vector<double>> readLayout(const fs::path& path) {
  std::map<std::string, std::vector<double>> layout;
  for (const std::string& line : readLines(path)) {
    std::istringstream in(line);
    std::string name;
    in >> name;
    double v = 0;
    while (in >> v) layout[name].push_back(v);
  }
  return layout;
}

TEST(HandheldIntegration, DragOnTheMiniatureMovesTheGazeStatedReports) {
  if (!fs::exists("/usr/bin/Xvfb") || !fs::exists("/usr/bin/xdotool")) {
    GTEST_SKIP() << "Xvfb or xdotool is not installed";
  }
  TempDir dir;
  Xvfb xvfb(dir);
  ASSERT_FALSE(xvfb.display().empty()) << xvfb.log();
  // xdotool, run below, talks to this display too.
  ASSERT_EQ(setenv("DISPLAY", xvfb.display().c_str(), 1), 0);
  Stated stated(dir);
  ASSERT_TRUE(stated.up()) << stated.log();

  const fs::path artifacts = METAWALL_ARTIFACT_DIR;
  fs::create_directories(artifacts);
  const fs::path screenshot = artifacts / "handheld_ui.png";
  fs::remove(screenshot);
  const fs::path layout_path = dir.path() / "layout.txt";
  DaemonProcess ui(
      handheldArgs(stated, 2,
                   {"--ui", "--wall", stated.wall(), "--rate", "30", "--ui-layout",
                    layout_path.string(), "--screenshot", screenshot.string()}),
      dir.path() / "handheld.log",
      {"DISPLAY=" + xvfb.display(), "SDL_VIDEODRIVER=x11", "SDL_RENDER_DRIVER=software"});
  const auto end = std::chrono::steady_clock::now() + 20s;
  while (!fs::exists(layout_path) && ui.running() && std::chrono::steady_clock::now() < end) {
    std::this_thread::sleep_for(20ms);
  }
  ASSERT_TRUE(fs::exists(layout_path)) << ui.log();
  const auto layout = readLayout(layout_path);
  ASSERT_EQ(layout.count("miniature"), 1u);
  ASSERT_EQ(layout.at("miniature").size(), 4u);
  ASSERT_EQ(layout.at("pad").size(), 3u);
  const std::vector<double> m = layout.at("miniature");  // x y w h of the wall plane
  const std::vector<double> pad = layout.at("pad");      // centre x, y, unit length

  // Untouched, the handheld sends the wall's centre and the identity axes.
  ASSERT_TRUE(waitForDevice(stated, 2, [](const v1::DeviceState& d) {
    return d.packet().gaze_x() == 0.5f && d.packet().gaze_y() == 0.5f;
  })) << ui.log();

  const ProgramResult search = runProgram(
      {"/usr/bin/xdotool", "search", "--sync", "--onlyvisible", "--name", "metawall-handheld"}, 30);
  ASSERT_EQ(search.exit_code, 0) << search.err;
  const std::string window = search.out.substr(0, search.out.find('\n'));
  ASSERT_FALSE(window.empty());

  // Drag the gaze icon from the centre of the wall towards (0.85, 0.2): right and up.
  const auto at = [&](double gx, double gy) {
    return std::vector<std::string>{"mousemove",
                                    "--window",
                                    window,
                                    std::to_string(static_cast<int>(std::lround(m[0] + gx * m[2]))),
                                    std::to_string(static_cast<int>(std::lround(m[1] + gy * m[3]))),
                                    "sleep",
                                    "0.15"};
  };
  std::vector<std::string> drag{"/usr/bin/xdotool"};
  const auto append = [&](std::vector<std::string> more) {
    drag.insert(drag.end(), more.begin(), more.end());
  };
  append(at(0.5, 0.5));
  append({"mousedown", "1", "sleep", "0.2"});
  for (int step = 1; step <= 5; ++step) {
    const double t = step / 5.0;
    append(at(0.5 + t * 0.35, 0.5 - t * 0.3));
  }
  append({"sleep", "0.5", "mouseup", "1", "sleep", "0.2"});
  const ProgramResult dragged = runProgram(drag, 30);
  ASSERT_EQ(dragged.exit_code, 0) << dragged.err;

  const auto moved = waitForDevice(stated, 2, [](const v1::DeviceState& d) {
    return std::abs(d.packet().gaze_x() - 0.85) < 0.02 &&
           std::abs(d.packet().gaze_y() - 0.2) < 0.02;
  });
  ASSERT_TRUE(moved);
  EXPECT_NEAR(moved->packet().gaze_x(), 0.85, 0.02) << ui.log();
  EXPECT_NEAR(moved->packet().gaze_y(), 0.2, 0.02) << ui.log();

  // A quarter turn about the view axis, as a user makes it: the Y handle's tip (one unit up from
  // the pad's centre) dragged round to the left, then the X handle's tip (one unit right) round
  // to the top.
  const auto pad_at = [&](double ax, double ay) {
    return std::vector<std::string>{
        "mousemove",
        "--window",
        window,
        std::to_string(static_cast<int>(std::lround(pad[0] + ax * pad[2]))),
        std::to_string(static_cast<int>(std::lround(pad[1] - ay * pad[2]))),
        "sleep",
        "0.15"};
  };
  const auto turn_handle = [&](double from_deg) {
    drag = {"/usr/bin/xdotool"};
    for (int step = 0; step <= 3; ++step) {
      const double a = (from_deg + 30.0 * step) * M_PI / 180.0;
      append(pad_at(std::cos(a), std::sin(a)));
      if (step == 0) append({"mousedown", "1", "sleep", "0.2"});
    }
    append({"sleep", "0.5", "mouseup", "1", "sleep", "0.2"});
    return runProgram(drag, 30);
  };
  const ProgramResult turned_y = turn_handle(90);
  ASSERT_EQ(turned_y.exit_code, 0) << turned_y.err;
  const ProgramResult turned_x = turn_handle(0);
  ASSERT_EQ(turned_x.exit_code, 0) << turned_x.err;
  const auto axes = waitForDevice(stated, 2, [](const v1::DeviceState& d) {
    return d.packet().axes_size() == 3 && std::abs(d.packet().axes(0).y() - 1.0) < 0.05 &&
           std::abs(d.packet().axes(1).x() + 1.0) < 0.05;
  });
  ASSERT_TRUE(axes);
  ASSERT_EQ(axes->packet().axes_size(), 3);
  std::array<wall::Axis2, 3> sent;
  for (int a = 0; a < 3; ++a) sent[a] = {axes->packet().axes(a).x(), axes->packet().axes(a).y()};
  EXPECT_NEAR(sent[0].x, 0.0, 0.05);
  EXPECT_NEAR(sent[0].y, 1.0, 0.05);
  EXPECT_NEAR(sent[1].x, -1.0, 0.05);
  EXPECT_NEAR(sent[1].y, 0.0, 0.05);
  EXPECT_EQ(sent[2], (wall::Axis2{0, 0}));  // Z untouched: it points at the viewer
  // What the renderers make of it: the model turned a quarter turn anticlockwise, unscaled.
  const wall::HypervolumeView view = wall::hypervolumeView(sent);
  EXPECT_FALSE(view.degenerate);
  EXPECT_NEAR(view.scale, 1.0, 0.05);
  const glm::dmat3 quarter(0, 1, 0, -1, 0, 0, 0, 0, 1);  // columns: where X, Y, Z point
  for (int c = 0; c < 3; ++c) {
    for (int r = 0; r < 3; ++r) EXPECT_NEAR(view.rotation[c][r], quarter[c][r], 0.05) << c << r;
  }
  EXPECT_NEAR(axes->packet().gaze_x(), 0.85, 0.02);  // the gaze stayed where it was put

  // SIGTERM: the UI writes what the window shows and exits cleanly.
  ASSERT_EQ(ui.stop(SIGTERM, 15s), 0) << ui.log();
  auto png = scanout::readPng(screenshot);
  ASSERT_TRUE(png) << png.error().message() << "\n" << ui.log();
  EXPECT_EQ(png->width, static_cast<int>(layout.at("window")[0]));
  EXPECT_EQ(png->height, static_cast<int>(layout.at("window")[1]));
  // The gaze icon (yellow) is drawn where the gaze is now.
  const int gx = static_cast<int>(m[0] + 0.85 * m[2]) + 6,
            gy = static_cast<int>(m[1] + 0.2 * m[3]) + 6;
  const uint32_t icon = png->pixel(gx, gy);
  const uint8_t r = icon & 0xff, g = (icon >> 8) & 0xff, b = (icon >> 16) & 0xff;
  EXPECT_GT(r, 150) << fmt::format("pixel ({}, {}) = {:08x}", gx, gy, icon);
  EXPECT_GT(g, 100);
  EXPECT_LT(b, 120);
  std::printf("handheld UI screenshot: %s\n", screenshot.c_str());
}

}  // namespace
}  // namespace metawall::testing

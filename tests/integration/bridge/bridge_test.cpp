// metawall-bridge as a real process on 127.0.0.1, between a tracker and a real metawall-stated:
// Pupil Capture played by fake_pupil_capture.py (Pupil Remote's REQ/REP and the backbone's PUB,
// ZeroMQ + msgpack), OpenTrack by raw UDP datagrams from the test. What reaches stated is read
// from its snapshot (QueryClient), what the bridge dropped from its /metrics.
#include <arpa/inet.h>
#include <netinet/in.h>
#include <poll.h>
#include <sys/socket.h>
#include <unistd.h>

#include <fmt/format.h>
#include <gtest/gtest.h>

#include <array>
#include <bit>
#include <chrono>
#include <csignal>
#include <memory>
#include <optional>
#include <string>
#include <thread>
#include <vector>

#include "compositord_harness.h"
#include "metawall/daemon/port_file.h"
#include "metawall/state/query_client.h"
#include "metawall/v1/handheld.pb.h"
#include "run_program.h"
#include "temp_dir.h"

namespace metawall::testing {
namespace {

using namespace std::chrono_literals;

const std::string kKeyHex = "00112233445566778899aabbccddeeff00112233445566778899aabbccddeeff";
constexpr uint32_t kEyeDevice = 7;
constexpr uint32_t kHeadDevice = 8;

uint64_t wallNowUs() {
  return static_cast<uint64_t>(std::chrono::duration_cast<std::chrono::microseconds>(
                                   std::chrono::system_clock::now().time_since_epoch())
                                   .count());
}

template <class F>
bool waitFor(F condition, std::chrono::milliseconds timeout = 8s) {
  const auto end = std::chrono::steady_clock::now() + timeout;
  while (std::chrono::steady_clock::now() < end) {
    if (condition()) return true;
    std::this_thread::sleep_for(10ms);
  }
  return condition();
}

uint16_t portOf(const std::optional<std::string>& address) {
  return address ? static_cast<uint16_t>(std::stoi(address->substr(address->rfind(':') + 1))) : 0;
}

void sendUdp(uint16_t port, const std::string& bytes) {
  const int fd = ::socket(AF_INET, SOCK_DGRAM, 0);
  sockaddr_in to{};
  to.sin_family = AF_INET;
  to.sin_port = htons(port);
  to.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  ::sendto(fd, bytes.data(), bytes.size(), 0, reinterpret_cast<sockaddr*>(&to), sizeof(to));
  ::close(fd);
}

// A real stated on kernel-picked loopback ports, signed packets only (devices 7 and 8 share
// the test key), with `wall_extra` added to its wall file (a head_frame).
class Stated {
 public:
  explicit Stated(TempDir& dir, const std::string& wall_extra = "") {
    std::string wall = testWallText(TestWallSpec{});
    wall +=
        "stated { udp: \"127.0.0.1:0\" query: \"tcp:127.0.0.1:0\" http: \"127.0.0.1:0\" "
        "stale_after_ms: 2000 }\n";
    wall += wall_extra;
    wall_path_ = writeFile(dir.file("wall.textproto"), wall);
    keys_path_ = writeFile(dir.file("keys.txt"), fmt::format("{} {}\n{} {}\n", kEyeDevice, kKeyHex,
                                                             kHeadDevice, kKeyHex));
    process_ = std::make_unique<DaemonProcess>(
        std::vector<std::string>{binPath("metawall-stated"), "--wall", wall_path_, "--keys",
                                 keys_path_, "--port-file", dir.file("stated.ports")},
        dir.path() / "stated.log");
    const auto ports = waitForPortFile(dir.file("stated.ports"), {"udp", "query"}, 20s);
    if (ports) {
      udp_ = *ports->get("udp");
      query_ = *ports->get("query");
    }
  }
  bool ready() const { return !udp_.empty(); }
  const std::string& udp() const { return udp_; }
  const std::string& wallPath() const { return wall_path_; }
  const std::string& keysPath() const { return keys_path_; }
  std::string log() const { return process_->log(); }

  // The device's state in the current snapshot, if stated has one.
  std::optional<v1::DeviceState> device(uint32_t id) {
    auto client = state::QueryClient::connect(query_, 2000);
    if (!client) return std::nullopt;
    auto snapshot = client->current();
    if (!snapshot) return std::nullopt;
    for (const auto& d : snapshot->devices()) {
      if (d.device_id() == id) return d;
    }
    return std::nullopt;
  }

 private:
  std::string wall_path_, keys_path_, udp_, query_;
  std::unique_ptr<DaemonProcess> process_;
};

// metawall-bridge with the common flags of the test's stated and `args` (its subcommand).
class Bridge {
 public:
  Bridge(TempDir& dir, const Stated& stated, uint32_t device, std::vector<std::string> args) {
    std::vector<std::string> argv = {binPath("metawall-bridge"),
                                     "--wall",
                                     stated.wallPath(),
                                     "--udp",
                                     stated.udp(),
                                     "--device",
                                     std::to_string(device),
                                     "--keys",
                                     stated.keysPath(),
                                     "--metrics",
                                     "127.0.0.1:0",
                                     "--port-file",
                                     dir.file("bridge.ports")};
    argv.insert(argv.end(), args.begin(), args.end());
    process_ = std::make_unique<DaemonProcess>(argv, dir.path() / "bridge.log");
    ports_ = waitForPortFile(dir.file("bridge.ports"), {"metrics"}, 10s);
  }
  bool ready() const { return ports_.has_value(); }
  DaemonProcess& process() { return *process_; }
  uint16_t listenPort() const { return portOf(ports_->get("listen")); }
  std::string log() const { return process_->log(); }

  // One sample of its /metrics ("NAME" or "NAME{LABELS}"); -1 when absent.
  double metric(const std::string& sample) {
    const std::string text = "\n" + fetchMetrics(portOf(ports_->get("metrics")));
    const std::string line = "\n" + sample + " ";
    const auto at = text.find(line);
    return at == std::string::npos ? -1 : std::stod(text.substr(at + line.size()));
  }
  double dropped(const std::string& reason) {
    return metric(fmt::format("metawall_bridge_samples_dropped_total{{reason=\"{}\"}}", reason));
  }

 private:
  std::unique_ptr<DaemonProcess> process_;
  std::optional<daemon::PortFile> ports_;
};

// fake_pupil_capture.py, on a kernel-picked Remote port or the one given.
class FakeCapture {
 public:
  FakeCapture(TempDir& dir, const std::string& name, uint16_t remote_port = 0) {
    const std::string port_file = dir.file(name + ".ports");
    std::vector<std::string> argv = {METAWALL_PYTHON3, METAWALL_FAKE_PUPIL, "--port-file",
                                     port_file};
    if (remote_port != 0) {
      argv.push_back("--remote-port");
      argv.push_back(std::to_string(remote_port));
    }
    process_ = std::make_unique<DaemonProcess>(argv, dir.path() / (name + ".log"));
    const auto ports = waitForPortFile(port_file, {"remote", "pub", "control"}, 10s);
    if (ports) {
      remote_ = *ports->port("remote");
      pub_ = *ports->port("pub");
      control_ = *ports->port("control");
    }
  }
  bool ready() const { return control_ != 0; }
  uint16_t remotePort() const { return remote_; }
  uint16_t pubPort() const { return pub_; }
  std::string log() const { return process_->log(); }
  DaemonProcess& process() { return *process_; }
  // What it publishes from now on (fake_pupil_capture.py's commands).
  void command(const std::string& json) { sendUdp(control_, json); }
  void gaze(const std::string& entries, const std::string& topic = "surfaces.wall") {
    command(fmt::format(R"({{"topic": "{}", "gaze": [{}]}})", topic, entries));
  }

 private:
  std::unique_ptr<DaemonProcess> process_;
  uint16_t remote_ = 0, pub_ = 0, control_ = 0;
};

// Waits until stated shows `device`'s gaze at (x, y).
bool gazeArrives(Stated& stated, uint32_t device, float x, float y,
                 std::chrono::milliseconds timeout = 8s) {
  return waitFor(
      [&] {
        const auto d = stated.device(device);
        return d && std::abs(d->packet().gaze_x() - x) < 1e-4f &&
               std::abs(d->packet().gaze_y() - y) < 1e-4f;
      },
      timeout);
}

TEST(Bridge, PupilGazeOnTheSurfaceReachesStatedFlippedAndBadSamplesAreCounted) {
  TempDir dir;
  Stated stated(dir);
  ASSERT_TRUE(stated.ready()) << stated.log();
  FakeCapture capture(dir, "capture");
  ASSERT_TRUE(capture.ready()) << capture.log();
  Bridge bridge(dir, stated, kEyeDevice,
                {"pupil", "--remote", fmt::format("127.0.0.1:{}", capture.remotePort()),
                 "--surface", "wall", "--min-confidence", "0.6"});
  ASSERT_TRUE(bridge.ready()) << bridge.log();

  // norm_pos (0.25, 0.8) from the surface's bottom left: (0.25, 0.2) from the wall's top left.
  capture.gaze(R"({"x": 0.25, "y": 0.8, "confidence": 0.95})");
  ASSERT_TRUE(gazeArrives(stated, kEyeDevice, 0.25f, 0.2f)) << bridge.log() << stated.log();
  const auto d = stated.device(kEyeDevice);
  ASSERT_TRUE(d);
  EXPECT_EQ(d->packet().carries(), static_cast<uint32_t>(v1::CARRIES_GAZE));
  EXPECT_EQ(d->packet().axes_size(), 0);
  EXPECT_FALSE(d->stale());
  // The sample's Pupil time, mapped to the Unix clock (the fake's Pupil time is 5000 s off its
  // monotonic clock, nowhere near the Unix time).
  const double age_s =
      (static_cast<double>(wallNowUs()) - static_cast<double>(d->packet().send_time_us())) / 1e6;
  EXPECT_LT(std::abs(age_s), 1.0) << d->packet().send_time_us();
  EXPECT_GT(bridge.metric("metawall_bridge_samples_accepted_total"), 0);
  EXPECT_GT(bridge.metric("metawall_bridge_packets_sent_total"), 0);

  // Low confidence and off the surface: dropped, counted, and stated keeps the last good gaze.
  capture.gaze(
      R"({"x": 0.9, "y": 0.9, "confidence": 0.3}, {"x": 0.7, "y": 0.7, "confidence": 0.99, "on_surf": false})");
  EXPECT_TRUE(waitFor([&] {
    return bridge.dropped("low_confidence") >= 5 && bridge.dropped("off_surface") >= 5;
  })) << bridge.log();
  auto still = stated.device(kEyeDevice);
  ASSERT_TRUE(still);
  EXPECT_FLOAT_EQ(still->packet().gaze_x(), 0.25f);
  EXPECT_FLOAT_EQ(still->packet().gaze_y(), 0.2f);

  // Garbage msgpack and another surface's topic ("surfaces.wall2" matches the subscription's
  // prefix): counted, and the bridge lives on.
  capture.command(R"({"topic": "surfaces.wall", "raw_hex": "c1ff0093"})");
  EXPECT_TRUE(waitFor([&] { return bridge.dropped("malformed") >= 3; })) << bridge.log();
  capture.gaze(R"({"x": 0.6, "y": 0.6, "confidence": 0.99})", "surfaces.wall2");
  EXPECT_TRUE(waitFor([&] { return bridge.dropped("wrong_topic") >= 3; })) << bridge.log();
  capture.gaze(
      R"({"x": 0.5, "y": 0.5, "confidence": 0.5}, {"x": 1e9, "y": 0.5, "confidence": 0.99})");
  EXPECT_TRUE(waitFor([&] { return bridge.dropped("out_of_range") >= 3; })) << bridge.log();
  EXPECT_TRUE(bridge.process().running());
  still = stated.device(kEyeDevice);
  ASSERT_TRUE(still);
  EXPECT_FLOAT_EQ(still->packet().gaze_x(), 0.25f);

  capture.gaze(R"({"x": 0.75, "y": 0.1, "confidence": 0.9})");
  EXPECT_TRUE(gazeArrives(stated, kEyeDevice, 0.75f, 0.9f)) << bridge.log();
  EXPECT_EQ(bridge.metric("metawall_bridge_pupil_subscriptions_total"), 1);
  EXPECT_EQ(bridge.process().stop(SIGTERM, 5s), 0) << bridge.log();
}

TEST(Bridge, PupilFixationsModeSendsFixations) {
  TempDir dir;
  Stated stated(dir);
  ASSERT_TRUE(stated.ready()) << stated.log();
  FakeCapture capture(dir, "capture");
  ASSERT_TRUE(capture.ready()) << capture.log();
  Bridge bridge(dir, stated, kEyeDevice,
                {"pupil", "--remote", fmt::format("127.0.0.1:{}", capture.remotePort()),
                 "--surface", "wall", "--fixations"});
  ASSERT_TRUE(bridge.ready()) << bridge.log();
  // A fixation without a confidence is kept; the gaze of the same message is not sent.
  capture.command(
      R"({"topic": "surfaces.wall", "gaze": [{"x": 0.9, "y": 0.9, "confidence": 1.0}], "fixations": [{"x": 0.3, "y": 0.6}]})");
  EXPECT_TRUE(gazeArrives(stated, kEyeDevice, 0.3f, 0.4f)) << bridge.log();
}

TEST(Bridge, PupilCaptureRestartingOnANewPortIsFollowed) {
  TempDir dir;
  Stated stated(dir);
  ASSERT_TRUE(stated.ready()) << stated.log();
  auto capture = std::make_unique<FakeCapture>(dir, "capture1");
  ASSERT_TRUE(capture->ready()) << capture->log();
  const uint16_t remote_port = capture->remotePort();
  const uint16_t old_pub = capture->pubPort();
  Bridge bridge(
      dir, stated, kEyeDevice,
      {"pupil", "--remote", fmt::format("127.0.0.1:{}", remote_port), "--surface", "wall"});
  ASSERT_TRUE(bridge.ready()) << bridge.log();
  capture->gaze(R"({"x": 0.1, "y": 0.9, "confidence": 0.9})");
  ASSERT_TRUE(gazeArrives(stated, kEyeDevice, 0.1f, 0.1f)) << bridge.log();

  // Capture dies and comes back on the same Remote port with a new backbone port.
  capture->process().stop(SIGKILL, 5s);
  capture.reset();
  std::unique_ptr<FakeCapture> restarted;
  for (int attempt = 0; attempt < 5; ++attempt) {
    restarted =
        std::make_unique<FakeCapture>(dir, fmt::format("capture2-{}", attempt), remote_port);
    if (restarted->ready() && restarted->pubPort() != old_pub) break;
    restarted.reset();
  }
  ASSERT_TRUE(restarted) << "no fake Capture on port " << remote_port << " with a new PUB port";
  restarted->gaze(R"({"x": 0.9, "y": 0.2, "confidence": 0.9})");
  EXPECT_TRUE(gazeArrives(stated, kEyeDevice, 0.9f, 0.8f, 12s)) << bridge.log();
  EXPECT_GE(bridge.metric("metawall_bridge_pupil_subscriptions_total"), 2);
  EXPECT_GE(bridge.metric("metawall_bridge_pupil_silences_total"), 1);
  EXPECT_TRUE(bridge.process().running());
}

// Six little-endian doubles, as OpenTrack's "UDP over network" sends them.
std::string openTrackDatagram(std::array<double, 6> v) {
  std::string out;
  for (const double d : v) {
    const auto bits = std::bit_cast<uint64_t>(d);
    for (int i = 0; i < 8; ++i) out.push_back(static_cast<char>((bits >> (8 * i)) & 0xff));
  }
  return out;
}

TEST(Bridge, OpenTrackHeadPoseReachesStatedInTheWallFrameAndBadDatagramsAreCounted) {
  TempDir dir;
  // The tracker sits 0.5 m right of the wall's centre, 0.25 m below it and 1 m out; its x points
  // left, its y out of the wall and its z up.
  Stated stated(
      dir, "head_frame { origin_x_m: 0.5 origin_y_m: -0.25 origin_z_m: 1.0 axes: \"-x,z,y\" }\n");
  ASSERT_TRUE(stated.ready()) << stated.log();
  Bridge bridge(dir, stated, kHeadDevice, {"opentrack", "--listen", "127.0.0.1:0"});
  ASSERT_TRUE(bridge.ready()) << bridge.log();
  ASSERT_NE(bridge.listenPort(), 0);

  // x 10 cm, y 20 cm, z 30 cm: wall x 0.5 - 0.1, y -0.25 + 0.3, z 1.0 + 0.2.
  sendUdp(bridge.listenPort(), openTrackDatagram({10, 20, 30, 5, -6, 7}));
  std::optional<v1::DeviceState> d;
  ASSERT_TRUE(waitFor([&] {
    d = stated.device(kHeadDevice);
    return d.has_value();
  })) << bridge.log()
      << stated.log();
  EXPECT_EQ(d->packet().carries(), static_cast<uint32_t>(v1::CARRIES_HEAD));
  ASSERT_TRUE(d->packet().has_head());
  const auto& h = d->packet().head();
  EXPECT_NEAR(h.x_m(), 0.4, 1e-6);
  EXPECT_NEAR(h.y_m(), 0.05, 1e-6);
  EXPECT_NEAR(h.z_m(), 1.2, 1e-6);
  EXPECT_FLOAT_EQ(h.yaw_deg(), 5);
  EXPECT_FLOAT_EQ(h.pitch_deg(), -6);
  EXPECT_FLOAT_EQ(h.roll_deg(), 7);
  const double age_s =
      (static_cast<double>(wallNowUs()) - static_cast<double>(d->packet().send_time_us())) / 1e6;
  EXPECT_LT(std::abs(age_s), 2.0);
  const uint64_t first_sequence = d->packet().sequence();

  // Truncated, oversized, NaN, huge, a wild angle: counted and dropped.
  const std::string good = openTrackDatagram({0, 0, 0, 0, 0, 0});
  sendUdp(bridge.listenPort(), good.substr(0, 40));
  sendUdp(bridge.listenPort(), good + "x");
  sendUdp(bridge.listenPort(), openTrackDatagram({std::nan(""), 0, 0, 0, 0, 0}));
  sendUdp(bridge.listenPort(),
          openTrackDatagram({0, 0, 0, 0, std::numeric_limits<double>::infinity(), 0}));
  sendUdp(bridge.listenPort(), openTrackDatagram({1e6, 0, 0, 0, 0, 0}));
  sendUdp(bridge.listenPort(), openTrackDatagram({0, 0, 0, 400, 0, 0}));
  EXPECT_TRUE(waitFor([&] {
    return bridge.dropped("truncated") == 1 && bridge.dropped("oversized") == 1 &&
           bridge.dropped("non_finite") == 2 && bridge.dropped("out_of_range") == 2;
  })) << bridge.log();
  EXPECT_EQ(bridge.metric("metawall_bridge_messages_total"), 7);
  EXPECT_EQ(bridge.metric("metawall_bridge_samples_accepted_total"), 1);
  d = stated.device(kHeadDevice);
  ASSERT_TRUE(d);
  EXPECT_EQ(d->packet().sequence(), first_sequence);
  EXPECT_NEAR(d->packet().head().x_m(), 0.4, 1e-6);

  // It lives on: the next good sample arrives as the next packet.
  sendUdp(bridge.listenPort(), openTrackDatagram({-10, 0, 0, 0, 0, 0}));
  EXPECT_TRUE(waitFor([&] {
    d = stated.device(kHeadDevice);
    return d && d->packet().sequence() == first_sequence + 1;
  })) << bridge.log();
  EXPECT_NEAR(d->packet().head().x_m(), 0.6, 1e-6);
  EXPECT_NEAR(d->packet().head().y_m(), -0.25, 1e-6);
  EXPECT_NEAR(d->packet().head().z_m(), 1.0, 1e-6);
  EXPECT_EQ(bridge.process().stop(SIGTERM, 5s), 0) << bridge.log();
}

TEST(Bridge, UsageErrorsExit2InTheProjectsStyle) {
  const auto run = [](std::vector<std::string> args) {
    args.insert(args.begin(), binPath("metawall-bridge"));
    return runProgram(args, 20);
  };
  auto r =
      run({"pupil", "--remote", "127.0.0.1:50020", "--surface", "wall", "--udp", "127.0.0.1:9"});
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_NE(r.err.find("--device"), std::string::npos) << r.err;
  EXPECT_NE(r.err.find("Run 'metawall-bridge"), std::string::npos) << r.err;
  r = run({"--device", "1", "--udp", "127.0.0.1:9", "pupil", "--surface", "wall"});
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_NE(r.err.find("--remote"), std::string::npos) << r.err;
  r = run({"--device", "1", "--udp", "127.0.0.1:9", "pupil", "--remote", "nohost", "--surface",
           "wall"});
  EXPECT_EQ(r.exit_code, 2) << r.err;
  EXPECT_NE(r.err.find("--remote 'nohost': expected HOST:PORT"), std::string::npos) << r.err;
  EXPECT_NE(r.err.find("Run 'metawall-bridge pupil --help'"), std::string::npos) << r.err;
  r = run({"--device", "1", "opentrack", "--listen", "127.0.0.1:0"});
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_NE(r.err.find("where is stated?"), std::string::npos) << r.err;
  r = run({"--device", "1", "--udp", "127.0.0.1:9"});
  EXPECT_EQ(r.exit_code, 2) << r.err;
  r = run({"--device", "1", "--udp", "127.0.0.1:9", "pupl"});
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_NE(r.err.find("pupil"), std::string::npos) << r.err;
}

}  // namespace
}  // namespace metawall::testing

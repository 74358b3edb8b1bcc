// metawall-stated as a real process on 127.0.0.1: packets sealed with libs/state over real UDP,
// queries through QueryClient and metawall-ctl (with and without the wall's stream key), /metrics
// over HTTP.
#include <arpa/inet.h>
#include <netinet/in.h>
#include <poll.h>
#include <sys/socket.h>
#include <sys/un.h>
#include <unistd.h>

#include <fmt/format.h>
#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include <atomic>
#include <chrono>
#include <csignal>
#include <fstream>
#include <map>
#include <optional>
#include <random>
#include <regex>
#include <set>
#include <thread>

#include "compositord_harness.h"
#include "loopback_socket.h"
#include "metawall/auth/handshake.h"
#include "metawall/auth/stream_key.h"
#include "metawall/net/framed_stream.h"
#include "metawall/state/packet_codec.h"
#include "metawall/state/query_client.h"
#include "metawall/state/query_gate.h"
#include "metawall/state/state_service.h"
#include "metawall/wall/wall_file.h"
#include "run_program.h"
#include "temp_dir.h"

namespace metawall::testing {
namespace {

using namespace std::chrono_literals;

const std::string kKeyHex = "00112233445566778899aabbccddeeff00112233445566778899aabbccddeeff";
std::vector<uint8_t> keyBytes() {
  std::vector<uint8_t> key;
  for (size_t i = 0; i < kKeyHex.size(); i += 2) {
    key.push_back(static_cast<uint8_t>(std::stoi(kKeyHex.substr(i, 2), nullptr, 16)));
  }
  return key;
}

uint64_t wallNowUs() {
  return static_cast<uint64_t>(std::chrono::duration_cast<std::chrono::microseconds>(
                                   std::chrono::system_clock::now().time_since_epoch())
                                   .count());
}

// A packet stamped now, as a handheld stamps it (stated checks signed packets' stamps).
v1::HandheldPacket packet(uint32_t device, uint64_t sequence, float gaze_x, float gaze_y = 0.5f,
                          uint64_t boot = 1234, uint64_t frame = 0) {
  v1::HandheldPacket p;
  p.set_send_time_us(wallNowUs());
  p.set_version(state::kWireVersion);
  p.set_device_id(device);
  p.set_boot_id(boot);
  p.set_sequence(sequence);
  p.set_gaze_x(gaze_x);
  p.set_gaze_y(gaze_y);
  p.set_zoom(1);
  p.set_frame(frame);
  return p;
}

// A plain TCP socket connected to stated's query address "tcp:127.0.0.1:PORT", for tests that
// write bytes no QueryClient would; -1 when the connect fails.
int connectRaw(const std::string& address) {
  return connectLoopback(static_cast<uint16_t>(std::stoi(address.substr(address.rfind(':') + 1))));
}

template <class F>
bool waitFor(F condition, std::chrono::milliseconds timeout = 10s) {
  const auto end = std::chrono::steady_clock::now() + timeout;
  while (std::chrono::steady_clock::now() < end) {
    if (condition()) return true;
    std::this_thread::sleep_for(10ms);
  }
  return condition();
}

// One stated on kernel-picked ports, with a UDP socket to feed it.
class Stated {
 public:
  struct Setup {
    bool keys = true;
    uint32_t stale_ms = 2000;
    std::vector<std::string> extra_args;
    bool unix_query = false;
    std::string wall_extra;  // more wall file text
    std::vector<std::string> env;
  };

  explicit Stated(Setup setup) {
    std::string wall = testWallText(TestWallSpec{});
    wall += fmt::format(
        "stated {{ udp: \"127.0.0.1:0\" query: \"tcp:127.0.0.1:0\" http: \"127.0.0.1:0\" "
        "stale_after_ms: {} }}\n",
        setup.stale_ms);
    wall += setup.wall_extra;
    wall_path_ = writeFile(dir_.file("wall.textproto"), wall);
    std::vector<std::string> argv = {binPath("metawall-stated"), "--wall", wall_path_,
                                     "--port-file", dir_.file("ports")};
    if (setup.keys) {
      argv.push_back("--keys");
      argv.push_back(
          writeFile(dir_.file("keys.txt"), "# test keys\n1 " + kKeyHex + "\n2 " + kKeyHex + "\n"));
    }
    if (setup.unix_query) {
      argv.push_back("--query");
      argv.push_back("tcp:127.0.0.1:0");
      argv.push_back("--query");
      argv.push_back("unix:" + dir_.file("q.sock"));
    }
    for (const auto& a : setup.extra_args) argv.push_back(a);
    process_ = std::make_unique<DaemonProcess>(argv, dir_.path() / "stated.log", setup.env);
    ready_ = waitFor([&] { return readPorts(); }, 20s);
    fd_ = ::socket(AF_INET, SOCK_DGRAM, 0);
  }
  ~Stated() {
    if (fd_ >= 0) ::close(fd_);
  }

  bool ready() const { return ready_; }
  DaemonProcess& process() { return *process_; }
  const std::string& query() const { return queries_.at(0); }
  const std::vector<std::string>& queries() const { return queries_; }
  uint16_t httpPort() const { return http_port_; }
  std::string log() const { return process_->log(); }
  const std::string& wallPath() const { return wall_path_; }
  // A copy of the wall file naming the query port stated bound, for tools that find stated from
  // the wall (metawall-ctl --wall).
  std::string boundWallPath() {
    std::ifstream in(wall_path_);
    std::string wall((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
    const std::string unbound = "tcp:127.0.0.1:0";
    wall.replace(wall.find(unbound), unbound.size(), query());
    return writeFile(dir_.file("bound.textproto"), wall);
  }

  void sendRaw(const std::string& bytes) {
    sockaddr_in to{};
    to.sin_family = AF_INET;
    to.sin_port = htons(udp_port_);
    to.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
    ::sendto(fd_, bytes.data(), bytes.size(), 0, reinterpret_cast<sockaddr*>(&to), sizeof(to));
  }
  void send(const v1::HandheldPacket& p, bool sign = true) {
    sendRaw(state::sealPacket(p, sign ? keyBytes() : std::vector<uint8_t>{}));
  }
  // Devices 1..count send one padded, unsigned packet each (numbered `sequence`), with a pause
  // now and then so that they stay within the socket's buffer.
  void sendPaddedDevices(uint32_t count, uint64_t sequence);

  state::QueryClient client() {
    auto c = state::QueryClient::connect(query(), 5000);
    EXPECT_TRUE(c) << c.error().message();
    return std::move(*c);
  }
  v1::StatedStats stats() {
    auto s = client().stats();
    EXPECT_TRUE(s) << s.error().message();
    return s ? *s : v1::StatedStats();
  }
  uint64_t dropped(const std::string& reason) {
    const auto s = stats();
    const auto it = s.dropped().find(reason);
    return it == s.dropped().end() ? 0 : it->second;
  }
  // Waits until stated has received `n` datagrams in all.
  bool waitReceived(uint64_t n) {
    return waitFor([&] { return stats().packets_received() >= n; });
  }

  std::string metrics() { return fetchMetrics(http_port_); }

  TempDir& dir() { return dir_; }

  // stated's pid: the process whose command line names this test's port file.
  pid_t pid() {
    if (pid_ <= 0) pid_ = pidWithArgument(dir_.file("ports"));
    return pid_;
  }
  long rssKb() { return vmRssKb(pid()); }

  // One sample of /metrics, "NAME{LABELS}" as written there; -1 when absent.
  double metric(const std::string& name) {
    const std::string text = metrics();
    const std::string line = "\n" + name + " ";
    const auto at = text.find(line);
    return at == std::string::npos ? -1 : std::stod(text.substr(at + line.size()));
  }

 private:
  bool readPorts() {
    auto ports = daemon::PortFile::read(dir_.file("ports"));
    if (!ports) return false;
    const auto portOf = [](const std::optional<std::string>& address) -> uint16_t {
      return address ? static_cast<uint16_t>(std::stoi(address->substr(address->rfind(':') + 1)))
                     : 0;
    };
    udp_port_ = portOf(ports->get("udp"));
    http_port_ = portOf(ports->get("metrics"));
    queries_ = ports->all("query");
    return udp_port_ != 0 && !queries_.empty();
  }

  TempDir dir_;
  std::string wall_path_;
  std::unique_ptr<DaemonProcess> process_;
  bool ready_ = false;
  int fd_ = -1;
  uint16_t udp_port_ = 0, http_port_ = 0;
  std::vector<std::string> queries_;
  pid_t pid_ = -1;
};

TEST(Stated, SealedPacketRoundTripsToCtlJson) {
  Stated stated({});
  ASSERT_TRUE(stated.ready()) << stated.log();
  stated.send(packet(1, 1, 0.25f, 0.75f));
  ASSERT_TRUE(stated.waitReceived(1)) << stated.log();
  const auto result = runProgram({binPath("metawall-ctl"), "--query", stated.query(), "state"}, 30);
  ASSERT_EQ(result.exit_code, 0) << result.err;
  EXPECT_NE(result.out.find("\"gaze_x\": 0.25"), std::string::npos) << result.out;
  EXPECT_NE(result.out.find("\"gaze_y\": 0.75"), std::string::npos) << result.out;
  EXPECT_NE(result.out.find("\"primary_device_id\": 1"), std::string::npos) << result.out;
  EXPECT_NE(result.out.find("\"source\": \"udp\""), std::string::npos) << result.out;
  const auto stats = runProgram({binPath("metawall-ctl"), "--query", stated.query(), "stats"}, 30);
  ASSERT_EQ(stats.exit_code, 0) << stats.err;
  EXPECT_NE(stats.out.find("\"packets_accepted\": 1"), std::string::npos) << stats.out;
  // `snapshot N` peeks: frame 7 is not latched, so it prints the current state (frame 0) and
  // latches nothing.
  const auto snap =
      runProgram({binPath("metawall-ctl"), "--query", stated.query(), "snapshot", "7"}, 30);
  ASSERT_EQ(snap.exit_code, 0) << snap.err;
  EXPECT_NE(snap.out.find("\"frame\": 0"), std::string::npos) << snap.out;
  EXPECT_NE(snap.out.find("\"gaze_x\": 0.25"), std::string::npos) << snap.out;
  EXPECT_NE(stated.metrics().find("metawall_stated_snapshots_latched_total 0"), std::string::npos);
}

// The face an operator meets: ctl finds stated from the wall file (options before or after the
// subcommand), prints numbers as numbers and times as ISO 8601 beside their microseconds, and a
// mistyped subcommand is a usage error that says what was meant.
TEST(Stated, CtlFindsStatedFromTheWallAndPrintsNumbersAndTimes) {
  Stated stated({});
  ASSERT_TRUE(stated.ready()) << stated.log();
  stated.send(packet(1, 1, 0.25f, 0.75f));
  ASSERT_TRUE(stated.waitReceived(1)) << stated.log();
  const std::string wall_path = stated.boundWallPath();

  const auto state = runProgram({binPath("metawall-ctl"), "state", "--wall", wall_path}, 30);
  ASSERT_EQ(state.exit_code, 0) << state.err;
  const auto j = nlohmann::json::parse(state.out);
  EXPECT_TRUE(j["frame"].is_number_unsigned()) << state.out;
  EXPECT_EQ(j["frame"], 0);
  const auto& device = j["devices"].at(0);
  EXPECT_EQ(device["packet"]["gaze_x"], 0.25);
  EXPECT_TRUE(device["arrival_time_us"].is_number_unsigned()) << state.out;
  EXPECT_TRUE(std::regex_match(device["arrival_time"].get<std::string>(),
                               std::regex(R"(\d{4}-\d\d-\d\dT\d\d:\d\d:\d\d\.\d{6}Z)")))
      << state.out;

  const auto stats = runProgram({binPath("metawall-ctl"), "--wall", wall_path, "stats"}, 30);
  ASSERT_EQ(stats.exit_code, 0) << stats.err;
  EXPECT_EQ(nlohmann::json::parse(stats.out)["packets_accepted"], 1) << stats.out;

  const auto typo = runProgram({binPath("metawall-ctl"), "--wall", wall_path, "stat"}, 30);
  EXPECT_EQ(typo.exit_code, 2);
  EXPECT_NE(typo.err.find("metawall-ctl: unknown subcommand 'stat'; did you mean 'state'?\n"
                          "Run 'metawall-ctl --help' for the options."),
            std::string::npos)
      << typo.err;
  const auto option = runProgram({binPath("metawall-ctl"), "state", "--wal", wall_path}, 30);
  EXPECT_EQ(option.exit_code, 2);
  EXPECT_NE(option.err.find("unknown option '--wal'; did you mean '--wall'?"), std::string::npos)
      << option.err;
  if (!std::filesystem::exists("/etc/metawall/wall.textproto")) {
    const auto nowhere = runProgram({binPath("metawall-ctl"), "state"}, 30);
    EXPECT_EQ(nowhere.exit_code, 2);
    EXPECT_NE(nowhere.err.find("metawall-ctl: where is stated?"), std::string::npos) << nowhere.err;
  }
}

// An eye tracker's bridge (device 9, gaze only), a handheld (device 1) and a head tracker (device
// 20, head only) at one stated: every packet is kept as it came, and metawall-ctl state says who
// drives what under the wall file's roles, with a stale-free fallback: the head pose stays in the
// snapshot, and a head tracker never drives the gaze.
TEST(Stated, CtlShowsWhichDeviceDrivesEachRole) {
  Stated::Setup setup;
  setup.keys = false;
  setup.wall_extra = "roles { gaze: 9 gaze: 1 orientation: 1 head: 20 }\nmax_viewers: 3\n";
  Stated stated(setup);
  ASSERT_TRUE(stated.ready()) << stated.log();
  auto tracker = packet(9, 1, 0.3f, 0.6f);
  tracker.set_carries(v1::CARRIES_GAZE);
  auto head = packet(20, 1, 0.0f);
  head.set_carries(v1::CARRIES_HEAD);
  head.mutable_head()->set_x_m(-0.5f);
  head.mutable_head()->set_z_m(1.8f);
  stated.send(tracker, false);
  stated.send(packet(1, 1, 0.7f), false);
  stated.send(head, false);
  ASSERT_TRUE(stated.waitReceived(3)) << stated.log();
  const std::string wall_path = stated.boundWallPath();
  const auto state = runProgram({binPath("metawall-ctl"), "state", "--wall", wall_path}, 30);
  ASSERT_EQ(state.exit_code, 0) << state.err;
  const auto j = nlohmann::json::parse(state.out);
  EXPECT_EQ(j["drivers"]["gaze"], 9) << state.out;
  EXPECT_EQ(j["drivers"]["orientation"], 1) << state.out;
  EXPECT_EQ(j["drivers"]["head"], 20) << state.out;
  EXPECT_EQ(j["devices"].at(2)["packet"]["head"]["x_m"], -0.5) << state.out;
  EXPECT_EQ(j["devices"].at(2)["packet"]["carries"], 4) << state.out;
  // Several viewers: the gaze role's device first, then every other live gaze device; the head
  // tracker is none.
  EXPECT_EQ(j["viewers"], nlohmann::json::parse("[9, 1]")) << state.out;
  // The same snapshot without the wall's roles: the lowest live device carrying each role.
  const auto plain = runProgram({binPath("metawall-ctl"), "state", "--stated", stated.query()}, 30);
  ASSERT_EQ(plain.exit_code, 0) << plain.err;
  const auto p = nlohmann::json::parse(plain.out);
  EXPECT_EQ(p["drivers"]["gaze"], 1) << plain.out;
  EXPECT_EQ(p["drivers"]["head"], 20) << plain.out;
  EXPECT_EQ(p["viewers"], nlohmann::json::parse("[1]")) << plain.out;
}

// With the wall file's gaze prediction on, a moving gaze is answered with where stated expects
// it (Snapshot.predicted: the device, the gaze carried on, what the eye does), and metawall-ctl
// shows it beside the packet's.
TEST(Stated, WithGazePredictionOnSnapshotsCarryThePredictedGaze) {
  Stated::Setup setup;
  setup.wall_extra = "gaze_prediction { enabled: true lead_ms: 100 }\n";
  Stated stated(setup);
  ASSERT_TRUE(stated.ready()) << stated.log();
  // A pursuit to the right, a packet every 5 ms. stated follows the packets' own clock, so the
  // send times say 5 ms apart whatever the load does to the sleeps between the sends.
  const uint64_t t0 = wallNowUs();
  for (uint64_t k = 0; k < 40; ++k) {
    v1::HandheldPacket pursuit = packet(1, k + 1, static_cast<float>(0.3 + 0.0005 * k));
    pursuit.set_send_time_us(t0 + 5000 * k);
    stated.send(pursuit);
    std::this_thread::sleep_for(5ms);
  }
  ASSERT_TRUE(stated.waitReceived(40)) << stated.log();
  auto client = stated.client();
  auto current = client.current();
  ASSERT_TRUE(current) << current.error().message();
  ASSERT_EQ(current->predicted_size(), 1) << current->DebugString();
  const auto& p = current->predicted(0);
  EXPECT_EQ(p.device_id(), 1u);
  EXPECT_EQ(p.movement(), "pursuit");
  EXPECT_GE(p.ahead_ms(), 100.0);
  EXPECT_GT(p.gaze_x(), current->devices(0).packet().gaze_x());  // ahead of the last packet
  EXPECT_NE(stated.log().find("gaze prediction on: 100 ms past each latch"), std::string::npos)
      << stated.log();
  const auto ctl = runProgram({binPath("metawall-ctl"), "--stated", stated.query(), "state"}, 30);
  ASSERT_EQ(ctl.exit_code, 0) << ctl.err;
  EXPECT_EQ(nlohmann::json::parse(ctl.out)["predicted"][0]["movement"], "pursuit") << ctl.out;
}

// metawall-ctl snapshot N never latches: the renderers' first request for N latches the state
// of their moment, not of the tool's; once N is latched, ctl shows what they got.
TEST(Stated, CtlSnapshotReadsWithoutLatching) {
  Stated stated({});
  ASSERT_TRUE(stated.ready()) << stated.log();
  stated.send(packet(1, 1, 0.25f));
  ASSERT_TRUE(stated.waitReceived(1)) << stated.log();
  const auto ctl = [&](const char* frame) {
    return runProgram({binPath("metawall-ctl"), "--query", stated.query(), "snapshot", frame}, 30);
  };
  for (const char* frame : {"5", "18446744073709551615"}) {
    const auto peek = ctl(frame);
    ASSERT_EQ(peek.exit_code, 0) << peek.err;
    EXPECT_NE(peek.out.find("\"frame\": 0"), std::string::npos) << peek.out;
  }
  stated.send(packet(1, 2, 0.75f));
  auto client = stated.client();
  ASSERT_TRUE(waitFor([&] {
    auto c = client.current();
    return c && c->devices_size() == 1 && c->devices(0).packet().gaze_x() == 0.75f;
  }));
  auto five = client.snapshot(5);  // the renderers' request: the state of now
  ASSERT_TRUE(five) << five.error().message();
  EXPECT_FLOAT_EQ(five->devices(0).packet().gaze_x(), 0.75f);
  auto six = client.snapshot(6);  // 2^64-1 was only peeked at: frame 6 is no laggard
  ASSERT_TRUE(six) << six.error().message();
  const auto latched = ctl("5");
  ASSERT_EQ(latched.exit_code, 0) << latched.err;
  EXPECT_NE(latched.out.find("\"frame\": 5"), std::string::npos) << latched.out;
  EXPECT_NE(latched.out.find("\"gaze_x\": 0.75"), std::string::npos) << latched.out;
  EXPECT_NE(stated.metrics().find("metawall_stated_snapshots_latched_total 2"), std::string::npos)
      << stated.metrics();
}

TEST(Stated, ConcurrentClientsGetTheSameSnapshotForTheSameFrame) {
  Stated stated({});
  ASSERT_TRUE(stated.ready()) << stated.log();
  std::atomic<bool> sending{true};
  std::thread sender([&] {
    uint64_t seq = 0;
    while (sending) {
      ++seq;
      stated.send(packet(1, seq, static_cast<float>(seq % 1000) / 1000.f));
      stated.send(packet(2, seq, static_cast<float>((seq * 7) % 1000) / 1000.f));
      std::this_thread::sleep_for(200us);
    }
  });
  constexpr int kClients = 6;
  constexpr uint64_t kFrames = 40;
  std::vector<std::map<uint64_t, std::string>> seen(kClients);
  std::vector<std::thread> clients;
  std::atomic<int> failures{0};
  for (int c = 0; c < kClients; ++c) {
    clients.emplace_back([&, c] {
      auto client = state::QueryClient::connect(stated.query(), 5000);
      if (!client) {
        ++failures;
        return;
      }
      // Each client walks the frames in its own order, some asking twice.
      std::vector<uint64_t> order;
      for (uint64_t f = 1; f <= kFrames; ++f) order.push_back(f);
      std::shuffle(order.begin(), order.end(), std::mt19937(c));
      for (uint64_t f : order) {
        auto s = client->snapshot(f);
        if (!s) {
          ++failures;
          return;
        }
        seen[c][f] = s->SerializeAsString();
        std::this_thread::sleep_for(100us);
      }
    });
  }
  for (auto& t : clients) t.join();
  sending = false;
  sender.join();
  ASSERT_EQ(failures, 0);
  std::set<std::string> distinct;
  for (uint64_t f = 1; f <= kFrames; ++f) {
    for (int c = 1; c < kClients; ++c) ASSERT_EQ(seen[c][f], seen[0][f]) << "frame " << f;
    v1::Snapshot s;
    ASSERT_TRUE(s.ParseFromString(seen[0][f]));
    EXPECT_EQ(s.frame(), f);
    distinct.insert(seen[0][f]);
  }
  EXPECT_EQ(distinct.size(), kFrames);  // frames differ (at least in frame number)
  // Frames far behind the newest latched one are refused.
  auto client = stated.client();
  EXPECT_FALSE(client.snapshot(500));  // too far ahead of frame 40
  ASSERT_TRUE(client.snapshot(kFrames + state::kLatchAhead));
  auto old = client.snapshot(3);
  ASSERT_FALSE(old);
  EXPECT_NE(old.error().message().find("too old"), std::string::npos) << old.error().message();
}

// The master compositor and the renderers restart while stated runs on: frames are numbered
// from 1 again. After a pause they are served as a new run, with the state of now.
TEST(Stated, FramesNumberedFromOneAgainAfterAPauseAreANewRun) {
  Stated stated(Stated::Setup{});
  ASSERT_TRUE(stated.ready()) << stated.log();
  stated.send(packet(2, 1, 0.3f));
  auto client = stated.client();
  ASSERT_TRUE(waitFor([&] {
    auto c = client.current();
    return c && c->devices_size() == 1;
  }));
  for (uint64_t f = 1; f <= 150; ++f) ASSERT_TRUE(client.snapshot(f)) << f;
  ASSERT_FALSE(client.snapshot(1));  // the wall runs on: a laggard's frame, refused
  stated.send(packet(2, 2, 0.7f));
  std::this_thread::sleep_for(std::chrono::microseconds(state::kNewRunAfterIdleUs + 200'000));
  auto first = client.snapshot(1);
  ASSERT_TRUE(first) << first.error().message();
  EXPECT_EQ(first->frame(), 1u);
  ASSERT_EQ(first->devices_size(), 1);
  EXPECT_FLOAT_EQ(first->devices(0).packet().gaze_x(), 0.7f);
  auto second = client.snapshot(2);
  ASSERT_TRUE(second);
  EXPECT_EQ(second->frame(), 2u);
  EXPECT_NE(stated.metrics().find("metawall_stated_frame_runs_restarted_total 1"),
            std::string::npos)
      << stated.metrics();
  EXPECT_NE(stated.log().find("a new run of frames"), std::string::npos) << stated.log();
}

TEST(Stated, DeviceGoesStaleAfterTimeoutAndKeepsItsState) {
  Stated::Setup setup;
  setup.stale_ms = 300;
  Stated stated(setup);
  ASSERT_TRUE(stated.ready()) << stated.log();
  stated.send(packet(2, 1, 0.4f));
  auto client = stated.client();
  ASSERT_TRUE(waitFor([&] {
    auto s = client.current();
    return s && s->devices_size() == 1 && !s->devices(0).stale();
  }));
  ASSERT_TRUE(waitFor([&] {
    auto s = client.current();
    return s && s->devices_size() == 1 && s->devices(0).stale();
  }));
  auto s = client.current();
  ASSERT_TRUE(s);
  EXPECT_FLOAT_EQ(s->devices(0).packet().gaze_x(), 0.4f);
  EXPECT_EQ(s->primary_device_id(), 2u);
  EXPECT_EQ(stated.stats().devices_stale(), 1u);
  stated.send(packet(2, 2, 0.6f));
  ASSERT_TRUE(waitFor([&] {
    auto c = client.current();
    return c && !c->devices(0).stale() && c->devices(0).packet().gaze_x() == 0.6f;
  }));
}

TEST(Stated, CountsEveryKindOfBadDatagramAndKeepsServing) {
  Stated stated({});
  ASSERT_TRUE(stated.ready()) << stated.log();
  const auto key = keyBytes();
  const std::string good = state::sealPacket(packet(1, 1, 0.5f), key);
  stated.sendRaw(good);
  stated.sendRaw(good);                             // replayed
  stated.sendRaw(good.substr(0, good.size() / 2));  // truncated
  stated.sendRaw(std::string(1500, '\x0a'));        // oversized
  auto v9 = packet(1, 2, 0.5f);
  v9.set_version(9);
  stated.sendRaw(state::sealPacket(v9, key));  // bad_version
  stated.sendRaw(state::sealPacket(packet(1, 3, 0.5f), std::vector<uint8_t>(32, 7)));  // bad_mac
  stated.sendRaw(state::sealPacket(packet(1, 4, 0.5f), {}));                           // unsigned
  stated.sendRaw(state::sealPacket(packet(99, 1, 0.5f), key));  // unknown_device
  stated.sendRaw(std::string("\x0b\x0c", 2));                   // malformed
  constexpr uint64_t kKinds = 9;
  ASSERT_TRUE(stated.waitReceived(kKinds)) << stated.log();
  auto stats = stated.stats();
  EXPECT_EQ(stats.packets_received(), kKinds);
  EXPECT_EQ(stats.packets_accepted(), 1u);
  for (const char* reason : {"replayed", "truncated", "oversized", "bad_version", "bad_mac",
                             "unsigned", "unknown_device", "malformed"}) {
    ASSERT_TRUE(stats.dropped().count(reason)) << reason;
    EXPECT_EQ(stats.dropped().at(reason), 1u) << reason;
  }
  // The same numbers on /metrics.
  const std::string metrics = stated.metrics();
  EXPECT_NE(metrics.find(fmt::format("metawall_stated_packets_received_total {}", kKinds)),
            std::string::npos)
      << metrics;
  EXPECT_NE(metrics.find("metawall_stated_packets_accepted_total 1"), std::string::npos);
  for (const char* reason : {"replayed", "truncated", "oversized", "bad_version", "bad_mac",
                             "unsigned", "unknown_device", "malformed"}) {
    EXPECT_NE(metrics.find(
                  fmt::format("metawall_stated_packets_dropped_total{{reason=\"{}\"}} 1", reason)),
              std::string::npos)
        << reason << "\n"
        << metrics;
  }
  EXPECT_NE(metrics.find("metawall_stated_packets_dropped_total{reason=\"rate_limited\"} 0"),
            std::string::npos);
  EXPECT_NE(metrics.find("metawall_stated_query_latency_seconds_count"), std::string::npos);
  EXPECT_NE(metrics.find("metawall_stated_devices_active 1"), std::string::npos);
  // Random datagrams: each dropped under some reason, none accepted.
  constexpr int kRandom = 300;
  std::mt19937 rng(42);
  for (int i = 0; i < kRandom; ++i) {
    std::string junk(1 + rng() % 200, '\0');
    for (auto& ch : junk) ch = static_cast<char>(rng());
    stated.sendRaw(junk);
  }
  ASSERT_TRUE(stated.waitReceived(kKinds + kRandom)) << stated.log();
  stats = stated.stats();
  EXPECT_EQ(stats.packets_accepted(), 1u);
  uint64_t dropped = 0;
  for (const auto& [reason, n] : stats.dropped()) dropped += n;
  EXPECT_EQ(dropped, kKinds + kRandom - 1);
  // Still serving: a good packet is accepted and shows.
  stated.sendRaw(state::sealPacket(packet(1, 5, 0.125f), key));
  auto client = stated.client();
  ASSERT_TRUE(waitFor([&] {
    auto s = client.current();
    return s && s->devices_size() == 1 && s->devices(0).packet().gaze_x() == 0.125f;
  }));
  EXPECT_TRUE(stated.process().running());
}

TEST(Stated, RateLimitsAFloodingSource) {
  Stated::Setup setup;
  setup.extra_args = {"--rate-limit", "50", "--rate-burst", "20"};
  Stated stated(setup);
  ASSERT_TRUE(stated.ready()) << stated.log();
  for (uint64_t s = 1; s <= 300; ++s) stated.send(packet(1, s, 0.5f));
  ASSERT_TRUE(stated.waitReceived(300)) << stated.log();
  const auto stats = stated.stats();
  EXPECT_GE(stats.dropped().at("rate_limited"), 200u);
  EXPECT_GE(stats.packets_accepted(), 20u);
}

// Queries run before datagrams (high priority), but a client pipelining 50,000 requests must
// not hold UDP ingest back until it is done: datagrams sent once the flood is under way are
// ingested within the first half of what is left of it.
TEST(Stated, AFloodOfPipelinedQueriesDoesNotHoldDatagramsBack) {
  Stated stated({});
  ASSERT_TRUE(stated.ready()) << stated.log();
  const int fd = connectRaw(stated.query());
  ASSERT_GE(fd, 0);
  const auto wall_us = [] {
    return static_cast<uint64_t>(std::chrono::duration_cast<std::chrono::microseconds>(
                                     std::chrono::system_clock::now().time_since_epoch())
                                     .count());
  };

  constexpr int kRequests = 50'000;
  v1::QueryRequest request;
  request.set_current(true);
  const std::string body = request.SerializeAsString();
  std::string flood;
  for (int i = 0; i < kRequests; ++i) {
    const auto n = static_cast<uint32_t>(body.size());
    flood += {static_cast<char>(n), static_cast<char>(n >> 8), static_cast<char>(n >> 16),
              static_cast<char>(n >> 24)};
    flood += body;
  }
  std::vector<std::string> datagrams;  // sealed beforehand: sent in a burst
  for (uint64_t seq = 1; seq <= 50; ++seq) {
    datagrams.push_back(state::sealPacket(packet(1, seq, 0.25f), keyBytes()));
  }
  // The reader counts responses and notes when the last one came back.
  std::atomic<int> answered{0};
  std::atomic<uint64_t> last_answer_us{0};
  std::thread reader([&] {
    std::string in;
    char buf[65536];
    while (answered < kRequests) {
      const ssize_t n = ::recv(fd, buf, sizeof(buf), 0);
      if (n <= 0) return;
      in.append(buf, static_cast<size_t>(n));
      size_t at = 0;
      while (in.size() - at >= 4) {
        const auto* h = reinterpret_cast<const unsigned char*>(in.data() + at);
        const size_t len = h[0] | h[1] << 8 | h[2] << 16 | static_cast<size_t>(h[3]) << 24;
        if (in.size() - at < 4 + len) break;
        at += 4 + len;
        ++answered;
      }
      in.erase(0, at);
    }
    last_answer_us = wall_us();
  });
  std::thread writer([&] {
    size_t sent = 0;
    while (sent < flood.size()) {
      const ssize_t n = ::send(fd, flood.data() + sent, flood.size() - sent, 0);
      if (n <= 0) return;
      sent += static_cast<size_t>(n);
    }
  });
  const auto give_up = std::chrono::steady_clock::now() + 10s;
  while (answered < 200 && std::chrono::steady_clock::now() < give_up) std::this_thread::yield();
  for (const std::string& d : datagrams) stated.sendRaw(d);
  const uint64_t sent_us = wall_us();
  const int answered_when_sent = answered;
  writer.join();
  reader.join();
  ::close(fd);
  ASSERT_EQ(answered, kRequests);
  ASSERT_LT(answered_when_sent, kRequests / 2) << "the flood was over too soon to tell";

  auto s = stated.client().current();
  ASSERT_TRUE(s);
  ASSERT_EQ(s->devices_size(), 1);
  EXPECT_EQ(s->devices(0).packet().sequence(), 50u);
  const uint64_t ingested_us = s->devices(0).arrival_time_us();
  EXPECT_LT(ingested_us - std::min(ingested_us, sent_us), (last_answer_us - sent_us) / 2)
      << "the datagrams waited for the flood: sent " << sent_us << " (" << answered_when_sent
      << " answered), ingested " << ingested_us << ", flood over " << last_answer_us;
  EXPECT_EQ(stated.stats().packets_accepted(), 50u);
  const std::string metrics = stated.metrics();
  const std::string name = "\nmetawall_stated_query_pauses_total ";
  const auto at = metrics.find(name);
  ASSERT_NE(at, std::string::npos) << metrics;
  EXPECT_GT(std::stod(metrics.substr(at + name.size())), 0.0);
}

TEST(Stated, RestartedHandheldIsAcceptedAgain) {
  Stated stated({});
  ASSERT_TRUE(stated.ready()) << stated.log();
  const auto old_packet = packet(1, 200, 0.3f, 0.5f, /*boot=*/111);  // recorded before the restart
  for (uint64_t s = 1; s <= 5; ++s) stated.send(packet(1, 100 + s, 0.1f, 0.5f, /*boot=*/111));
  std::this_thread::sleep_for(2ms);
  stated.send(packet(1, 1, 0.9f, 0.5f, /*boot=*/222));  // restarted: sequence starts over
  stated.send(old_packet);                              // the old boot's replay
  ASSERT_TRUE(stated.waitReceived(7)) << stated.log();
  auto s = stated.client().current();
  ASSERT_TRUE(s);
  EXPECT_FLOAT_EQ(s->devices(0).packet().gaze_x(), 0.9f);
  EXPECT_EQ(s->devices(0).packet().boot_id(), 222u);
  EXPECT_EQ(stated.stats().packets_accepted(), 6u);
  EXPECT_EQ(stated.dropped("old_boot"), 1u);
}

// On a wall with device keys: a signed packet recorded from the live handheld and replayed after
// it has rebooted 9 times is refused as an old boot, and the live handheld goes on being
// accepted; a packet stamped far from stated's clock is refused as clock_skew.
TEST(Stated, ASignedPacketReplayedAfterNineRebootsIsRefused) {
  Stated stated({});
  ASSERT_TRUE(stated.ready()) << stated.log();
  const std::string recorded = state::sealPacket(packet(1, 5, 0.1f, 0.5f, /*boot=*/1), keyBytes());
  stated.sendRaw(recorded);
  uint64_t received = 1;
  for (uint64_t boot = 2; boot <= 10; ++boot) {
    std::this_thread::sleep_for(2ms);
    for (uint64_t seq = 1; seq <= 3; ++seq, ++received) {
      stated.send(packet(1, seq, 0.5f, 0.5f, boot));
    }
  }
  ASSERT_TRUE(stated.waitReceived(received)) << stated.log();
  EXPECT_EQ(stated.stats().packets_accepted(), received);
  stated.sendRaw(recorded);  // the replay
  ++received;
  auto stale = packet(1, 4, 0.2f, 0.5f, /*boot=*/10);
  stale.set_send_time_us(wallNowUs() - 120'000'000);  // two minutes behind stated's clock
  stated.send(stale);
  ++received;
  ASSERT_TRUE(stated.waitReceived(received)) << stated.log();
  EXPECT_EQ(stated.dropped("old_boot"), 1u);
  EXPECT_EQ(stated.dropped("clock_skew"), 1u);
  // The live handheld (boot 10) is accepted as before.
  stated.send(packet(1, 5, 0.875f, 0.5f, /*boot=*/10));
  auto client = stated.client();
  ASSERT_TRUE(waitFor([&] {
    auto c = client.current();
    return c && c->devices_size() == 1 && c->devices(0).packet().gaze_x() == 0.875f;
  })) << stated.log();
  EXPECT_EQ(client.current()->devices(0).packet().boot_id(), 10u);
  EXPECT_EQ(stated.dropped("replayed"), 0u);
  const std::string metrics = stated.metrics();
  EXPECT_NE(metrics.find("metawall_stated_packets_dropped_total{reason=\"old_boot\"} 1"),
            std::string::npos)
      << metrics;
  EXPECT_NE(metrics.find("metawall_stated_packets_dropped_total{reason=\"clock_skew\"} 1"),
            std::string::npos)
      << metrics;
}

TEST(Stated, FrameLockedPacketsApplyAtTheirFrames) {
  Stated::Setup setup;
  setup.keys = false;
  Stated stated(setup);
  ASSERT_TRUE(stated.ready()) << stated.log();
  for (uint64_t f = 1; f <= 10; ++f) {
    stated.send(packet(3, f, 0.1f * static_cast<float>(f), 0.5f, 7, /*frame=*/f), false);
  }
  ASSERT_TRUE(stated.waitReceived(10)) << stated.log();
  auto client = stated.client();
  auto s4 = client.snapshot(4);
  ASSERT_TRUE(s4) << s4.error().message();
  ASSERT_EQ(s4->devices_size(), 1);
  EXPECT_FLOAT_EQ(s4->devices(0).packet().gaze_x(), 0.4f);
  EXPECT_EQ(s4->devices(0).packet().frame(), 4u);
  EXPECT_FLOAT_EQ(client.snapshot(5)->devices(0).packet().gaze_x(), 0.5f);
  EXPECT_FLOAT_EQ(client.snapshot(20)->devices(0).packet().gaze_x(), 1.0f);
  EXPECT_FLOAT_EQ(client.snapshot(4)->devices(0).packet().gaze_x(), 0.4f);  // still latched
}

// What a frame's snapshot says of its devices, without the times of one process (latched and
// arrival times differ between two stated processes).
std::string devicesOf(const v1::Snapshot& snapshot) {
  std::string out =
      fmt::format("frame {} primary {}:", snapshot.frame(), snapshot.primary_device_id());
  for (const auto& d : snapshot.devices()) {
    v1::HandheldPacket p = d.packet();
    p.clear_send_time_us();  // stamped when each run sent its script
    out += fmt::format(" [{} {} {}]", d.device_id(), p.ShortDebugString(), d.stale());
  }
  return out;
}

// An outsider's query for snapshot 2^64-1 (and one just past the window ahead) in the middle of
// a frame-locked run is refused and counted, and every frame's snapshot after it is the one a
// clean run of the same script gets, even with a latch at the window's edge and a peek between.
TEST(Stated, ASnapshotFarAheadIsRefusedAndTheFrameLockedRunStaysAsAClean) {
  constexpr uint64_t kFrames = 120;
  const auto run = [&](bool attacked, std::string* log) {
    std::vector<std::string> seen;
    Stated::Setup setup;
    setup.stale_ms = 60'000;  // the device stays fresh for the whole run, however slow
    Stated stated(setup);
    if (!stated.ready()) {
      *log = stated.log();
      return seen;
    }
    // The script: one row per frame, every third frame a row of its own (the others hold the
    // previous row), all sent before the run, as metawall-launch --gaze does.
    uint64_t sent = 0;
    for (uint64_t f = 1; f <= kFrames; f += (f % 3 == 0 ? 1 : 2)) {
      stated.send(packet(1, f, static_cast<float>(f) / kFrames, 0.5f, /*boot=*/77, /*frame=*/f));
      ++sent;
    }
    if (!stated.waitReceived(sent)) {
      *log = stated.log();
      return seen;
    }
    auto client = stated.client();
    for (uint64_t f = 1; f <= kFrames; ++f) {
      if (attacked && f == 30) {
        auto far = stated.client().snapshot(UINT64_MAX);
        EXPECT_FALSE(far);
        if (!far) {
          EXPECT_NE(far.error().message().find("largest frame"), std::string::npos);
        }
        auto ahead = stated.client().snapshot(f - 1 + state::kLatchAhead + 1);
        EXPECT_FALSE(ahead);
        if (!ahead) {
          EXPECT_NE(ahead.error().message().find("too far ahead"), std::string::npos);
        }
        const auto ctl =
            runProgram({binPath("metawall-ctl"), "--query", stated.query(), "snapshot", "90"}, 30);
        EXPECT_EQ(ctl.exit_code, 0) << ctl.err;
        // At the edge of the window: latched, yet the frames between keep their rows.
        auto edge = stated.client().snapshot(f - 1 + state::kLatchAhead);
        EXPECT_TRUE(edge) << edge.error().message();
      }
      auto snapshot = client.snapshot(f);
      if (!snapshot) {
        ADD_FAILURE() << "frame " << f << ": " << snapshot.error().message();
        break;
      }
      seen.push_back(devicesOf(*snapshot));
    }
    if (attacked) {
      const std::string metrics = stated.metrics();
      EXPECT_NE(metrics.find("metawall_stated_snapshots_refused_total{reason=\"too_far_ahead\"} 2"),
                std::string::npos)
          << metrics;
      EXPECT_NE(metrics.find(fmt::format("metawall_stated_snapshots_latched_total {}", kFrames)),
                std::string::npos)
          << metrics;
      EXPECT_NE(stated.log().find("too far ahead"), std::string::npos) << stated.log();
    }
    *log = stated.log();
    return seen;
  };
  std::string clean_log, attacked_log;
  const std::vector<std::string> clean = run(false, &clean_log);
  ASSERT_EQ(clean.size(), kFrames) << clean_log;
  const std::vector<std::string> attacked = run(true, &attacked_log);
  ASSERT_EQ(attacked.size(), kFrames) << attacked_log;
  size_t differ = 0;
  for (uint64_t f = 0; f < kFrames; ++f) differ += clean[f] != attacked[f];
  EXPECT_EQ(differ, 0u) << "frames that differ from the clean run's";
  EXPECT_NE(clean[kFrames - 1], clean[0]);  // the script moves
}

// Where stated has the wall's stream key, a query stream must shake hands first.
class KeyedStated {
 public:
  explicit KeyedStated(std::vector<std::string> more_args = {}) {
    key_path_ = dir_.file("stream.key");
    auto key = auth::writeNewStreamKey(key_path_);
    EXPECT_TRUE(key) << key.error().message();
    if (key) key_.emplace(std::move(*key));
    Stated::Setup setup;
    setup.extra_args = {"--stream-key", key_path_};
    setup.extra_args.insert(setup.extra_args.end(), more_args.begin(), more_args.end());
    stated_ = std::make_unique<Stated>(setup);
    auto wall = wall::loadWallFile(stated_->wallPath());
    EXPECT_TRUE(wall) << wall.error().message();
    if (wall) fingerprint_ = wall::wallFingerprint(*wall);
  }

  Stated& stated() { return *stated_; }
  const std::string& keyPath() const { return key_path_; }
  const auth::StreamKey& key() const { return *key_; }
  state::QueryAuth as(auth::Party party, const auth::StreamKey* key = nullptr) const {
    return state::QueryAuth{key != nullptr ? key : &*key_, party, fingerprint_};
  }
  uint64_t fingerprint() const { return fingerprint_; }

 private:
  TempDir dir_;
  std::string key_path_;
  std::optional<auth::StreamKey> key_;
  std::unique_ptr<Stated> stated_;
  uint64_t fingerprint_ = 0;
};

constexpr auth::Party kTool{v1::Hello::TOOL, 0};

// One request and its answer on a raw query stream (net::BlockingFramedClient), as a client that
// writes its own messages would.
v1::QueryResponse call(net::BlockingFramedClient& client, const v1::QueryRequest& request) {
  v1::QueryResponse response;
  auto s = client.call(request, response, 5000ms);
  EXPECT_TRUE(s) << s.error().message();
  return response;
}

// Before its handshake a query stream may send only handshake-sized messages: one that announces
// a large request is closed at its length prefix, not after stated buffered the body.
TEST(Stated, AnUnauthenticatedQueryAnnouncingALargeRequestIsClosedAtItsPrefix) {
  KeyedStated keyed;
  Stated& stated = keyed.stated();
  ASSERT_TRUE(stated.ready()) << stated.log();
  const int fd = connectRaw(stated.query());
  ASSERT_GE(fd, 0);
  const uint32_t announced = 8u << 20;
  std::string prefix(4, '\0');
  for (int i = 0; i < 4; ++i) prefix[i] = static_cast<char>(announced >> (8 * i) & 0xff);
  const std::string bytes = prefix + std::string(1000, 'x');
  ASSERT_EQ(::write(fd, bytes.data(), bytes.size()), static_cast<ssize_t>(bytes.size()));
  // Closed within 2 s (well before the 5 s handshake timeout), the 8 MiB never sent.
  pollfd p{fd, POLLIN, 0};
  char buf[256];
  bool closed = false;
  const auto end = std::chrono::steady_clock::now() + 2s;
  while (!closed && std::chrono::steady_clock::now() < end && ::poll(&p, 1, 100) >= 0) {
    if ((p.revents & (POLLIN | POLLHUP | POLLERR)) != 0) closed = ::read(fd, buf, sizeof(buf)) <= 0;
  }
  ::close(fd);
  EXPECT_TRUE(closed) << stated.log();
}

TEST(Stated, QueriesWithoutTheStreamKeyAreRefusedAndCounted) {
  KeyedStated keyed;
  Stated& stated = keyed.stated();
  ASSERT_TRUE(stated.ready()) << stated.log();
  stated.send(packet(1, 1, 0.25f));
  // No handshake: the first query is answered with an error, then the stream is closed.
  auto bare = state::QueryClient::connect(stated.query(), 5000);
  ASSERT_TRUE(bare) << bare.error().message();
  auto refused = bare->current();
  ASSERT_FALSE(refused);
  EXPECT_NE(refused.error().message().find(state::kAuthenticateFirst), std::string::npos)
      << refused.error().message();
  EXPECT_FALSE(bare->current());  // closed
  const auto ctl = runProgram({binPath("metawall-ctl"), "--query", stated.query(), "state"}, 30);
  EXPECT_EQ(ctl.exit_code, 1);
  EXPECT_NE(ctl.err.find("authenticate first"), std::string::npos) << ctl.err;
  // With the key: served, as a tool and as one of the wall's renderers.
  for (const auth::Party party : {kTool, auth::Party{v1::Hello::RENDERER, 1}}) {
    auto client = state::QueryClient::connect(stated.query(), 5000, keyed.as(party));
    ASSERT_TRUE(client) << client.error().message();
    ASSERT_TRUE(waitFor([&] {
      auto c = client->current();
      return c && c->devices_size() == 1;
    })) << auth::partyName(party);
  }
  const auto ok = runProgram({binPath("metawall-ctl"), "--query", stated.query(), "--stream-key",
                              keyed.keyPath(), "--wall", stated.wallPath(), "state"},
                             30);
  EXPECT_EQ(ok.exit_code, 0) << ok.err;
  EXPECT_NE(ok.out.find("\"gaze_x\": 0.25"), std::string::npos) << ok.out;
  const auto no_wall = runProgram({binPath("metawall-ctl"), "--query", stated.query(),
                                   "--stream-key", keyed.keyPath(), "state"},
                                  30);
  EXPECT_EQ(no_wall.exit_code, 2);
  EXPECT_NE(no_wall.err.find("--wall"), std::string::npos) << no_wall.err;
  // A party stated does not accept: a compositor, or a renderer the wall does not have.
  for (const auth::Party party :
       {auth::Party{v1::Hello::COMPOSITOR, 0}, auth::Party{v1::Hello::RENDERER, 99}}) {
    auto client = state::QueryClient::connect(stated.query(), 5000, keyed.as(party));
    ASSERT_FALSE(client);
    EXPECT_NE(client.error().message().find("may not query stated"), std::string::npos)
        << client.error().message();
  }
  const std::string metrics = stated.metrics();
  EXPECT_NE(metrics.find("metawall_auth_failures_total{reason=\"unauthenticated\"} 2"),
            std::string::npos)
      << metrics;
  EXPECT_NE(metrics.find("metawall_auth_failures_total{reason=\"role\"} 2"), std::string::npos)
      << metrics;
  EXPECT_NE(stated.log().find("refused (unauthenticated)"), std::string::npos) << stated.log();
  EXPECT_TRUE(stated.process().running());
}

TEST(Stated, AWrongKeyAndAReplayedHandshakeAreRefused) {
  KeyedStated keyed;
  Stated& stated = keyed.stated();
  ASSERT_TRUE(stated.ready()) << stated.log();
  // A client of another key: stated's challenge fails the client's own check.
  TempDir dir;
  auto other = auth::writeNewStreamKey(dir.file("other.key"));
  ASSERT_TRUE(other) << other.error().message();
  auto wrong = state::QueryClient::connect(stated.query(), 5000, keyed.as(kTool, &*other));
  ASSERT_FALSE(wrong);
  EXPECT_NE(wrong.error().message().find("does not hold the wall's stream key"), std::string::npos)
      << wrong.error().message();
  const auto ctl = runProgram({binPath("metawall-ctl"), "--query", stated.query(), "--stream-key",
                               dir.file("other.key"), "--wall", stated.wallPath(), "stats"},
                              30);
  EXPECT_EQ(ctl.exit_code, 1);
  EXPECT_NE(ctl.err.find("authentication failed"), std::string::npos) << ctl.err;

  // A client that answers anyway, with a proof of another key: refused by stated.
  auto raw = net::BlockingFramedClient::connect(stated.query(), 5000ms);
  ASSERT_TRUE(raw) << raw.error().message();
  auth::ClientHandshake guess(*other, kTool, keyed.fingerprint(), {v1::Hello::STATED, 0});
  v1::QueryRequest hello;
  *hello.mutable_hello() = guess.hello(0).hello();
  ASSERT_TRUE(call(*raw, hello).has_challenge());
  v1::QueryRequest bad_proof;
  bad_proof.mutable_proof()->set_mac(std::string(auth::kMacBytes, '\x5a'));
  const auto refused = call(*raw, bad_proof);
  EXPECT_NE(refused.error().find("authentication failed"), std::string::npos) << refused.error();

  // A recorded handshake of an accepted stream, replayed on a new stream: refused.
  auto first = net::BlockingFramedClient::connect(stated.query(), 5000ms);
  ASSERT_TRUE(first) << first.error().message();
  auth::ClientHandshake honest(keyed.key(), kTool, keyed.fingerprint(), {v1::Hello::STATED, 0});
  v1::QueryRequest recorded_hello;
  *recorded_hello.mutable_hello() = honest.hello(0).hello();
  const auto challenge = call(*first, recorded_hello);
  ASSERT_TRUE(challenge.has_challenge()) << challenge.error();
  v1::QueryRequest recorded_proof;
  ASSERT_FALSE(honest.onChallenge(challenge.challenge(), *recorded_proof.mutable_proof()));
  ASSERT_TRUE(call(*first, recorded_proof).authenticated());
  v1::QueryRequest stats;
  stats.set_stats(true);
  EXPECT_TRUE(call(*first, stats).has_stats());
  auto replay = net::BlockingFramedClient::connect(stated.query(), 5000ms);
  ASSERT_TRUE(replay) << replay.error().message();
  ASSERT_TRUE(call(*replay, recorded_hello).has_challenge());  // a fresh nonce of stated's
  const auto replayed = call(*replay, recorded_proof);
  EXPECT_FALSE(replayed.authenticated());
  EXPECT_NE(replayed.error().find("authentication failed"), std::string::npos) << replayed.error();
  v1::QueryResponse none;
  EXPECT_FALSE(replay->call(stats, none, 2000ms));  // stated closed the stream

  const std::string metrics = stated.metrics();
  EXPECT_NE(metrics.find("metawall_auth_failures_total{reason=\"bad_proof\"} 2"), std::string::npos)
      << metrics;
  EXPECT_TRUE(stated.process().running());
  // The authenticated stream is unaffected by the others' refusals.
  EXPECT_TRUE(call(*first, stats).has_stats());
}

// docs/SECURITY.md: nothing before the proof, and a stream that has not proved the key within
// 5 s is closed, so idle strangers hold no connections.
TEST(Stated, AStreamThatNeverShakesHandsIsClosedAfterFiveSeconds) {
  KeyedStated keyed;
  Stated& stated = keyed.stated();
  ASSERT_TRUE(stated.ready()) << stated.log();
  auto idle = net::BlockingFramedClient::connect(stated.query(), 5000ms);
  ASSERT_TRUE(idle) << idle.error().message();
  auto proven = state::QueryClient::connect(stated.query(), 5000, keyed.as(kTool));
  ASSERT_TRUE(proven) << proven.error().message();
  const auto start = std::chrono::steady_clock::now();
  v1::QueryResponse response;
  const auto s = idle->receive(response, 9000ms);
  const auto waited = std::chrono::steady_clock::now() - start;
  ASSERT_FALSE(s);
  EXPECT_EQ(s.error().message().find("within"), std::string::npos) << s.error().message();
  EXPECT_GT(waited, 3s);
  EXPECT_LT(waited, 8s);
  EXPECT_TRUE(proven->stats());  // the proven stream stays
  EXPECT_NE(stated.metrics().find("metawall_auth_failures_total{reason=\"timeout\"} 1"),
            std::string::npos)
      << stated.metrics();
}

TEST(Stated, OpenQueriesAndAStatedWithoutAKey) {
  {
    KeyedStated keyed({"--open-queries"});
    Stated& stated = keyed.stated();
    ASSERT_TRUE(stated.ready()) << stated.log();
    EXPECT_TRUE(stated.client().stats());  // no handshake needed
    auto client = state::QueryClient::connect(stated.query(), 5000, keyed.as(kTool));
    ASSERT_TRUE(client) << client.error().message();  // and one made is answered
    EXPECT_TRUE(client->stats());
    EXPECT_NE(stated.log().find("--open-queries"), std::string::npos) << stated.log();
  }
  Stated plain({});
  ASSERT_TRUE(plain.ready()) << plain.log();
  EXPECT_NE(plain.log().find("no stream key"), std::string::npos) << plain.log();
  TempDir dir;
  auto key = auth::writeNewStreamKey(dir.file("stream.key"));
  ASSERT_TRUE(key);
  auto wall = wall::loadWallFile(plain.wallPath());
  ASSERT_TRUE(wall);
  auto client = state::QueryClient::connect(
      plain.query(), 5000, state::QueryAuth{&*key, kTool, wall::wallFingerprint(*wall)});
  ASSERT_FALSE(client);
  EXPECT_NE(client.error().message().find(state::kNoStreamKey), std::string::npos)
      << client.error().message();
  EXPECT_NE(plain.metrics().find("metawall_auth_failures_total{reason=\"no_key\"} 1"),
            std::string::npos);
}

TEST(Stated, CtlWritesAStreamKeyAndKeepsAnExistingOne) {
  TempDir dir;
  const std::string path = dir.file("wall.key");
  const auto first = runProgram({binPath("metawall-ctl"), "stream-key", path}, 30);
  ASSERT_EQ(first.exit_code, 0) << first.err;
  auto key = auth::loadStreamKey(path);  // 64 hex digits, mode 0600
  ASSERT_TRUE(key) << key.error().message();
  std::ifstream in(path);
  std::string text;
  std::getline(in, text);
  const auto again = runProgram({binPath("metawall-ctl"), "stream-key", path}, 30);
  EXPECT_EQ(again.exit_code, 1);
  EXPECT_NE(again.err.find("--force"), std::string::npos) << again.err;
  std::ifstream kept(path);
  std::string kept_text;
  std::getline(kept, kept_text);
  EXPECT_EQ(kept_text, text);
  const auto forced = runProgram({binPath("metawall-ctl"), "stream-key", path, "--force"}, 30);
  EXPECT_EQ(forced.exit_code, 0) << forced.err;
  std::ifstream replaced(path);
  std::string replaced_text;
  std::getline(replaced, replaced_text);
  EXPECT_EQ(replaced_text.size(), 64u);
  EXPECT_NE(replaced_text, text);
  // A stated of that key accepts ctl with it.
  Stated::Setup setup;
  setup.extra_args = {"--stream-key", path};
  Stated stated(setup);
  ASSERT_TRUE(stated.ready()) << stated.log();
  const auto stats = runProgram({binPath("metawall-ctl"), "--query", stated.query(), "--stream-key",
                                 path, "--wall", stated.wallPath(), "stats"},
                                30);
  EXPECT_EQ(stats.exit_code, 0) << stats.err;
  const auto help = runProgram({binPath("metawall-ctl"), "--help"}, 30);
  EXPECT_NE(help.out.find("without"), std::string::npos) << help.out;
  const auto stated_help = runProgram({binPath("metawall-stated"), "--help"}, 30);
  EXPECT_NE(stated_help.out.find("on by default where the wall has a key"), std::string::npos)
      << stated_help.out;
}

TEST(Stated, ServesUnixAndTcpQueriesAndExitsCleanlyOnSigterm) {
  Stated::Setup setup;
  setup.unix_query = true;
  Stated stated(setup);
  ASSERT_TRUE(stated.ready()) << stated.log();
  ASSERT_EQ(stated.queries().size(), 2u);
  EXPECT_EQ(stated.queries()[1].rfind("unix:", 0), 0u);
  stated.send(packet(1, 1, 0.5f));
  for (const auto& address : stated.queries()) {
    ASSERT_TRUE(waitFor([&] {
      auto c = state::QueryClient::connect(address, 2000);
      if (!c) return false;
      auto s = c->current();
      return s && s->devices_size() == 1;
    })) << address;
  }
  EXPECT_EQ(stated.process().stop(SIGTERM, 10s), std::optional<int>(0)) << stated.log();
}

TEST(Stated, WallWithUsbPointersStartsAndServesWithoutSuchDevices) {
  Stated::Setup setup;
  // A VID:PID no test machine has: the pointer service starts (or, without USB, says why not)
  // and handheld ingest goes on either way.
  setup.wall_extra =
      "usb_pointers { vendor_id: 0xfffe product_id: 0xfffd kind: RELATIVE_MOUSE device_id: 40 "
      "}\n";
  Stated stated(setup);
  ASSERT_TRUE(stated.ready()) << stated.log();
  stated.send(packet(1, 1, 0.5f));
  auto client = stated.client();
  ASSERT_TRUE(waitFor([&] {
    auto s = client.current();
    return s && s->devices_size() == 1 && s->devices(0).device_id() == 1u;
  })) << stated.log();
  EXPECT_NE(stated.metrics().find("metawall_stated_usb_reports_total 0"), std::string::npos);
}

TEST(Stated, NotifiesSystemdReadyStatusAndWatchdog) {
  TempDir dir;
  const std::string path = dir.file("notify.sock");
  const int fd = ::socket(AF_UNIX, SOCK_DGRAM | SOCK_CLOEXEC, 0);
  sockaddr_un addr{};
  addr.sun_family = AF_UNIX;
  std::snprintf(addr.sun_path, sizeof(addr.sun_path), "%s", path.c_str());
  ASSERT_EQ(::bind(fd, reinterpret_cast<sockaddr*>(&addr), sizeof(addr)), 0);
  Stated::Setup setup;
  setup.env = {"NOTIFY_SOCKET=" + path, "WATCHDOG_USEC=200000"};
  Stated stated(setup);
  ASSERT_TRUE(stated.ready()) << stated.log();
  std::string all;
  const auto end = std::chrono::steady_clock::now() + 10s;
  while (std::chrono::steady_clock::now() < end &&
         (all.find("READY=1") == std::string::npos || all.find("STATUS=") == std::string::npos ||
          all.find("WATCHDOG=1") == std::string::npos)) {
    pollfd p{fd, POLLIN, 0};
    if (::poll(&p, 1, 100) <= 0) continue;
    char buf[512];
    const ssize_t n = ::recv(fd, buf, sizeof(buf), 0);
    if (n > 0) all.append(buf, static_cast<size_t>(n)).push_back('\n');
  }
  ::close(fd);
  EXPECT_NE(all.find("READY=1"), std::string::npos) << all;
  EXPECT_NE(all.find("STATUS=0 devices active"), std::string::npos) << all;
  EXPECT_NE(all.find("WATCHDOG=1"), std::string::npos) << all;
}

TEST(Stated, BadCommandLinesAndKeysFilesSayWhatIsWrong) {
  TempDir dir;
  std::string wall = testWallText(TestWallSpec{});
  wall += "stated { udp: \"127.0.0.1:0\" query: \"tcp:127.0.0.1:0\" }\n";
  const auto wall_path = writeFile(dir.file("wall.textproto"), wall);
  const auto bad_keys = writeFile(dir.file("keys.txt"), "# ok\n1 " + kKeyHex + "\n2 nothex\n");
  auto r = runProgram({binPath("metawall-stated"), "--wall", wall_path, "--keys", bad_keys}, 30);
  EXPECT_EQ(r.exit_code, 3);
  EXPECT_NE(r.err.find("keys.txt:3: key of device 2"), std::string::npos) << r.err;
  r = runProgram({binPath("metawall-stated"), "--wall", wall_path, "--keys", dir.file("none")}, 30);
  EXPECT_EQ(r.exit_code, 3);
  EXPECT_NE(r.err.find("none: cannot open keys file"), std::string::npos) << r.err;
  r = runProgram({binPath("metawall-stated")}, 30);
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_NE(r.err.find("--wall"), std::string::npos) << r.err;
  r = runProgram({binPath("metawall-stated"), "--wall", wall_path, "--stale-ms", "0"}, 30);
  EXPECT_EQ(r.exit_code, 2);
  r = runProgram({binPath("metawall-stated"), "--wall", wall_path, "--udp", "nonsense"}, 30);
  EXPECT_EQ(r.exit_code, 3);
  EXPECT_NE(r.err.find("nonsense"), std::string::npos) << r.err;
  r = runProgram({binPath("metawall-stated"), "--version"}, 30);
  EXPECT_EQ(r.exit_code, 0);
  r = runProgram({binPath("metawall-ctl"), "--query", "tcp:127.0.0.1:1", "state"}, 30);
  EXPECT_EQ(r.exit_code, 1);
  EXPECT_NE(r.err.find("127.0.0.1:1"), std::string::npos) << r.err;
  r = runProgram({binPath("metawall-ctl"), "--query", "tcp:127.0.0.1:1", "frobnicate"}, 30);
  EXPECT_EQ(r.exit_code, 2);
}

// What hostile or broken clients can make stated hold is bounded (docs/SECURITY.md). Each test
// below runs the real stated and a hostile client for a few seconds, holds stated's VmRSS to a
// budget meanwhile, and checks that a well-behaved query is still answered promptly.

// A handheld packet padded with axes to about 1 KB, near the datagram limit.
v1::HandheldPacket padded(uint32_t device, uint64_t sequence, uint64_t frame = 0) {
  v1::HandheldPacket p = packet(device, sequence, 0.5f, 0.5f, /*boot=*/1234, frame);
  while (p.ByteSizeLong() < 980) {
    auto* axis = p.add_axes();
    axis->set_x(0.25f);
    axis->set_y(0.75f);
  }
  return p;
}

void Stated::sendPaddedDevices(uint32_t count, uint64_t sequence) {
  for (uint32_t d = 1; d <= count; ++d) {
    send(padded(d, sequence), false);
    if (d % 500 == 0) std::this_thread::sleep_for(2ms);
  }
}

// A message as it goes on a framed stream: its 4-byte little-endian length, then its bytes.
std::string framed(const google::protobuf::MessageLite& message) {
  const std::string body = message.SerializeAsString();
  std::string out(4, '\0');
  for (int i = 0; i < 4; ++i) out[i] = static_cast<char>((body.size() >> (8 * i)) & 0xff);
  return out + body;
}

// Whether stated closed `fd` within `timeout` (end of stream or a reset on read).
bool closedByPeer(int fd, std::chrono::milliseconds timeout) {
  const auto end = std::chrono::steady_clock::now() + timeout;
  char buf[65536];
  while (std::chrono::steady_clock::now() < end) {
    pollfd p{fd, POLLIN, 0};
    if (::poll(&p, 1, 50) <= 0) continue;
    const ssize_t n = ::recv(fd, buf, sizeof(buf), 0);
    if (n <= 0) return true;
  }
  return false;
}

// A fresh client's stats query: how long it took, or nullopt when it failed.
std::optional<std::chrono::milliseconds> timedStats(const std::string& query) {
  const auto start = std::chrono::steady_clock::now();
  auto client = state::QueryClient::connect(query, 5000);
  if (!client || !client->stats()) return std::nullopt;
  return std::chrono::duration_cast<std::chrono::milliseconds>(std::chrono::steady_clock::now() -
                                                               start);
}

// Made-up devices (a wall without keys) flooding padded frame-locked packets for frames near
// 10^15, which no wall reaches: stated keeps at most --max-devices devices and --max-pending
// packets, so its memory stays within that many datagrams while queries are answered. Once a
// frame is latched the far frames are forgotten and refused; once the flood's devices are
// stale, new devices evict them.
TEST(Stated, AFloodOfDevicesWithPaddedPacketsFarAheadStaysWithinItsBound) {
  Stated::Setup setup;
  setup.keys = false;
  setup.stale_ms = 500;
  setup.extra_args = {"--rate-limit", "0", "--max-devices", "1000", "--max-pending", "8192"};
  Stated stated(setup);
  ASSERT_TRUE(stated.ready()) << stated.log();
  const long baseline_kb = stated.rssKb();
  ASSERT_GT(baseline_kb, 0);
  constexpr uint32_t kDevices = 1200;  // 200 more than the table takes
  constexpr uint64_t kFar = 1'000'000'000'000'000;
  std::atomic<bool> flooding{true};
  std::thread sender([&] {
    v1::HandheldPacket p = padded(1, 1, kFar);  // padded once, renumbered for each datagram
    std::string sealed;
    for (uint64_t round = 1; flooding; ++round) {
      for (uint32_t d = 1; d <= kDevices && flooding; ++d) {
        p.set_device_id(d);
        p.set_sequence(round);
        p.set_frame(kFar + round);
        state::sealPacket(p, nullptr, sealed);
        stated.sendRaw(sealed);
      }
    }
  });
  PeakRss peak(stated.pid());
  uint64_t accepted = 0;
  std::chrono::milliseconds slowest{0};
  const auto end = std::chrono::steady_clock::now() + 10s;
  // 200 MB of bodies, more than twenty times what the bound lets stated keep.
  while (std::chrono::steady_clock::now() < end && accepted < 200'000) {
    std::this_thread::sleep_for(200ms);
    const auto start = std::chrono::steady_clock::now();
    auto client = state::QueryClient::connect(stated.query(), 5000);
    ASSERT_TRUE(client) << client.error().message();
    auto stats = client->stats();
    ASSERT_TRUE(stats) << stats.error().message();
    slowest = std::max(slowest, std::chrono::duration_cast<std::chrono::milliseconds>(
                                    std::chrono::steady_clock::now() - start));
    accepted = stats->packets_accepted();
  }
  flooding = false;
  sender.join();
  const long peak_kb = peak.stop();
  // Kept, 50,000 packets would have taken 55 MB.
  ASSERT_GT(accepted, 50'000u) << "the flood was too small to tell";
  // 8,192 bodies of 1 KB and their bookkeeping, 9 MB (in part in the heap stated prefaults).
  EXPECT_LT(peak_kb - baseline_kb, 24 * 1024)
      << "VmRSS " << baseline_kb << " kB -> " << peak_kb << " kB, " << accepted << " accepted";
  EXPECT_LT(slowest, 2s);
  EXPECT_EQ(stated.metric("metawall_stated_devices"), 1000);
  EXPECT_LE(stated.metric("metawall_stated_pending_packets"), 8192);
  EXPECT_LE(stated.metric("metawall_stated_pending_bytes"), 8192.0 * state::kMaxDatagramBytes);
  EXPECT_GT(stated.metric("metawall_stated_packets_dropped_total{reason=\"too_many_devices\"}"), 0);
  EXPECT_GT(stated.metric("metawall_stated_pending_dropped_total{reason=\"total_cap_ahead\"}") +
                stated.metric("metawall_stated_pending_dropped_total{reason=\"total_cap_stale\"}"),
            0);

  // The flood's devices go stale: ten new ones take the places of ten of them, and their
  // pending packets go with them.
  std::this_thread::sleep_for(700ms);
  const double pending_before = stated.metric("metawall_stated_pending_packets");
  for (uint32_t d = 5001; d <= 5010; ++d) stated.send(packet(d, 1, 0.5f), false);
  ASSERT_TRUE(waitFor([&] { return stated.metric("metawall_stated_devices_evicted_total") == 10; }))
      << stated.metrics();
  EXPECT_GT(stated.metric("metawall_stated_pending_dropped_total{reason=\"evicted\"}"), 0);
  EXPECT_LT(stated.metric("metawall_stated_pending_packets"), pending_before);
  // A latch: every frame near 10^15 is forgotten, and refused from now on.
  auto client = stated.client();
  ASSERT_TRUE(client.snapshot(1));
  EXPECT_EQ(stated.metric("metawall_stated_pending_packets"), 0);
  EXPECT_GT(stated.metric("metawall_stated_pending_dropped_total{reason=\"too_far_ahead\"}"), 0);
  stated.send(padded(5001, 2, kFar), false);
  ASSERT_TRUE(waitFor([&] {
    return stated.metric("metawall_stated_packets_dropped_total{reason=\"frame_too_far_ahead\"}") ==
           1;
  })) << stated.metrics();
  auto current = client.current();
  ASSERT_TRUE(current) << current.error().message();
  EXPECT_EQ(current->devices_size(), 10);
  // The pending packets' memory is given back.
  std::this_thread::sleep_for(2500ms);
  const long after_kb = stated.rssKb();
  EXPECT_LT(after_kb - baseline_kb, 8 * 1024)
      << "VmRSS " << baseline_kb << " kB -> " << peak_kb << " kB -> " << after_kb << " kB";
  EXPECT_TRUE(stated.process().running());
}

// A client that pipelines requests for the current state and never reads the answers: closed
// once its unsent answers pass the output budget (32 MiB), counted as slow_reader, and the
// memory they took given back, while another client is answered at once meanwhile.
TEST(Stated, AQueryClientThatNeverReadsIsClosedAsASlowReader) {
  Stated::Setup setup;
  setup.keys = false;
  setup.stale_ms = 60'000;
  setup.extra_args = {"--rate-limit", "0"};
  Stated stated(setup);
  ASSERT_TRUE(stated.ready()) << stated.log();
  constexpr int kDevices = 300;  // an answer of about 300 KB
  auto client = stated.client();
  uint64_t sequence = 0;
  ASSERT_TRUE(waitFor([&] {
    stated.sendPaddedDevices(kDevices, ++sequence);
    auto c = client.current();
    return c && c->devices_size() == kDevices;
  }));
  const long baseline_kb = stated.rssKb();
  ASSERT_GT(baseline_kb, 0);

  const int fd = connectRaw(stated.query());
  ASSERT_GE(fd, 0);
  v1::QueryRequest request;
  request.set_current(true);
  const std::string one = framed(request);
  std::string flood;
  for (int i = 0; i < 20'000; ++i) flood += one;  // 6 GB of answers, were they all queued
  std::thread writer([&] {
    size_t sent = 0;
    while (sent < flood.size()) {
      const ssize_t n = ::send(fd, flood.data() + sent, flood.size() - sent, MSG_NOSIGNAL);
      if (n <= 0) return;  // stated closed the stream
      sent += static_cast<size_t>(n);
    }
  });
  PeakRss peak(stated.pid());
  std::optional<std::chrono::milliseconds> slowest = std::chrono::milliseconds(0);
  const bool closed = waitFor(
      [&] {
        const auto took = timedStats(stated.query());
        if (!took) {
          slowest.reset();
        } else if (slowest) {
          slowest = std::max(*slowest, *took);
        }
        return stated.metric("metawall_streams_closed_total{reason=\"slow_reader\"}") == 1;
      },
      15s);
  writer.join();
  ::close(fd);
  const long peak_kb = peak.stop();
  ASSERT_TRUE(closed) << stated.metrics();
  EXPECT_LT(peak_kb - baseline_kb, 100 * 1024)
      << "VmRSS " << baseline_kb << " kB -> " << peak_kb << " kB";
  ASSERT_TRUE(slowest.has_value()) << "a well-behaved query failed meanwhile";
  EXPECT_LT(*slowest, 2s);
  EXPECT_NE(stated.log().find("bytes of answers unread"), std::string::npos) << stated.log();
  // The backlog's memory goes back: the heap is trimmed after such a close (it would keep up to
  // 64 MiB of freed memory otherwise, see prefaultHeap).
  std::this_thread::sleep_for(1500ms);
  const long after_kb = stated.rssKb();
  EXPECT_LT(after_kb - baseline_kb, 6 * 1024)
      << "VmRSS " << baseline_kb << " kB -> " << peak_kb << " kB -> " << after_kb << " kB";
  auto c = client.current();
  ASSERT_TRUE(c) << c.error().message();
  EXPECT_EQ(c->devices_size(), kDevices);
}

// 150 open query streams each announcing a 16 MiB request and sending a megabyte of it: each
// is closed at its length prefix (requests are at most 4 KiB), so nothing large is buffered;
// a stream that proved the key is held to the same limit.
TEST(Stated, StreamsAnnouncingHugeRequestsAreClosedAtTheirPrefixProvenOrNot) {
  Stated stated({});
  ASSERT_TRUE(stated.ready()) << stated.log();
  const long baseline_kb = stated.rssKb();
  constexpr int kStreams = 150;
  std::string prefix(4, '\0');
  const uint32_t announced = (16u << 20) - 1;
  for (int i = 0; i < 4; ++i) prefix[i] = static_cast<char>(announced >> (8 * i) & 0xff);
  const std::string chunk(64 << 10, 'x');
  std::vector<int> fds;
  for (int i = 0; i < kStreams; ++i) {
    const int fd = connectRaw(stated.query());
    ASSERT_GE(fd, 0);
    fds.push_back(fd);
    ::send(fd, prefix.data(), prefix.size(), MSG_NOSIGNAL | MSG_DONTWAIT);
  }
  PeakRss peak(stated.pid());
  for (int round = 0; round < 16; ++round) {  // a megabyte each, as far as stated takes it
    for (const int fd : fds) ::send(fd, chunk.data(), chunk.size(), MSG_NOSIGNAL | MSG_DONTWAIT);
  }
  int closed = 0;
  for (const int fd : fds) {
    closed += closedByPeer(fd, 3s);
    ::close(fd);
  }
  const long peak_kb = peak.stop();
  EXPECT_EQ(closed, kStreams);
  EXPECT_LT(peak_kb - baseline_kb, 16 * 1024)
      << "VmRSS " << baseline_kb << " kB -> " << peak_kb << " kB";
  EXPECT_EQ(stated.metric("metawall_streams_closed_total{reason=\"framing\"}"), kStreams);
  const auto took = timedStats(stated.query());
  ASSERT_TRUE(took);
  EXPECT_LT(*took, 2s);

  // A proven stream: after its handshake a request of 100 KB closes it all the same.
  KeyedStated keyed;
  ASSERT_TRUE(keyed.stated().ready()) << keyed.stated().log();
  auto proven = net::BlockingFramedClient::connect(keyed.stated().query(), 5000ms);
  ASSERT_TRUE(proven) << proven.error().message();
  auth::ClientHandshake handshake(keyed.key(), kTool, keyed.fingerprint(), {v1::Hello::STATED, 0});
  v1::QueryRequest hello;
  *hello.mutable_hello() = handshake.hello(0).hello();
  const auto challenge = call(*proven, hello);
  ASSERT_TRUE(challenge.has_challenge()) << challenge.error();
  v1::QueryRequest proof;
  ASSERT_FALSE(handshake.onChallenge(challenge.challenge(), *proof.mutable_proof()));
  ASSERT_TRUE(call(*proven, proof).authenticated());
  v1::QueryRequest stats;
  stats.set_stats(true);
  ASSERT_TRUE(call(*proven, stats).has_stats());
  v1::QueryRequest large;
  large.mutable_hello()->set_nonce(std::string(100 << 10, 'n'));
  ASSERT_TRUE(proven->send(large, 5000ms));
  v1::QueryResponse none;
  EXPECT_FALSE(proven->call(stats, none, 2000ms));  // closed
  EXPECT_EQ(keyed.stated().metric("metawall_streams_closed_total{reason=\"framing\"}"), 1);
}

// At --max-query-connections a new connection is closed at once, unless a stream has been
// silent for a second: that one then gives its place to the new one.
TEST(Stated, ConnectionsBeyondTheCapAreClosedUnlessAnIdleStreamGivesWay) {
  Stated::Setup setup;
  setup.extra_args = {"--max-query-connections", "8"};
  Stated stated(setup);
  ASSERT_TRUE(stated.ready()) << stated.log();
  std::vector<int> idle;
  for (int i = 0; i < 8; ++i) {
    idle.push_back(connectRaw(stated.query()));
    ASSERT_GE(idle.back(), 0);
  }
  ASSERT_TRUE(waitFor([&] { return stated.metric("metawall_connections_open") == 8; }))
      << stated.metrics();
  const int refused = connectRaw(stated.query());
  ASSERT_GE(refused, 0);
  EXPECT_TRUE(closedByPeer(refused, 2s));
  ::close(refused);
  EXPECT_EQ(stated.metric("metawall_connections_refused_total{reason=\"connection_cap\"}"), 1);
  EXPECT_NE(stated.log().find("--max-query-connections"), std::string::npos) << stated.log();
  // A second later the idle streams may give way: a client is served.
  std::this_thread::sleep_for(1100ms);
  const auto took = timedStats(stated.query());
  ASSERT_TRUE(took) << stated.log();
  EXPECT_LT(*took, 2s);
  EXPECT_EQ(stated.metric("metawall_streams_closed_total{reason=\"evicted_idle\"}"), 1);
  int gone = 0;
  for (const int fd : idle) {
    gone += closedByPeer(fd, 200ms);
    ::close(fd);
  }
  EXPECT_EQ(gone, 1);
}

// A query stream that sends nothing for --query-idle-timeout-ms is closed; one that asks
// stays, and a client that dials again is served.
TEST(Stated, AQueryStreamSilentForTheIdleTimeoutIsClosed) {
  Stated::Setup setup;
  setup.extra_args = {"--query-idle-timeout-ms", "400"};
  Stated stated(setup);
  ASSERT_TRUE(stated.ready()) << stated.log();
  auto quiet = stated.client();
  auto busy = stated.client();
  ASSERT_TRUE(quiet.stats());
  for (int i = 0; i < 12; ++i) {
    std::this_thread::sleep_for(100ms);
    auto s = busy.stats();
    ASSERT_TRUE(s) << "request " << i << ": " << s.error().message();
  }
  EXPECT_FALSE(quiet.stats());  // closed after 400 ms without a request
  EXPECT_GE(stated.metric("metawall_streams_closed_total{reason=\"idle\"}"), 1);
  EXPECT_TRUE(stated.client().stats());
}

// 20,000 devices of padded packets: stated keeps --max-devices (4,096 by default), whose
// snapshot always fits a query answer, so snapshots come at once instead of never; a cap whose
// snapshot might not fit is refused at start, saying what fits.
TEST(Stated, TwentyThousandPaddedDevicesStillGetTheirSnapshotAtOnce) {
  Stated::Setup setup;
  setup.keys = false;
  setup.stale_ms = 60'000;
  setup.extra_args = {"--rate-limit", "0"};
  Stated stated(setup);
  ASSERT_TRUE(stated.ready()) << stated.log();
  uint64_t sequence = 0;
  ASSERT_TRUE(waitFor([&] {
    stated.sendPaddedDevices(20'000, ++sequence);
    return stated.metric("metawall_stated_devices") == state::kDefaultMaxDevices;
  })) << stated.metrics();
  EXPECT_GT(stated.metric("metawall_stated_packets_dropped_total{reason=\"too_many_devices\"}"), 0);
  auto client = state::QueryClient::connect(stated.query(), 5000);
  ASSERT_TRUE(client) << client.error().message();
  const auto start = std::chrono::steady_clock::now();
  auto current = client->current();
  ASSERT_TRUE(current) << current.error().message();
  EXPECT_EQ(current->devices_size(), static_cast<int>(state::kDefaultMaxDevices));
  auto latched = client->snapshot(1);
  ASSERT_TRUE(latched) << latched.error().message();
  EXPECT_EQ(latched->devices_size(), static_cast<int>(state::kDefaultMaxDevices));
  EXPECT_LT(std::chrono::steady_clock::now() - start, 2s);

  const auto r = runProgram(
      {binPath("metawall-stated"), "--wall", stated.wallPath(), "--max-devices", "20000"}, 30);
  EXPECT_EQ(r.exit_code, 3);
  EXPECT_NE(r.err.find("--max-devices 20000: a snapshot of 20000 devices may take"),
            std::string::npos)
      << r.err;
  EXPECT_NE(r.err.find("at most 15751 devices fit"), std::string::npos) << r.err;
}

// The largest snapshot --max-devices allows: 15,751 devices (the most that fit, see above),
// each with a packet padded to the datagram limit (1,024 bytes sealed). It still fits a query
// answer, so it is served at once and never refused as too large: the bound checked at the
// start (state::maxSnapshotBytes) holds for the worst packets a client can send. (The refusal
// itself, snapshots_refused_total{reason="too_large"}, cannot be reached through the daemon:
// no flag lowers the 16 MiB answer limit, and a cap whose snapshot might not fit is refused.)
TEST(Stated, AFullTableOfTheLargestPacketsStillFitsAnAnswerAndIsNotRefusedAsTooLarge) {
  constexpr uint32_t kDevices = 15'751;
  Stated::Setup setup;
  setup.keys = false;
  setup.stale_ms = 60'000;
  setup.extra_args = {"--rate-limit", "0", "--max-devices", std::to_string(kDevices)};
  Stated stated(setup);
  ASSERT_TRUE(stated.ready()) << stated.log();
  // Padded to the datagram limit: one more axis would not be a datagram stated takes.
  v1::HandheldPacket largest = padded(1, 1);
  for (;;) {
    v1::HandheldPacket more = largest;
    auto* axis = more.add_axes();
    axis->set_x(0.25f);
    axis->set_y(0.75f);
    if (state::sealPacket(more, {}).size() > state::kMaxDatagramBytes) break;
    largest = std::move(more);
  }
  ASSERT_GE(state::sealPacket(largest, {}).size(), state::kMaxDatagramBytes - 12);
  uint64_t sequence = 0;
  std::string sealed;
  ASSERT_TRUE(waitFor([&] {
    ++sequence;
    for (uint32_t d = 1; d <= kDevices; ++d) {
      largest.set_device_id(d);
      largest.set_sequence(sequence);
      largest.set_send_time_us(wallNowUs());
      state::sealPacket(largest, nullptr, sealed);
      stated.sendRaw(sealed);
      if (d % 2000 == 0) std::this_thread::sleep_for(5ms);  // within the socket's buffer
    }
    return stated.metric("metawall_stated_devices") == kDevices;
  })) << stated.metrics();
  auto client = state::QueryClient::connect(stated.query(), 5000);
  ASSERT_TRUE(client) << client.error().message();
  const auto start = std::chrono::steady_clock::now();
  auto current = client->current();
  ASSERT_TRUE(current) << current.error().message();
  EXPECT_EQ(current->devices_size(), static_cast<int>(kDevices));
  auto latched = client->snapshot(1);
  ASSERT_TRUE(latched) << latched.error().message();
  EXPECT_EQ(latched->devices_size(), static_cast<int>(kDevices));
  // Answered, not stuck (the time it takes is state_bench's figure; 2 s was missed on a loaded
  // machine, 2.5 s with a build beside the suite).
  EXPECT_LT(std::chrono::steady_clock::now() - start, 10s);
  EXPECT_EQ(stated.metric("metawall_stated_snapshots_refused_total{reason=\"too_large\"}"), 0)
      << stated.metrics();
}

// Sixteen clients each ask 14 times for the same latched snapshot of 2,000 padded devices
// (2 MB) and never read: each backlog (under 30 MB) stays within a stream's output budget
// (32 MiB), but together they pass the budget of all streams (8 of those). stated closes the
// largest backlogs until the rest fit, counting each as slow_reader, and keeps the others. The
// answers are references to the one latched snapshot, so its memory hardly moves meanwhile, and
// a well-behaved query is answered at once.
TEST(Stated, ClientsThatNeverReadAreClosedOnceTheirBacklogsTogetherPassTheTotalBudget) {
  Stated::Setup setup;
  setup.keys = false;
  setup.stale_ms = 60'000;
  setup.extra_args = {"--rate-limit", "0"};
  Stated stated(setup);
  ASSERT_TRUE(stated.ready()) << stated.log();
  constexpr int kDevices = 2000;
  auto client = stated.client();
  uint64_t sequence = 0;
  ASSERT_TRUE(waitFor([&] {
    stated.sendPaddedDevices(kDevices, ++sequence);
    auto c = client.current();
    return c && c->devices_size() == kDevices;
  }));
  auto first = client.snapshot(1);
  ASSERT_TRUE(first) << first.error().message();
  ASSERT_EQ(first->devices_size(), kDevices);
  const size_t answer_bytes = first->ByteSizeLong();
  ASSERT_GT(answer_bytes, 2'000'000u);
  constexpr int kAsks = 14;
  ASSERT_LT(kAsks * (answer_bytes + 16), size_t{32} << 20) << "over a stream's own budget";
  const long baseline_kb = stated.rssKb();
  ASSERT_GT(baseline_kb, 0);

  constexpr int kClients = 16;  // 16 x 14 x 2 MB: about 470 MB asked for, 268 MB allowed
  v1::QueryRequest request;
  request.set_snapshot_frame(1);
  std::string asks;
  for (int i = 0; i < kAsks; ++i) asks += framed(request);
  PeakRss peak(stated.pid());
  std::vector<int> fds;
  for (int i = 0; i < kClients; ++i) {
    const int fd = connectRaw(stated.query());
    ASSERT_GE(fd, 0);
    ASSERT_EQ(::send(fd, asks.data(), asks.size(), MSG_NOSIGNAL),
              static_cast<ssize_t>(asks.size()));
    fds.push_back(fd);
  }
  std::optional<std::chrono::milliseconds> slowest = std::chrono::milliseconds(0);
  double closed_metric = 0;
  const bool closed = waitFor(
      [&] {
        const auto took = timedStats(stated.query());
        if (!took) {
          slowest.reset();
        } else if (slowest) {
          slowest = std::max(*slowest, *took);
        }
        closed_metric = stated.metric("metawall_streams_closed_total{reason=\"slow_reader\"}");
        return closed_metric >= 1;
      },
      10s);
  ASSERT_TRUE(closed) << stated.metrics();
  // Let every request be answered before the streams are looked at.
  std::this_thread::sleep_for(500ms);
  closed_metric = stated.metric("metawall_streams_closed_total{reason=\"slow_reader\"}");
  int gone = 0;
  for (const int fd : fds) gone += closedByPeer(fd, 100ms) ? 1 : 0;
  const long peak_kb = peak.stop();
  EXPECT_GE(gone, 1);
  EXPECT_LT(gone, kClients) << "the streams within the total budget are kept";
  EXPECT_EQ(closed_metric, gone) << stated.metrics();
  // Copies would have taken 470 MB. (The trim after the closes faults its 16 MiB back in for
  // the latches, see trimHeap, and may find them beyond pages the latches hold now.)
  EXPECT_LT(peak_kb - baseline_kb, 32 * 1024)
      << "VmRSS " << baseline_kb << " kB -> " << peak_kb << " kB";
  ASSERT_TRUE(slowest.has_value()) << "a well-behaved query failed meanwhile";
  EXPECT_LT(*slowest, 2s);
  EXPECT_NE(stated.log().find("bytes of answers unread (a stream may hold"), std::string::npos)
      << stated.log();
  for (const int fd : fds) ::close(fd);
  // The other backlogs go with their streams; `client`'s stays.
  ASSERT_TRUE(waitFor([&] { return stated.metric("metawall_connections_open") == 1; }, 3s))
      << stated.metrics();
  std::this_thread::sleep_for(1500ms);
  const long after_kb = stated.rssKb();
  EXPECT_LT(after_kb - baseline_kb, 24 * 1024)
      << "VmRSS " << baseline_kb << " kB -> " << peak_kb << " kB -> " << after_kb << " kB";
  auto again = client.snapshot(1);
  ASSERT_TRUE(again) << again.error().message();
  EXPECT_EQ(again->devices_size(), kDevices);
  EXPECT_TRUE(stated.process().running());
}

}  // namespace
}  // namespace metawall::testing

// An outsider against a running wall (docs/SECURITY.md): while metawall-launch runs the paper's
// wall frame-locked, the test itself, in threads of its own over real loopback sockets, keeps
// trying to join it for the length of the run. It knows the wall file (the wall copy's ports and
// the fingerprint) but not the run's stream key, so its Hellos are right in every field
// (helloMessage: version, wall, a fresh nonce) and its Proofs are random bytes. It tries:
//   - Hello as renderer 0 to every compositor, then Fragments: opaque patches in front of
//     everything (depth 0) for the frames in flight, sometimes after a Proof of random bytes;
//   - Hello as compositor 1 to the master, then SwapReadys for the frames in flight;
//   - snapshot queries for frame 2^64-1 on stated's query port, without a handshake and after a
//     handshake with a Proof of random bytes.
// Then the run must have ended as a run without it does: every frame whole, not degraded, and
// pixel for pixel the frames of a clean run of the same script; the outsider must never have got
// a Grant, a SwapRelease or a snapshot; and the compositors' and stated's /metrics must have
// counted its refusals (metawall_auth_failures_total).
#include <gtest/gtest.h>

#include <algorithm>
#include <atomic>
#include <cmath>
#include <cstdint>
#include <cstdlib>
#include <functional>
#include <limits>
#include <map>
#include <mutex>
#include <optional>
#include <random>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include <fmt/format.h>

#include "metawall/core/host_port.h"
#include "metawall/pixels/fragment_codec.h"
#include "metawall/pixels/image.h"
#include "metawall/state/query_client.h"
#include "metawall/wall/wall_file.h"
#include "stack_support.h"

namespace metawall::testing {
namespace {

namespace fs = std::filesystem;
using namespace std::chrono_literals;
using nlohmann::json;

constexpr int kFrames = 30;
// Forged frames per stream: the ones the master is about to grant and present.
constexpr uint64_t kForgedFrames = 3;

std::vector<double> row(double gx, double gy, double angle, double zoom) {
  const double c = std::cos(angle), s = std::sin(angle);
  return {gx, gy, c, s, -s, c, 0.3, 0.3, zoom};
}

std::vector<std::vector<double>> script() {
  std::vector<std::vector<double>> rows;
  for (int i = 0; i < kFrames; ++i) {
    const double t = static_cast<double>(i) / (kFrames - 1);
    rows.push_back(row(0.2 + 0.6 * t, 0.7 - 0.4 * t, 0.5 * t, 1.0 + 0.4 * t));
  }
  return rows;
}

// The port of "HOST:PORT" or "tcp:HOST:PORT"; 0 when there is none.
uint16_t portOf(std::string_view address) {
  if (address.starts_with("tcp:")) address.remove_prefix(4);
  auto hp = core::parseHostPort(address);
  return hp ? hp->port : 0;
}

// The sum over reasons of metawall_auth_failures_total in a /metrics text.
double authFailures(const std::string& metrics) {
  std::istringstream lines(metrics);
  std::string line;
  double sum = 0;
  while (std::getline(lines, line)) {
    if (!line.starts_with("metawall_auth_failures_total")) continue;
    const auto space = line.rfind(' ');
    if (space != std::string::npos) sum += std::strtod(line.c_str() + space + 1, nullptr);
  }
  return sum;
}

std::string randomBytes(std::mt19937_64& rng, size_t n) {
  std::string out(n, '\0');
  for (char& c : out) c = static_cast<char>(rng());
  return out;
}

// The outsider: a thread per target (each compositor as renderer 0, the master as compositor 1,
// stated's query port) tries its attack again and again, and another reads the daemons' /metrics,
// until stop(). What it saw is read after stop().
class Outsider {
 public:
  Outsider(const LaunchRun& run, const wall::WallGeometry& geometry)
      : run_(run), geometry_(geometry) {
    threads_.emplace_back([this] { attack([this](Target& t) { asCompositor(t); }); });
    threads_.emplace_back([this] { attack([this](Target& t) { queryStated(t); }); });
    threads_.emplace_back([this] { attack([this](Target& t) { scrapeMetrics(t); }); });
    threads_.emplace_back([this] {
      // The compositors are known once the wall copy is; a thread for each from then on.
      std::vector<std::thread> renderers;
      const auto wall = waitForWall();
      if (wall) {
        for (const auto& c : wall->compositors()) {
          renderers.emplace_back([this, c] { attack([this, c](Target& t) { asRenderer(t, c); }); });
        }
      }
      for (auto& r : renderers) r.join();
    });
  }
  ~Outsider() { stop(); }
  void stop() {
    stop_ = true;
    for (auto& t : threads_) {
      if (t.joinable()) t.join();
    }
  }

  // Challenges to its Hellos (the daemon was up and read them), in all and while the run's frames
  // were being made (the master had presented some but not all).
  std::atomic<int> compositor_challenges{0}, compositor_challenges_in_run{0};
  std::atomic<int> master_challenges{0}, master_challenges_in_run{0};
  std::atomic<int> stated_challenges{0};
  std::atomic<int> stated_refusals{0};  // snapshot queries stated refused
  std::vector<std::string> breaches() const {
    std::lock_guard lock(mutex_);
    return breaches_;
  }
  std::map<uint32_t, double> compositorFailures() const {  // id -> most auth failures seen
    std::lock_guard lock(mutex_);
    return compositor_failures_;
  }
  double statedFailures() const {
    std::lock_guard lock(mutex_);
    return stated_failures_;
  }

 private:
  // What one attacking thread has: the wall copy, its own randomness and encoder.
  struct Target {
    v1::WallFile wall;
    uint64_t fingerprint = 0;
    std::mt19937_64 rng;
    pixels::FragmentEncoder encoder;
    int attempt = 0;
  };

  std::optional<v1::WallFile> waitForWall() {
    while (!stop_) {
      auto wall = wall::loadWallFile((run_.out() / "wall.textproto").string());
      if (wall) return std::move(*wall);
      std::this_thread::sleep_for(20ms);
    }
    return std::nullopt;
  }

  void attack(const std::function<void(Target&)>& once) {
    auto wall = waitForWall();
    if (!wall) return;
    Target t;
    t.fingerprint = wall::wallFingerprint(*wall);
    t.wall = std::move(*wall);
    t.rng.seed(std::random_device{}());
    while (!stop_) {
      once(t);
      ++t.attempt;
      std::this_thread::sleep_for(20ms);
    }
  }

  bool inRun() const {
    const uint64_t presented = run_.masterFrames();
    return presented > 0 && presented < static_cast<uint64_t>(kFrames);
  }

  void breach(std::string what) {
    std::lock_guard lock(mutex_);
    breaches_.push_back(std::move(what));
  }

  // After its Hello a stream may bring the server's Challenge or Refused; anything else is
  // something only a proven peer may get.
  void drain(TestStream& stream, const std::string& who, std::chrono::milliseconds timeout) {
    const auto end = std::chrono::steady_clock::now() + timeout;
    while (!stream.closed() && std::chrono::steady_clock::now() < end) {
      auto m = stream.receive(20ms);
      if (!m || m->has_challenge() || m->has_refused()) continue;
      breach(fmt::format("{} got {}", who, m->ShortDebugString().substr(0, 120)));
    }
  }

  // Hello, the answer (a Challenge, or Refused), then on every other attempt a Proof of random
  // bytes; true when the daemon challenged it.
  bool opening(TestStream& stream, v1::Hello::Role role, uint32_t id, Target& t,
               const std::string& who) {
    if (!stream.send(helloMessage(role, id, t.fingerprint))) return false;
    bool challenged = false;
    if (auto m = stream.receive(500ms)) {
      challenged = m->has_challenge();
      if (!m->has_challenge() && !m->has_refused()) {
        breach(fmt::format("{}'s Hello got {}", who, m->ShortDebugString().substr(0, 120)));
      }
    }
    if (t.attempt % 2 == 1) {
      v1::StreamMessage proof;
      proof.mutable_proof()->set_mac(randomBytes(t.rng, 32));
      stream.send(proof);
    }
    return challenged;
  }

  void asRenderer(Target& t, const v1::Compositor& c) {
    auto stream = TestStream::connect(portOf(c.listen()));
    if (!stream) return;  // not up yet, or gone
    const bool in_run = inRun();
    const uint64_t next = run_.masterFrames() + 1;
    const std::string who = fmt::format("renderer 0 at compositor {}", c.id());
    if (opening(*stream, v1::Hello::RENDERER, 0, t, who)) {
      ++compositor_challenges;
      if (in_run) ++compositor_challenges_in_run;
    }
    // A patch of pure red in front of everything on the compositor's first tile: accepted, it
    // would show in the frames.
    std::vector<wall::Rect> tiles;
    for (const auto& tile : c.tiles())
      tiles.push_back(geometry_.tileRect(tile.column(), tile.row()));
    if (tiles.empty()) return;
    const int w = tiles[0].width / 4, h = tiles[0].height / 4;
    pixels::ViewportImage patch(w, h);
    for (int j = 0; j < h; ++j) {
      for (int i = 0; i < w; ++i) patch.set(i, j, pixels::packRgba(255, 0, 0), 0);
    }
    const pixels::ViewportPlacement at{tiles[0].x + w, tiles[0].y + h, 1};
    for (uint64_t frame = next; frame < next + kForgedFrames; ++frame) {
      v1::StreamMessage m;
      t.encoder.encode(patch, at, tiles, *m.mutable_fragment());
      m.mutable_fragment()->set_frame(frame);
      m.mutable_fragment()->set_renderer_id(0);
      m.mutable_fragment()->set_level(0);
      if (!stream->send(m)) break;
    }
    drain(*stream, who, 200ms);
  }

  void asCompositor(Target& t) {
    uint16_t port = 0;
    for (const auto& c : t.wall.compositors()) {
      if (c.id() == 0) port = portOf(c.listen());
    }
    auto stream = TestStream::connect(port);
    if (!stream) return;
    const bool in_run = inRun();
    const uint64_t next = run_.masterFrames() + 1;
    if (opening(*stream, v1::Hello::COMPOSITOR, 1, t, "compositor 1")) {
      ++master_challenges;
      if (in_run) ++master_challenges_in_run;
    }
    for (uint64_t frame = next; frame < next + kForgedFrames; ++frame) {
      v1::StreamMessage m;
      m.mutable_swap_ready()->set_frame(frame);
      m.mutable_swap_ready()->set_compositor_id(1);
      if (!stream->send(m)) break;
    }
    drain(*stream, "compositor 1 at the master", 200ms);
  }

  // A snapshot of the last frame number there is: latched, it would be the newest frame stated
  // knows, and every renderer's later frames would be refused as too old. Asked straight away,
  // and on every other attempt after a Hello and a Proof of random bytes.
  void queryStated(Target& t) {
    auto client = state::QueryClient::connect(t.wall.stated().query(), 1000);
    if (!client) return;
    if (t.attempt % 2 == 1) {
      v1::QueryRequest hello;
      *hello.mutable_hello() = helloMessage(v1::Hello::TOOL, 0, t.fingerprint).hello();
      auto answer = client->call(hello);
      if (answer && answer->has_challenge()) ++stated_challenges;
      v1::QueryRequest proof;
      proof.mutable_proof()->set_mac(randomBytes(t.rng, 32));
      auto proven = client->call(proof);
      if (proven && proven->has_authenticated() && proven->authenticated()) {
        breach("stated took a Proof of random bytes");
      }
    }
    auto snap = client->snapshot(std::numeric_limits<uint64_t>::max());
    if (snap) {
      breach("stated gave the outsider frame 2^64-1: " + snap->ShortDebugString().substr(0, 120));
    } else {
      ++stated_refusals;
    }
  }

  void scrapeMetrics(Target& t) {
    for (const auto& c : t.wall.compositors()) {
      const std::string text = fetchMetrics(static_cast<uint16_t>(c.metrics_port()));
      if (text.empty()) continue;
      std::lock_guard lock(mutex_);
      compositor_failures_[c.id()] = std::max(compositor_failures_[c.id()], authFailures(text));
    }
    const std::string text = fetchMetrics(portOf(t.wall.stated().http()));
    if (text.empty()) return;
    std::lock_guard lock(mutex_);
    stated_failures_ = std::max(stated_failures_, authFailures(text));
  }

  const LaunchRun& run_;
  const wall::WallGeometry& geometry_;
  std::atomic<bool> stop_{false};
  mutable std::mutex mutex_;
  std::vector<std::string> breaches_;
  std::map<uint32_t, double> compositor_failures_;
  double stated_failures_ = 0;
  std::vector<std::thread> threads_;  // last: started once the rest is made
};

TEST(OutsiderTest, WallWithoutItsKeyIgnoresAnOutsiderAndRendersAsACleanRun) {
  if (!haveStackBinaries()) GTEST_SKIP() << "the stack's programs are not all built (build/bin)";
  const StackData data = makeStackData(128, 96, 20000);
  ASSERT_TRUE(data.error.empty()) << data.error;
  const auto rows = script();
  const auto gaze = writeFile(data.dir->file("gaze.csv"), gazeScriptText(rows));
  // A generous deadline: on a loaded machine a slow frame must not read as a degraded one.
  const std::vector<std::string> args = {"--gaze", gaze, "--deadline-ms", "20000"};

  const fs::path clean_out = data.dir->path() / "clean";
  {
    LaunchRun clean(data, clean_out, args);
    const auto code = clean.wait(180s);
    ASSERT_TRUE(code.has_value()) << "the clean run did not finish in 180 s:\n" << clean.log();
    ASSERT_EQ(*code, 0) << clean.log();
  }

  const fs::path out = data.dir->path() / "attacked";
  LaunchRun run(data, out, args);
  Outsider outsider(run, data.geometry);
  const auto code = run.wait(180s);
  outsider.stop();
  ASSERT_TRUE(code.has_value()) << "the attacked run did not finish in 180 s:\n" << run.log();
  ASSERT_EQ(*code, 0) << run.log();

  // The outsider was there all along, while the frames were being made too, and reached every
  // daemon it tried.
  const auto failures = outsider.compositorFailures();
  fmt::print(
      "outsider: challenges from compositors {} ({} during the frames), from the master {} ({}), "
      "from stated {}; stated refused {} snapshot queries; auth failures counted by stated {}, by "
      "compositor 0 {}\n",
      outsider.compositor_challenges.load(), outsider.compositor_challenges_in_run.load(),
      outsider.master_challenges.load(), outsider.master_challenges_in_run.load(),
      outsider.stated_challenges.load(), outsider.stated_refusals.load(), outsider.statedFailures(),
      failures.count(0) ? failures.at(0) : 0.0);
  EXPECT_GT(outsider.compositor_challenges_in_run, 0) << "no compositor was attacked in the run";
  EXPECT_GT(outsider.master_challenges_in_run, 0) << "the master was not attacked in the run";
  EXPECT_GT(outsider.stated_challenges, 0) << "stated never answered the outsider's Hello";
  EXPECT_GT(outsider.stated_refusals, 0);
  for (const auto& b : outsider.breaches()) ADD_FAILURE() << b;
  // Each daemon counted its refusals.
  for (const auto& c : data.wall_file.compositors()) {
    EXPECT_GT(failures.count(c.id()) ? failures.at(c.id()) : 0.0, 0)
        << "compositor " << c.id() << " counted no auth failure";
  }
  EXPECT_GT(outsider.statedFailures(), 0) << "stated counted no auth failure";

  // The run is the clean run: every frame whole, and the same pixels.
  const json clean = readStatsJson(clean_out);
  const json stats = readStatsJson(out);
  ASSERT_FALSE(clean.is_discarded());
  ASSERT_FALSE(stats.is_discarded());
  ASSERT_EQ(clean["frames"].size(), static_cast<size_t>(kFrames));
  ASSERT_EQ(stats["frames"].size(), static_cast<size_t>(kFrames));
  EXPECT_EQ(stats["summary"]["frames_degraded"], 0);
  for (int i = 0; i < kFrames; ++i) {
    const uint64_t n = static_cast<uint64_t>(i) + 1;
    SCOPED_TRACE(fmt::format("frame {}", n));
    const json& f = stats["frames"][i];
    EXPECT_EQ(f["number"], n);
    EXPECT_FALSE(f["degraded"].get<bool>());
    EXPECT_TRUE(f["missing_renderers"].empty()) << f.dump();
    EXPECT_EQ(f["compositors"], 9);
    EXPECT_EQ(f["renderers"].size(), 10u);
    EXPECT_EQ(f["gaze_px"], clean["frames"][i]["gaze_px"]);
    EXPECT_EQ(f["viewports"], clean["frames"][i]["viewports"]);
    auto a = wallFrame(out, data.geometry, n);
    auto b = wallFrame(clean_out, data.geometry, n);
    ASSERT_TRUE(a && b);
    EXPECT_TRUE(a->rgba == b->rgba) << "the attacked run's frame differs from the clean run's";
  }
}

}  // namespace
}  // namespace metawall::testing

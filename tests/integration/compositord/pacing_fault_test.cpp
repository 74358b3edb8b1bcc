// metawall-compositord's frame pacing against a broken peer that holds the wall's key, as real
// processes on 127.0.0.1 (master_pacing.h, follower_pacing.h): the handshake keeps strangers out,
// so these peers prove themselves first and then misbehave.
//
//   A compositor that goes silent inside the swap barrier is dropped from it at the barrier's
//   deadline; the frames go on (the master's stats name it) and it rejoins once it answers in
//   step.
//   A compositor that floods the master with SwapReadys of rising frame numbers is closed at
//   the first frame never granted; the master's memory stays where it was.
//   A master whose start wait runs out grants nothing before a renderer has proved itself.
//   A follower drops and counts grants and releases of absurd or never granted frames from a
//   master that proved itself.
//
// Every port is picked by the kernel; every process is killed at the end.
#include <gtest/gtest.h>

#include <sys/types.h>

#include <atomic>
#include <chrono>
#include <cstdint>
#include <filesystem>
#include <fstream>
#include <optional>
#include <string>
#include <vector>

#include <fmt/format.h>
#include <google/protobuf/util/json_util.h>

#include "compositord_harness.h"
#include "metawall/auth/handshake.h"
#include "metawall/v1/frame_stats.pb.h"
#include "metawall/wall/from_wall_file.h"
#include "metawall/wall/geometry.h"
#include "metawall/wall/wall_file.h"
#include "run_program.h"

namespace metawall::testing {
namespace {

namespace fs = std::filesystem;
using namespace std::chrono_literals;

constexpr uint32_t kDeadlineMs = 300;
// The largest frame number of the protocol (libs/pacing kMaxFrameNumber), as a peer sees it.
constexpr uint64_t kMaxFrameNumber = uint64_t{1} << 53;
// master_pacing.h: a frame's barrier waits its compositing deadline plus max(deadline, 2 s).
constexpr int64_t kBarrierGraceUs = 2'000'000;

// Two compositors side by side, one tile each, and `renderers` renderers of one level that
// covers the whole wall.
TestWallSpec twoCompositorWall(int renderers) {
  TestWallSpec spec;
  spec.columns = 2;
  spec.rows = 1;
  spec.tile_w = 32;
  spec.tile_h = 24;
  spec.scales = {2};
  spec.renderers = renderers;
  spec.deadline_ms = kDeadlineMs;
  spec.compositors = {{{0, 0}}, {{1, 0}}};
  return spec;
}

uint64_t wallClockUs() {
  return static_cast<uint64_t>(std::chrono::duration_cast<std::chrono::microseconds>(
                                   std::chrono::system_clock::now().time_since_epoch())
                                   .count());
}

std::vector<v1::FrameStats> readStats(const fs::path& path) {
  std::vector<v1::FrameStats> out;
  for (const auto& line : readLines(path)) {
    v1::FrameStats m;
    const auto status = google::protobuf::util::JsonStringToMessage(line, &m);
    EXPECT_TRUE(status.ok()) << status.ToString() << "\n" << line;
    out.push_back(m);
  }
  return out;
}

std::vector<uint32_t> missingCompositors(const v1::FrameStats& s) {
  return {s.missing_compositors().begin(), s.missing_compositors().end()};
}

v1::StreamMessage swapReady(uint64_t frame, uint32_t compositor) {
  v1::StreamMessage m;
  m.mutable_swap_ready()->set_frame(frame);
  m.mutable_swap_ready()->set_compositor_id(compositor);
  return m;
}

// The master (compositor 0) of `spec` with its stream key, stats and /metrics, started in the
// background.
class MasterProcess {
 public:
  MasterProcess(const TestWallSpec& spec, const std::vector<std::string>& extra) {
    wall = writeTestWall(spec, dir.path(), &wall_path);
    key = writeTestStreamKey(keyPath());
    fingerprint = wall::wallFingerprint(wall);
    std::vector<std::string> argv = {compositordPath(),
                                     "--wall",
                                     wall_path.string(),
                                     "--id",
                                     "0",
                                     "--listen",
                                     "127.0.0.1:0",
                                     "--port-file",
                                     portFile().string(),
                                     "--stats",
                                     stats().string(),
                                     "--metrics",
                                     "127.0.0.1:0",
                                     "--stream-key",
                                     keyPath().string()};
    argv.insert(argv.end(), extra.begin(), extra.end());
    process = std::make_unique<DaemonProcess>(argv, dir.path() / "master.log");
    if (auto p = waitForPortFile(portFile(), 5s)) ports = *p;
  }
  fs::path stats() const { return dir.path() / "stats.jsonl"; }
  fs::path keyPath() const { return dir.path() / "stream.key"; }
  fs::path portFile() const { return dir.path() / "ports"; }
  // Compositor `id` proved to the master, or nullptr.
  std::unique_ptr<TestStream> compositor(uint32_t id) const {
    return connectProven(ports.listen, *key, fingerprint, {v1::Hello::COMPOSITOR, id},
                         {v1::Hello::COMPOSITOR, 0});
  }
  // A renderer that sends its fragments to the master only (compositor 1 is the test's).
  std::unique_ptr<FakeRenderer> renderer(FakeRenderer::Options o) const {
    o.key = key;
    o.placement = {0, 0, 2};
    return std::make_unique<FakeRenderer>(
        wall, std::vector<uint16_t>{ports.listen},
        std::vector<std::vector<wall::Rect>>{{wall::geometryOf(wall).tileRect(0, 0)}},
        std::move(o));
  }
  double metric(const std::string& sample) const {
    return metricValue(fetchMetrics(ports.metrics), sample);
  }

  TempDir dir;
  fs::path wall_path;
  v1::WallFile wall;
  std::shared_ptr<const auth::StreamKey> key;
  uint64_t fingerprint = 0;
  std::unique_ptr<DaemonProcess> process;
  Ports ports;
};

// Polls `condition` every 20 ms until it holds or `timeout` passes.
template <class F>
bool waitFor(F condition, std::chrono::milliseconds timeout) {
  const auto end = std::chrono::steady_clock::now() + timeout;
  while (!condition()) {
    if (std::chrono::steady_clock::now() > end) return false;
    std::this_thread::sleep_for(20ms);
  }
  return true;
}

TEST(PacingFaultTest, SilentCompositorIsDroppedFromTheBarrierAtItsDeadlineAndRejoinsInStep) {
  MasterProcess m(twoCompositorWall(1), {"--start-wait-ms", "5000"});
  ASSERT_NE(m.ports.listen, 0) << m.process->log();
  // Compositor 1 has the key and proves itself, then says nothing and reads nothing.
  auto c1 = m.compositor(1);
  ASSERT_TRUE(c1) << m.process->log();
  std::atomic<bool> send_fragments{true};
  FakeRenderer::Options o;
  o.frame_pause = 5ms;
  o.should_send = [&](uint64_t) { return send_fragments.load(); };
  auto r0 = m.renderer(o);

  // Frame 1 waits for it until its barrier deadline; the frames after it do not.
  ASSERT_TRUE(waitForLines(m.stats(), 10, 10s)) << m.process->log();
  const auto stats = readStats(m.stats());
  const auto deadlines = r0->deadlines();
  ASSERT_EQ(stats[0].frame(), 1u);
  ASSERT_TRUE(deadlines.contains(1));
  const int64_t waited_us =
      static_cast<int64_t>(stats[0].release_time_us()) - static_cast<int64_t>(deadlines.at(1));
  EXPECT_GE(waited_us, kBarrierGraceUs - 5'000) << "released before the barrier's deadline";
  EXPECT_LE(waited_us, kBarrierGraceUs + 1'000'000) << "released long after it";
  for (size_t i = 0; i < 10; ++i) {
    EXPECT_TRUE(stats[i].degraded()) << "frame " << stats[i].frame();
    EXPECT_EQ(missingCompositors(stats[i]), std::vector<uint32_t>{1})
        << "frame " << stats[i].frame();
  }
  EXPECT_LT(stats[9].release_time_us() - stats[0].release_time_us(), 1'500'000u)
      << "frames 2..10 must not wait a deadline each";
  EXPECT_EQ(m.metric("metawall_compositor_barrier_timeouts_total"), 1);
  EXPECT_EQ(m.metric("metawall_compositor_connected_compositors"), 1) << "silent, not gone";
  EXPECT_NE(m.process->log().find("released without compositor(s) [1]"), std::string::npos)
      << m.process->log();

  // It answers again, in step: without fragments each frame waits its 300 ms compositing
  // deadline, so a grant just read is not released yet when its SwapReady arrives.
  send_fragments = false;
  std::this_thread::sleep_for(700ms);
  while (c1->receive(20ms)) {
  }
  uint64_t answered = 0;
  const auto end = std::chrono::steady_clock::now() + 3s;
  while (answered == 0 && std::chrono::steady_clock::now() < end) {
    auto msg = c1->receive(100ms);
    if (msg && msg->has_grant()) answered = msg->grant().frame();
  }
  ASSERT_NE(answered, 0u) << "no grant reached compositor 1";
  ASSERT_TRUE(c1->send(swapReady(answered, 1)));

  // Its frame is whole at the barrier; the next waits for it again, and it misses that one.
  auto lineOf = [&](uint64_t frame) -> std::optional<v1::FrameStats> {
    for (const auto& s : readStats(m.stats())) {
      if (s.frame() == frame) return s;
    }
    return std::nullopt;
  };
  ASSERT_TRUE(waitFor([&] { return lineOf(answered + 1).has_value(); }, 6s)) << m.process->log();
  EXPECT_TRUE(missingCompositors(*lineOf(answered)).empty()) << "frame " << answered;
  EXPECT_EQ(missingCompositors(*lineOf(answered + 1)), std::vector<uint32_t>{1});
  EXPECT_EQ(m.metric("metawall_compositor_barrier_timeouts_total"), 2);
  EXPECT_EQ(m.process->stop(SIGTERM, 5s), 0) << m.process->log();
}

TEST(PacingFaultTest, FloodOfRisingSwapReadysClosesTheStreamAndLeavesTheMastersMemoryBounded) {
  MasterProcess m(twoCompositorWall(1), {"--start-wait-ms", "5000"});
  ASSERT_NE(m.ports.listen, 0) << m.process->log();
  auto c1 = m.compositor(1);
  ASSERT_TRUE(c1) << m.process->log();
  FakeRenderer::Options o;
  o.frame_pause = 2ms;
  auto r0 = m.renderer(o);

  // Compositor 1 takes part properly for a while, so the master is in its steady state.
  uint64_t newest = 0;
  const auto warm = std::chrono::steady_clock::now() + 10s;
  while (newest < 30 && std::chrono::steady_clock::now() < warm) {
    auto msg = c1->receive(100ms);
    if (msg && msg->has_grant()) {
      newest = msg->grant().frame();
      ASSERT_TRUE(c1->send(swapReady(newest, 1)));
    }
  }
  ASSERT_GE(newest, 30u) << m.process->log();
  const pid_t pid = pidWithArgument(m.portFile().string());
  ASSERT_GT(pid, 0);
  const long before_kb = vmRssKb(pid);
  ASSERT_GT(before_kb, 0);

  // 100,000 SwapReadys of rising frames, from the newest grant on, in one burst.
  std::string burst;
  for (uint64_t frame = newest; frame < newest + 100'000; ++frame) {
    const std::string body = swapReady(frame, 1).SerializeAsString();
    const uint32_t n = static_cast<uint32_t>(body.size());
    for (int i = 0; i < 4; ++i) burst.push_back(static_cast<char>((n >> (8 * i)) & 0xFF));
    burst += body;
  }
  c1->sendRaw(burst);  // fails part way once the master has closed the stream
  EXPECT_TRUE(c1->waitClosed(5s)) << m.process->log();
  std::this_thread::sleep_for(500ms);
  const long after_kb = vmRssKb(pid);
  EXPECT_LT(after_kb - before_kb, 4 * 1024)
      << "VmRSS " << before_kb << " kB -> " << after_kb << " kB";

  EXPECT_EQ(m.metric("metawall_compositor_input_dropped_total{reason=\"swap_ready_frame\"}"), 1);
  EXPECT_EQ(m.metric("metawall_streams_closed_total{reason=\"swap_ready_frame\"}"), 1);
  EXPECT_EQ(m.metric("metawall_compositor_connected_compositors"), 0);
  EXPECT_NE(m.process->log().find("never granted"), std::string::npos) << m.process->log();
  // The rest of the wall goes on without it.
  const size_t lines = readLines(m.stats()).size();
  EXPECT_TRUE(waitForLines(m.stats(), lines + 10, 3s)) << m.process->log();
  EXPECT_EQ(m.process->stop(SIGTERM, 5s), 0) << m.process->log();
}

TEST(PacingFaultTest, StartWaitTimeoutGrantsNothingBeforeARendererHasProvedItself) {
  MasterProcess m(twoCompositorWall(2), {"--start-wait-ms", "200"});
  ASSERT_NE(m.ports.listen, 0) << m.process->log();
  auto c1 = m.compositor(1);
  ASSERT_TRUE(c1) << m.process->log();
  // Long past the start wait: no frame is numbered for nobody.
  const auto quiet_end = std::chrono::steady_clock::now() + 1500ms;
  while (std::chrono::steady_clock::now() < quiet_end) {
    auto msg = c1->receive(100ms);
    ASSERT_FALSE(msg && msg->has_grant()) << "grant of frame " << msg->grant().frame();
  }
  EXPECT_NE(m.process->log().find("no renderer connected after 200 ms"), std::string::npos)
      << m.process->log();

  // Renderer 0 proves itself (renderer 1 never comes): granting starts from frame 1.
  FakeRenderer::Options o;
  o.id = 0;
  o.frame_pause = 5ms;
  auto r0 = m.renderer(o);
  ASSERT_TRUE(waitFor([&] { return !r0->grants().empty(); }, 5s)) << m.process->log();
  EXPECT_EQ(r0->grants().front(), 1u);
  std::optional<uint64_t> first;
  const auto end = std::chrono::steady_clock::now() + 3s;
  while (!first && std::chrono::steady_clock::now() < end) {
    auto msg = c1->receive(100ms);
    if (msg && msg->has_grant()) first = msg->grant().frame();
  }
  EXPECT_EQ(first, 1u);
  EXPECT_NE(m.process->log().find("without renderers [1]"), std::string::npos) << m.process->log();
  EXPECT_EQ(m.process->stop(SIGTERM, 5s), 0) << m.process->log();
}

TEST(PacingFaultTest, FollowerDropsGrantsAndReleasesOfAbsurdOrUngrantedFrames) {
  TempDir dir;
  fs::path wall_path;
  const auto w = writeTestWall(twoCompositorWall(1), dir.path(), &wall_path);
  const uint64_t fp = wall::wallFingerprint(w);
  const auto key = writeTestStreamKey(dir.path() / "stream.key");
  ASSERT_TRUE(key);
  auto listener = TestListener::listen();
  ASSERT_TRUE(listener);
  const fs::path stats = dir.path() / "stats1.jsonl";
  DaemonProcess follower(
      {compositordPath(), "--wall", wall_path.string(), "--id", "1", "--listen", "127.0.0.1:0",
       "--master", fmt::format("127.0.0.1:{}", listener->port()), "--port-file",
       (dir.path() / "ports1").string(), "--stats", stats.string(), "--metrics", "127.0.0.1:0",
       "--stream-key", (dir.path() / "stream.key").string()},
      dir.path() / "follower.log");
  const auto ports = waitForPortFile(dir.path() / "ports1", 5s);
  ASSERT_TRUE(ports) << follower.log();

  // This test is the master: it holds the key and proves itself as compositor 0.
  auto master = listener->accept(5s);
  ASSERT_TRUE(master) << follower.log();
  auto hello = master->receive(5s);
  ASSERT_TRUE(hello && hello->has_hello()) << follower.log();
  auth::ServerHandshake handshake(*key, {v1::Hello::COMPOSITOR, 0}, fp, kMaxFrameNumber);
  v1::StreamMessage challenge;
  ASSERT_FALSE(handshake.onHello(hello->hello(), *challenge.mutable_challenge()));
  ASSERT_TRUE(master->send(challenge));
  auto proof = master->receive(5s);
  ASSERT_TRUE(proof && proof->has_proof()) << follower.log();
  ASSERT_FALSE(handshake.onProof(proof->proof()));

  auto grant = [](uint64_t frame, uint64_t deadline_us) {
    v1::StreamMessage m;
    m.mutable_grant()->set_frame(frame);
    m.mutable_grant()->set_deadline_us(deadline_us);
    return m;
  };
  auto release = [](uint64_t frame) {
    v1::StreamMessage m;
    m.mutable_swap_release()->set_frame(frame);
    m.mutable_swap_release()->set_release_time_us(wallClockUs());
    return m;
  };
  ASSERT_TRUE(master->send(grant(UINT64_MAX, wallClockUs() + 200'000)));
  ASSERT_TRUE(master->send(grant(kMaxFrameNumber + 1, wallClockUs() + 200'000)));
  ASSERT_TRUE(master->send(release(5)));  // never granted
  // Then a proper frame 1: composited at its deadline (no renderer), reported, released.
  ASSERT_TRUE(master->send(grant(1, wallClockUs() + 200'000)));
  std::optional<uint64_t> ready;
  const auto end = std::chrono::steady_clock::now() + 5s;
  while (!ready && std::chrono::steady_clock::now() < end) {
    auto msg = master->receive(100ms);
    if (msg && msg->has_swap_ready()) ready = msg->swap_ready().frame();
  }
  ASSERT_EQ(ready, 1u) << "the absurd grant moved its frames: " << follower.log();
  ASSERT_TRUE(master->send(release(1)));
  ASSERT_TRUE(waitForLines(stats, 1, 5s)) << follower.log();
  const auto lines = readStats(stats);
  EXPECT_EQ(lines[0].frame(), 1u);

  const std::string metrics = fetchMetrics(ports->metrics);
  EXPECT_EQ(metricValue(metrics,
                        "metawall_compositor_input_dropped_total{reason=\"master_grant_frame\"}"),
            2)
      << metrics;
  EXPECT_EQ(metricValue(metrics,
                        "metawall_compositor_input_dropped_total{reason=\"master_release_frame\"}"),
            1)
      << metrics;
  EXPECT_TRUE(follower.running());
  EXPECT_NE(follower.log().find("above the largest frame number"), std::string::npos)
      << follower.log();
  EXPECT_EQ(follower.stop(SIGTERM, 5s), 0) << follower.log();
}

}  // namespace
}  // namespace metawall::testing

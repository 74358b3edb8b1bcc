// metawall-compositord against clients that try to make it hold sockets: a flood of strangers
// beyond the cap on unproven streams and beyond the cap on streams in all is refused at the
// accept while real renderers go on compositing, within a memory budget; and out of
// descriptors (a low RLIMIT_NOFILE through prlimit(1)), a pending /metrics scrape and pending
// streams neither spin the daemon nor flood its log. Real processes on 127.0.0.1, kernel-picked
// ports. Strangers that announce a huge first message and stream megabytes of it are closed at
// its length prefix, before anything of it is buffered.
#include <gtest/gtest.h>
#include <netinet/in.h>
#include <sys/socket.h>
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <csignal>
#include <filesystem>
#include <fstream>
#include <memory>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include <fmt/format.h>

#include "compositord_harness.h"
#include "metawall/wall/from_wall_file.h"
#include "metawall/wall/geometry.h"
#include "run_program.h"

namespace metawall::testing {
namespace {

namespace fs = std::filesystem;
using namespace std::chrono_literals;

// User plus system CPU time of process `pid` in seconds (/proc/PID/stat), or -1.
double cpuSecondsOf(pid_t pid) {
  std::ifstream in(fmt::format("/proc/{}/stat", pid));
  std::string all((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  const size_t paren = all.rfind(')');
  if (paren == std::string::npos) return -1;
  std::istringstream fields(all.substr(paren + 2));
  std::string field;
  // After the command: state (3) ... utime (14) and stime (15).
  unsigned long long utime = 0, stime = 0;
  for (int i = 3; i <= 15 && fields >> field; ++i) {
    if (i == 14) utime = std::stoull(field);
    if (i == 15) stime = std::stoull(field);
  }
  return static_cast<double>(utime + stime) / static_cast<double>(sysconf(_SC_CLK_TCK));
}

size_t countLines(const std::string& text) {
  return static_cast<size_t>(std::count(text.begin(), text.end(), '\n'));
}

// The placements of the test wall's three renderers (a 3×3 wall of 64×48 tiles, one level each).
FakeRenderer::Options rendererOptions(uint32_t id) {
  FakeRenderer::Options o;
  o.id = id;
  o.level = id;
  const pixels::ViewportPlacement placements[] = {{64, 48, 1}, {32, 24, 2}, {0, 0, 3}};
  o.placement = placements[id];
  o.depth = 100 * (id + 1);
  o.frame_pause = 10ms;
  return o;
}

std::vector<wall::Rect> allTiles(const v1::WallFile& w) {
  const auto g = wall::geometryOf(w);
  std::vector<wall::Rect> rects;
  for (int row = 0; row < g.rows; ++row) {
    for (int col = 0; col < g.columns; ++col) rects.push_back(g.tileRect(col, row));
  }
  return rects;
}

// One compositor owning the whole wall, with /metrics, running until stopped; `prefix` goes
// before the program (prlimit).
struct Compositor {
  explicit Compositor(std::vector<std::string> extra, std::vector<std::string> prefix = {}) {
    wall = writeTestWall(TestWallSpec{}, dir.path(), &wall_path);
    key = writeTestStreamKey(dir.path() / "stream.key");
    std::vector<std::string> argv = std::move(prefix);
    for (const std::string& a :
         {compositordPath(), std::string("--stream-key"), (dir.path() / "stream.key").string(),
          std::string("--wall"), wall_path.string(), std::string("--id"), std::string("0"),
          std::string("--listen"), std::string("127.0.0.1:0"), std::string("--metrics"),
          std::string("127.0.0.1:0"), std::string("--port-file"), (dir.path() / "ports").string(),
          std::string("--stats"), stats().string(), std::string("--start-wait-ms"),
          std::string("5000")}) {
      argv.push_back(a);
    }
    argv.insert(argv.end(), extra.begin(), extra.end());
    process = std::make_unique<DaemonProcess>(argv, dir.path() / "compositord.log");
    if (auto p = waitForPortFile(dir.path() / "ports", 5s)) ports = *p;
  }
  fs::path stats() const { return dir.path() / "stats.jsonl"; }
  std::unique_ptr<FakeRenderer> renderer(uint32_t id) {
    auto o = rendererOptions(id);
    o.key = key;
    return std::make_unique<FakeRenderer>(wall, std::vector<uint16_t>{ports.listen},
                                          std::vector<std::vector<wall::Rect>>{allTiles(wall)},
                                          std::move(o));
  }
  double metric(const std::string& sample) {
    return metricValue(fetchMetrics(ports.metrics), sample);
  }

  TempDir dir;
  fs::path wall_path;
  v1::WallFile wall;
  std::shared_ptr<const auth::StreamKey> key;
  std::unique_ptr<DaemonProcess> process;
  Ports ports;
};

// Strangers that connect and then say nothing, or announce a handshake message and stop
// halfway, as a client pinning sockets and buffers would.
std::vector<std::unique_ptr<TestStream>> strangers(uint16_t port, int n) {
  std::vector<std::unique_ptr<TestStream>> out;
  for (int i = 0; i < n; ++i) {
    auto s = TestStream::connect(port);
    if (!s) break;
    if (i % 2 == 1) s->sendRaw(std::string("\x00\x10\x00\x00", 4) + std::string(2000, 'x'));
    out.push_back(std::move(s));
  }
  return out;
}

size_t closedWithin(std::vector<std::unique_ptr<TestStream>>& streams,
                    std::chrono::milliseconds timeout) {
  size_t closed = 0;
  for (auto& s : streams) {
    if (s->waitClosed(closed == 0 ? timeout : 50ms)) ++closed;
  }
  return closed;
}

TEST(CompositordBoundsTest, StrangersBeyondTheUnprovenCapAreRefusedWhileRenderersGoOn) {
  Compositor c({"--max-unproven-streams", "16"});
  ASSERT_NE(c.ports.listen, 0) << c.process->log();
  auto r0 = c.renderer(0);
  auto r1 = c.renderer(1);
  auto r2 = c.renderer(2);
  ASSERT_TRUE(waitForLines(c.stats(), 5, 10s)) << c.process->log();
  const long rss_before = vmRssKb(c.process->pid());
  ASSERT_GT(rss_before, 0);

  // 300 strangers at once: 16 are held (until the handshake timeout), the rest refused.
  auto flood = strangers(c.ports.listen, 300);
  ASSERT_EQ(flood.size(), 300u);
  std::this_thread::sleep_for(500ms);
  const std::string metrics = fetchMetrics(c.ports.metrics);
  EXPECT_EQ(metricValue(metrics, "metawall_connections_refused_total{reason=\"unproven_cap\"}"),
            284)
      << metrics;
  EXPECT_EQ(metricValue(metrics, "metawall_compositor_unproven_streams"), 16) << metrics;
  EXPECT_EQ(metricValue(metrics, "metawall_compositor_connected_renderers"), 3) << metrics;
  // The refused ones learn of it at once.
  std::vector<std::unique_ptr<TestStream>> refused(std::make_move_iterator(flood.begin() + 16),
                                                   std::make_move_iterator(flood.end()));
  EXPECT_EQ(closedWithin(refused, 1000ms), 284u);

  // Frames go on meanwhile, no renderer is dropped (none is a slow reader), and the memory stays
  // where it was.
  const size_t presented = readLines(c.stats()).size();
  ASSERT_TRUE(waitForLines(c.stats(), presented + 10, 5s)) << c.process->log();
  const long rss_after = vmRssKb(c.process->pid());
  EXPECT_LT(rss_after - rss_before, 16 * 1024) << rss_before << " kB before, " << rss_after;
  const std::string later = fetchMetrics(c.ports.metrics);
  EXPECT_EQ(metricValue(later, "metawall_streams_closed_total{reason=\"slow_reader\"}"), 0);
  EXPECT_EQ(metricValue(later, "metawall_compositor_connected_renderers"), 3) << later;
  // The log says it, rate-limited: not a line per refusal.
  const std::string log = c.process->log();
  EXPECT_NE(log.find("have not proved themselves are held, the cap"), std::string::npos) << log;
  EXPECT_LT(countLines(log), 100u) << log;
  EXPECT_EQ(c.process->stop(SIGTERM, 5s), 0) << c.process->log();
}

TEST(CompositordBoundsTest, StreamsBeyondTheTotalCapAreClosedAtTheAccept) {
  // Room for the three renderers and 7 more: with 64 unproven allowed, the listener's cap is
  // the one that refuses.
  Compositor c({"--max-streams", "10"});
  ASSERT_NE(c.ports.listen, 0) << c.process->log();
  auto r0 = c.renderer(0);
  auto r1 = c.renderer(1);
  auto r2 = c.renderer(2);
  ASSERT_TRUE(waitForLines(c.stats(), 5, 10s)) << c.process->log();

  auto flood = strangers(c.ports.listen, 50);
  ASSERT_EQ(flood.size(), 50u);
  std::this_thread::sleep_for(500ms);
  const std::string metrics = fetchMetrics(c.ports.metrics);
  EXPECT_EQ(metricValue(metrics, "metawall_connections_refused_total{reason=\"connection_cap\"}"),
            43)
      << metrics;
  EXPECT_EQ(metricValue(metrics, "metawall_connections_open"), 10) << metrics;
  const size_t presented = readLines(c.stats()).size();
  ASSERT_TRUE(waitForLines(c.stats(), presented + 10, 5s)) << c.process->log();
  // Once the handshake timeout has reaped the strangers, there is room again.
  flood.clear();
  std::this_thread::sleep_for(300ms);
  auto late = strangers(c.ports.listen, 1);
  ASSERT_EQ(late.size(), 1u);
  EXPECT_FALSE(late[0]->waitClosed(300ms));
  EXPECT_EQ(c.process->stop(SIGTERM, 5s), 0) << c.process->log();
}

// 40 strangers each announce a first message of 60 MiB, before any Hello, and write as much of
// it as compositord takes for 2 s, as a client pinning memory before the handshake would. Before
// the handshake a message is at most a handshake message (4 KiB), so each stream is closed at
// its length prefix and counted as framing; nothing of the 2.4 GB announced is buffered, and the
// renderers go on compositing.
TEST(CompositordBoundsTest, StrangersAnnouncingHugeMessagesBeforeHelloAreClosedAtTheirPrefix) {
  Compositor c({});
  ASSERT_NE(c.ports.listen, 0) << c.process->log();
  auto r0 = c.renderer(0);
  auto r1 = c.renderer(1);
  auto r2 = c.renderer(2);
  ASSERT_TRUE(waitForLines(c.stats(), 5, 10s)) << c.process->log();
  const long baseline_kb = vmRssKb(c.process->pid());
  ASSERT_GT(baseline_kb, 0);

  constexpr int kStrangers = 40;
  constexpr uint32_t kAnnounced = 60u << 20;
  constexpr size_t kEach = 4u << 20;  // what each tries to write of it
  std::string prefix(4, '\0');
  for (int i = 0; i < 4; ++i) prefix[i] = static_cast<char>((kAnnounced >> (8 * i)) & 0xff);
  const std::string chunk(256 << 10, 'x');
  std::vector<std::unique_ptr<TestStream>> streams;
  for (int i = 0; i < kStrangers; ++i) {
    streams.push_back(TestStream::connect(c.ports.listen));
    ASSERT_TRUE(streams.back());
    ASSERT_TRUE(streams.back()->sendRaw(prefix));
  }
  PeakRss peak(c.process->pid());
  std::vector<size_t> written(streams.size(), 0);
  std::vector<bool> failed(streams.size(), false);
  const auto end = std::chrono::steady_clock::now() + 2s;
  while (std::chrono::steady_clock::now() < end) {
    for (size_t i = 0; i < streams.size(); ++i) {
      if (failed[i] || written[i] >= kEach) continue;
      const ssize_t n = streams[i]->sendSome(chunk);
      if (n > 0) {
        written[i] += static_cast<size_t>(n);
      } else if (n < 0) {
        failed[i] = true;  // reset by compositord
      }
    }
    std::this_thread::sleep_for(5ms);
  }
  const long during_kb = peak.stop();
  int closed = 0;
  for (auto& stream : streams) {
    closed += stream->waitClosed(3s) ? 1 : 0;
    stream->close();
  }
  size_t total_written = 0;
  for (const size_t n : written) total_written += n;
  EXPECT_EQ(closed, kStrangers);
  EXPECT_LT(during_kb - baseline_kb, 32 * 1024)
      << "VmRSS " << baseline_kb << " kB -> " << during_kb << " kB; the strangers wrote "
      << total_written << " bytes";
  const std::string metrics = fetchMetrics(c.ports.metrics);
  EXPECT_EQ(metricValue(metrics, "metawall_streams_closed_total{reason=\"framing\"}"), kStrangers)
      << metrics;
  EXPECT_EQ(metricValue(metrics, "metawall_compositor_unproven_streams"), 0) << metrics;
  EXPECT_EQ(metricValue(metrics, "metawall_compositor_connected_renderers"), 3) << metrics;
  EXPECT_EQ(metricValue(metrics, "metawall_streams_closed_total{reason=\"slow_reader\"}"), 0);

  // Frames go on, and the memory stays where it was once the strangers are gone.
  const size_t presented = readLines(c.stats()).size();
  ASSERT_TRUE(waitForLines(c.stats(), presented + 10, 5s)) << c.process->log();
  const long after_kb = vmRssKb(c.process->pid());
  EXPECT_LT(after_kb - baseline_kb, 32 * 1024)
      << "VmRSS " << baseline_kb << " kB -> " << during_kb << " kB -> " << after_kb << " kB";
  EXPECT_LT(countLines(c.process->log()), 100u) << c.process->log();
  EXPECT_EQ(c.process->stop(SIGTERM, 5s), 0) << c.process->log();
}

TEST(CompositordBoundsTest, OutOfDescriptorsAPendingScrapeNeitherSpinsNorFloodsTheLog) {
  if (!fs::exists("/usr/bin/prlimit")) GTEST_SKIP() << "prlimit is not installed";
  Compositor c({}, {"/usr/bin/prlimit", "--nofile=40:40"});
  ASSERT_NE(c.ports.listen, 0) << c.process->log();
  // More connections than the daemon has descriptors for: some wait in the listen backlog.
  auto flood = strangers(c.ports.listen, 60);
  std::this_thread::sleep_for(300ms);
  const size_t lines_before = countLines(c.process->log());

  // A scrape that cannot be accepted, for 3 s.
  std::string answer;
  std::thread scrape([&] {
    const int sock = ::socket(AF_INET, SOCK_STREAM | SOCK_CLOEXEC, 0);
    sockaddr_in addr{};
    addr.sin_family = AF_INET;
    addr.sin_port = htons(c.ports.metrics);
    addr.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
    if (::connect(sock, reinterpret_cast<sockaddr*>(&addr), sizeof(addr)) != 0) return;
    const std::string req = "GET /metrics HTTP/1.0\r\n\r\n";
    ::send(sock, req.data(), req.size(), MSG_NOSIGNAL);
    timeval tv{15, 0};
    setsockopt(sock, SOL_SOCKET, SO_RCVTIMEO, &tv, sizeof(tv));
    char chunk[8192];
    ssize_t n;
    while ((n = ::recv(sock, chunk, sizeof(chunk), 0)) > 0) answer.append(chunk, n);
    ::close(sock);
  });
  const double cpu_before = cpuSecondsOf(c.process->pid());
  const auto t0 = std::chrono::steady_clock::now();
  std::this_thread::sleep_for(3s);
  const double cpu = cpuSecondsOf(c.process->pid()) - cpu_before;
  const double wall_s =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  const size_t lines = countLines(c.process->log()) - lines_before;
  EXPECT_LT(cpu, 0.1 * wall_s) << "the daemon spins: " << cpu << " s of CPU in " << wall_s << " s";
  // A few lines a second at most (rate-limited), not one per failed accept.
  EXPECT_LT(lines, 60u) << c.process->log();
  EXPECT_TRUE(c.process->running());

  // The strangers go (closed by the handshake timeout or by the test), and the waiting scrape is
  // answered, counting what happened.
  flood.clear();
  scrape.join();
  EXPECT_TRUE(answer.starts_with("HTTP/1.1 200")) << answer;
  EXPECT_GE(metricValue(answer, "metawall_metrics_http_rejected_total{reason=\"no_descriptors\"}"),
            1)
      << answer;
  EXPECT_GE(metricValue(answer, "metawall_connections_refused_total{reason=\"no_descriptors\"}"), 1)
      << answer;
  EXPECT_EQ(c.process->stop(SIGTERM, 5s), 0) << c.process->log();
}

}  // namespace
}  // namespace metawall::testing

// metawall-compositord as real processes on 127.0.0.1: fake renderers send real
// fragments; the daemon's PNGs, movie, stats lines and /metrics are checked, and the stream
// handshake is tried as an outsider would (no key, a wrong key, a replay, a second stream, an
// old protocol, a fake master). Every port is picked by the kernel (--listen 127.0.0.1:0 and
// --port-file); every process is killed at the end.
#include <gtest/gtest.h>

#include <atomic>
#include <csignal>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <mutex>
#include <optional>
#include <string>
#include <thread>
#include <vector>

#include <fmt/format.h>
#include <google/protobuf/util/json_util.h>

#include "compositord_harness.h"
#include "metawall/scanout/png_io.h"
#include "metawall/scanout/png_tile_sink.h"
#include "metawall/scanout/stitched_wall_sink.h"
#include "metawall/v1/frame_stats.pb.h"
#include "metawall/wall/from_wall_file.h"
#include "metawall/wall/wall_file.h"
#include "run_program.h"

namespace metawall::testing {
namespace {

namespace fs = std::filesystem;
using namespace std::chrono_literals;

// One stats line, read as the launcher reads it (frame_stats.proto in the JSON mapping); a line
// that is not one fails the test.
v1::FrameStats parseLine(const std::string& line) {
  v1::FrameStats m;
  const auto status = google::protobuf::util::JsonStringToMessage(line, &m);
  EXPECT_TRUE(status.ok()) << status.ToString() << "\n" << line;
  return m;
}

// The fields of one stats line that the tests look at.
struct StatsLine {
  uint64_t frame = 0;
  bool degraded = false;
  std::vector<uint32_t> missing;
  int64_t skew_us = 0;
  uint64_t release_time_us = 0;
};

StatsLine parseStats(const std::string& line) {
  const v1::FrameStats m = parseLine(line);
  return {m.frame(),
          m.degraded(),
          {m.missing_renderers().begin(), m.missing_renderers().end()},
          m.skew_us(),
          m.release_time_us()};
}

std::vector<StatsLine> readStats(const fs::path& path) {
  std::vector<StatsLine> out;
  for (const auto& l : readLines(path)) out.push_back(parseStats(l));
  return out;
}

// The pyramid of the 3×3 wall of 64×48 tiles (192×144 wall pixels): level 0 at (64, 48) s=1
// over the centre tile, level 1 at (32, 24) s=2, level 2 at (0, 0) s=3 over the whole wall with
// vacant holes that show the background.
constexpr uint32_t kBackgroundRgb = 0x102030;
FakeRenderer::Options levelOptions(uint32_t renderer) {
  FakeRenderer::Options o;
  o.id = renderer;
  o.level = renderer;
  switch (renderer) {
    case 0:
      o.placement = {64, 48, 1};
      o.depth = 100;
      break;
    case 1:
      o.placement = {32, 24, 2};
      o.depth = 200;
      break;
    default:
      o.placement = {0, 0, 3};
      o.depth = 300;
      o.holes = true;
      break;
  }
  return o;
}

// What the foveated wall shows at wall pixel (x, y): the finest level that covers it.
uint32_t expectedFoveated(int x, int y) {
  if (x >= 64 && x < 128 && y >= 48 && y < 96) return syntheticColour(0, x - 64, y - 48);
  if (x >= 32 && x < 160 && y >= 24 && y < 120)
    return syntheticColour(1, (x - 32) / 2, (y - 24) / 2);
  const int i = x / 3, j = y / 3;
  if ((i + 2 * j) % 7 == 0) {
    return pixels::packRgba(kBackgroundRgb >> 16, (kBackgroundRgb >> 8) & 0xFF,
                            kBackgroundRgb & 0xFF);
  }
  return syntheticColour(2, i, j);
}

std::vector<wall::Rect> allTiles(const v1::WallFile& w) {
  const auto g = wall::geometryOf(w);
  std::vector<wall::Rect> rects;
  for (int row = 0; row < g.rows; ++row) {
    for (int col = 0; col < g.columns; ++col) rects.push_back(g.tileRect(col, row));
  }
  return rects;
}

// One compositor owning the whole wall, started in the background.
class SingleCompositor {
 public:
  // `extra(dir)`: more flags, given the test's directory.
  SingleCompositor(const TestWallSpec& spec,
                   const std::function<std::vector<std::string>(const fs::path&)>& extra,
                   std::vector<std::string> env = {}) {
    wall = writeTestWall(spec, dir.path(), &wall_path);
    key = writeTestStreamKey(key_path());
    std::vector<std::string> argv = {compositordPath(),
                                     "--stream-key",
                                     key_path().string(),
                                     "--wall",
                                     wall_path.string(),
                                     "--id",
                                     "0",
                                     "--listen",
                                     "127.0.0.1:0",
                                     "--port-file",
                                     (dir.path() / "ports").string(),
                                     "--stats",
                                     stats().string()};
    const auto more = extra(dir.path());
    argv.insert(argv.end(), more.begin(), more.end());
    process = std::make_unique<DaemonProcess>(argv, dir.path() / "compositord.log", env);
    auto p = waitForPortFile(dir.path() / "ports", 5s);
    if (p) ports = *p;
  }
  fs::path stats() const { return dir.path() / "stats.jsonl"; }
  fs::path key_path() const { return dir.path() / "stream.key"; }
  // A fake renderer that proves itself with the wall's key (unless `o` brings another).
  std::unique_ptr<FakeRenderer> renderer(FakeRenderer::Options o) {
    if (!o.key) o.key = key;
    return std::make_unique<FakeRenderer>(wall, std::vector<uint16_t>{ports.listen},
                                          std::vector<std::vector<wall::Rect>>{allTiles(wall)},
                                          std::move(o));
  }

  TempDir dir;
  fs::path wall_path;
  v1::WallFile wall;
  std::shared_ptr<const auth::StreamKey> key;
  std::unique_ptr<DaemonProcess> process;
  Ports ports;
};

void expectFoveatedImage(const scanout::Image& img, int origin_x, int origin_y,
                         const std::string& what) {
  int bad = 0;
  for (int y = 0; y < img.height && bad < 5; ++y) {
    for (int x = 0; x < img.width && bad < 5; ++x) {
      const uint32_t want = expectedFoveated(origin_x + x, origin_y + y);
      if (img.pixel(x, y) != want) {
        ADD_FAILURE() << what << ": pixel (" << x << ", " << y << ") is " << std::hex
                      << img.pixel(x, y) << ", expected " << want;
        ++bad;
      }
    }
  }
}

TEST(CompositordTest, CompositesAllLevelsIntoTheFoveatedImage) {
  SingleCompositor c(TestWallSpec{}, [](const fs::path& d) {
    return std::vector<std::string>{"--frames",        "2",
                                    "--out",           "png:" + d.string(),
                                    "--out",           "wall:" + d.string(),
                                    "--start-wait-ms", "5000",
                                    "--threads",       "2"};
  });
  ASSERT_NE(c.ports.listen, 0) << c.process->log();
  auto r0 = c.renderer(levelOptions(0));
  auto r1 = c.renderer(levelOptions(1));
  auto r2 = c.renderer(levelOptions(2));
  ASSERT_EQ(c.process->wait(10s), 0) << c.process->log();

  const auto geometry = wall::geometryOf(c.wall);
  for (uint64_t frame = 1; frame <= 2; ++frame) {
    for (int row = 0; row < 3; ++row) {
      for (int col = 0; col < 3; ++col) {
        const auto path = scanout::tileFramePath(c.dir.path(), col, row, frame);
        auto img = scanout::readPng(path);
        ASSERT_TRUE(img.ok()) << img.error().message();
        ASSERT_EQ(img->width, 64);
        ASSERT_EQ(img->height, 48);
        const auto rect = geometry.tileRect(col, row);
        expectFoveatedImage(*img, rect.x, rect.y, path.string());
      }
    }
    auto stitched = scanout::readPng(scanout::wallFramePath(c.dir.path(), frame));
    ASSERT_TRUE(stitched.ok()) << stitched.error().message();
    ASSERT_EQ(stitched->width, 192);
    ASSERT_EQ(stitched->height, 144);
    expectFoveatedImage(*stitched, 0, 0, "stitched frame");
  }
  const auto stats = readStats(c.stats());
  ASSERT_EQ(stats.size(), 2u);
  for (size_t i = 0; i < stats.size(); ++i) {
    EXPECT_EQ(stats[i].frame, i + 1);
    EXPECT_FALSE(stats[i].degraded);
    EXPECT_TRUE(stats[i].missing.empty());
  }
  const auto lines = readLines(c.stats());
  EXPECT_NE(lines[0].find("\"renderers\":[{\"id\":0,\"level\":0,\"render_us\":1000"),
            std::string::npos)
      << lines[0];
}

TEST(CompositordTest, MovieHoldsEveryFrameAndSigtermStopsCleanly) {
  if (!fs::exists("/usr/bin/ffprobe")) GTEST_SKIP() << "ffprobe is not installed";
  SingleCompositor c(TestWallSpec{}, [](const fs::path& d) {
    return std::vector<std::string>{"--out", "movie:" + (d / "wall.mp4").string(),
                                    "--start-wait-ms", "5000"};
  });
  ASSERT_NE(c.ports.listen, 0) << c.process->log();
  auto r0 = c.renderer(levelOptions(0));
  auto r1 = c.renderer(levelOptions(1));
  auto r2 = c.renderer(levelOptions(2));
  ASSERT_TRUE(waitForLines(c.stats(), 5, 10s)) << c.process->log();
  ASSERT_EQ(c.process->stop(SIGTERM, 10s), 0) << c.process->log();
  const size_t presented = readLines(c.stats()).size();
  const auto probe =
      runProgram({"/usr/bin/ffprobe", "-v", "error", "-count_frames", "-select_streams", "v:0",
                  "-show_entries", "stream=width,height,nb_read_frames", "-of", "csv=p=0",
                  (c.dir.path() / "wall.mp4").string()},
                 20.0);
  ASSERT_EQ(probe.exit_code, 0) << probe.err;
  EXPECT_EQ(probe.out, fmt::format("192,144,{}\n", presented));
}

TEST(CompositordTest, MissingRendererYieldsDegradedFrameOnTime) {
  constexpr int kDeadlineMs = 300;
  SingleCompositor c(TestWallSpec{}, [](const fs::path&) {
    return std::vector<std::string>{
        "--frames", "2", "--start-wait-ms", "100", "--deadline-ms", std::to_string(kDeadlineMs)};
  });
  ASSERT_NE(c.ports.listen, 0) << c.process->log();
  auto r0 = c.renderer(levelOptions(0));
  auto r1 = c.renderer(levelOptions(1));  // renderer 2 never comes
  ASSERT_EQ(c.process->wait(10s), 0) << c.process->log();
  const auto stats = readStats(c.stats());
  const auto deadlines = r0->deadlines();
  ASSERT_EQ(stats.size(), 2u);
  for (const auto& s : stats) {
    EXPECT_TRUE(s.degraded) << "frame " << s.frame;
    EXPECT_EQ(s.missing, std::vector<uint32_t>{2}) << "frame " << s.frame;
    ASSERT_TRUE(deadlines.contains(s.frame));
    const int64_t late_us =
        static_cast<int64_t>(s.release_time_us) - static_cast<int64_t>(deadlines.at(s.frame));
    EXPECT_GE(late_us, -5000) << "frame " << s.frame << " did not wait for its deadline";
    EXPECT_LE(late_us, 250000) << "frame " << s.frame << " came too late after its deadline";
  }
}

TEST(CompositordTest, GarbageOnOneStreamClosesOnlyThatStream) {
  SingleCompositor c(TestWallSpec{}, [](const fs::path&) {
    return std::vector<std::string>{"--start-wait-ms", "5000",       "--deadline-ms", "5000",
                                    "--metrics",       "127.0.0.1:0"};
  });
  ASSERT_NE(c.ports.listen, 0) << c.process->log();
  const uint64_t fp = wall::wallFingerprint(c.wall);

  // Streams that must be closed: raw garbage (a huge length prefix), a frame that is no
  // message, a Hello of another wall (refused by the handshake).
  auto garbage = TestStream::connect(c.ports.listen);
  ASSERT_TRUE(garbage->sendRaw("GET / HTTP/1.1\r\nHost: x\r\n\r\n"));
  auto unparseable = TestStream::connect(c.ports.listen);
  ASSERT_TRUE(unparseable->sendRaw(std::string("\x08\x00\x00\x00", 4) + std::string(8, '\xff')));
  auto stranger = TestStream::connect(c.ports.listen);
  ASSERT_TRUE(stranger->send(helloMessage(v1::Hello::RENDERER, 2, fp ^ 1)));
  EXPECT_TRUE(garbage->waitClosed(3s));
  EXPECT_TRUE(unparseable->waitClosed(3s));
  EXPECT_TRUE(stranger->waitClosed(3s));

  // Renderer 2 proves itself properly, then sends a run past the tile.
  auto r0 = c.renderer(levelOptions(0));
  auto r1 = c.renderer(levelOptions(1));
  auto bad = connectProven(c.ports.listen, *c.key, fp, {v1::Hello::RENDERER, 2});
  ASSERT_TRUE(bad) << c.process->log();
  auto grant = bad->receive(5s);
  ASSERT_TRUE(grant && grant->has_grant()) << c.process->log();
  v1::StreamMessage m;
  auto* f = m.mutable_fragment();
  f->set_frame(grant->grant().frame());
  f->set_renderer_id(2);
  f->set_scale(3);
  f->set_width(64);
  f->set_height(48);
  auto* run = f->add_runs();
  run->set_y(10);
  run->set_x(60);
  run->set_rgba(std::string(4 * 8, '\x7f'));  // 8 pixels from x = 60: past the 64-pixel width
  run->set_depth(std::string(4 * 8, '\0'));
  ASSERT_TRUE(bad->send(m));
  EXPECT_TRUE(bad->waitClosed(3s));

  // Frames go on without waiting for renderer 2's 5 s deadline.
  ASSERT_TRUE(waitForLines(c.stats(), 8, 4s)) << c.process->log();
  const std::string metrics = fetchMetrics(c.ports.metrics);
  auto closed = [&](const char* reason) {
    return metricValue(metrics,
                       fmt::format("metawall_streams_closed_total{{reason=\"{}\"}}", reason));
  };
  EXPECT_GE(closed("framing"), 1) << metrics;
  EXPECT_GE(closed("unparseable"), 1) << metrics;
  EXPECT_GE(closed("wall"), 1) << metrics;
  EXPECT_EQ(metricValue(metrics, "metawall_auth_failures_total{reason=\"wall\"}"), 1) << metrics;
  EXPECT_GE(closed("bad_fragment"), 1) << metrics;
  EXPECT_GE(
      metricValue(metrics, "metawall_compositor_input_dropped_total{reason=\"bad_fragment\"}"), 1);
  EXPECT_GE(metricValue(metrics, "metawall_compositor_frames_composited_total"), 8);
  EXPECT_EQ(metricValue(metrics, "metawall_compositor_connected_renderers"), 2);
  EXPECT_GT(metricValue(metrics, "metawall_compositor_bytes_received_total"), 0);
  EXPECT_NE(metrics.find("metawall_compositor_composite_seconds_bucket"), std::string::npos);
  EXPECT_NE(metrics.find("metawall_compositor_swap_skew_seconds_count"), std::string::npos);
  // Frames after the drop lack renderer 2's part: degraded, and it is named.
  const auto stats = readStats(c.stats());
  EXPECT_EQ(stats.back().missing, std::vector<uint32_t>{2});
  EXPECT_EQ(c.process->stop(SIGTERM, 5s), 0) << c.process->log();
}

TEST(CompositordTest, LateFragmentIsCountedAndARendererRejoins) {
  SingleCompositor c(TestWallSpec{}, [](const fs::path&) {
    return std::vector<std::string>{"--renderers",   "0,2", "--start-wait-ms", "5000",
                                    "--deadline-ms", "250", "--metrics",       "127.0.0.1:0"};
  });
  ASSERT_NE(c.ports.listen, 0) << c.process->log();
  auto r0 = c.renderer(levelOptions(0));
  auto o2 = levelOptions(2);
  o2.should_send = [](uint64_t frame) { return frame != 1; };
  o2.late_frames = [](uint64_t frame) {
    return frame == 3 ? std::vector<uint64_t>{1} : std::vector<uint64_t>{};
  };
  auto r2 = c.renderer(o2);
  ASSERT_TRUE(waitForLines(c.stats(), 4, 5s)) << c.process->log();
  auto stats = readStats(c.stats());
  EXPECT_TRUE(stats[0].degraded);
  EXPECT_EQ(stats[0].missing, std::vector<uint32_t>{2});
  EXPECT_FALSE(stats[1].degraded);
  std::string metrics = fetchMetrics(c.ports.metrics);
  EXPECT_EQ(metricValue(metrics, "metawall_compositor_input_dropped_total{reason=\"late\"}"), 1)
      << metrics;

  // Renderer 2 goes away: frames go on at once (deadline 250 ms, 6 frames well within 1 s).
  r2.reset();
  const size_t before = readLines(c.stats()).size();
  ASSERT_TRUE(waitForLines(c.stats(), before + 6, 1s)) << c.process->log();
  stats = readStats(c.stats());
  EXPECT_TRUE(stats.back().degraded);
  EXPECT_EQ(stats.back().missing, std::vector<uint32_t>{2});

  // It comes back and takes part again: frames complete without it missing.
  r2 = c.renderer(levelOptions(2));
  const auto end = std::chrono::steady_clock::now() + 5s;
  bool whole = false;
  while (!whole && std::chrono::steady_clock::now() < end) {
    std::this_thread::sleep_for(50ms);
    stats = readStats(c.stats());
    whole = stats.size() >= 3 && !stats.back().degraded && !stats[stats.size() - 2].degraded;
  }
  EXPECT_TRUE(whole) << c.process->log();
  EXPECT_EQ(c.process->stop(SIGTERM, 5s), 0) << c.process->log();
}

// A master that restarted numbers its frames after every frame its peers saw (Hello.last_frame):
// before its first grant, and past a larger one that joins later, so numbers never repeat.
TEST(CompositordTest, GrantsNumberFramesAfterTheNewestFrameItsPeersSaw) {
  SingleCompositor c(TestWallSpec{}, [](const fs::path&) {
    return std::vector<std::string>{"--renderers", "0,1",           "--start-wait-ms",
                                    "5000",        "--deadline-ms", "250"};
  });
  ASSERT_NE(c.ports.listen, 0) << c.process->log();
  const uint64_t fp = wall::wallFingerprint(c.wall);
  // A renderer's stream that proved itself, having seen frames up to `last_frame`.
  auto renderer = [&](uint32_t id, uint64_t last_frame) {
    return connectProven(c.ports.listen, *c.key, fp, {v1::Hello::RENDERER, id},
                         {v1::Hello::COMPOSITOR, 0}, last_frame);
  };
  // The next grant on `s` within `timeout` (0: none).
  auto nextGrant = [](TestStream& s, std::chrono::milliseconds timeout) -> uint64_t {
    const auto end = std::chrono::steady_clock::now() + timeout;
    while (std::chrono::steady_clock::now() < end) {
      auto m = s.receive(100ms);
      if (m && m->has_grant()) return m->grant().frame();
      if (s.closed()) return 0;
    }
    return 0;
  };

  // A claim beyond the largest frame number is refused, and moves nothing.
  auto bad = TestStream::connect(c.ports.listen);
  ASSERT_TRUE(bad);
  const HandshakeRecord refused = shakeHands(*bad, *c.key, fp, {v1::Hello::RENDERER, 1},
                                             {v1::Hello::COMPOSITOR, 0}, (uint64_t{1} << 53) + 1);
  EXPECT_EQ(refused.error,
            fmt::format("refused: last frame {} is above the largest frame number {}",
                        (uint64_t{1} << 53) + 1, uint64_t{1} << 53));
  EXPECT_TRUE(bad->waitClosed(5s)) << c.process->log();

  auto r0 = renderer(0, 700);
  auto r1 = renderer(1, 650);
  ASSERT_TRUE(r0 && r1) << c.process->log();
  // Everyone is there: the first grant follows the largest frame seen.
  EXPECT_EQ(nextGrant(*r0, 5s), 701u) << c.process->log();

  // Renderer 1 comes back having seen frame 900 (another master numbered it): the frames in
  // flight finish on their deadlines, then the grants jump past it.
  r1->close();
  r1 = renderer(1, 900);
  ASSERT_TRUE(r1) << c.process->log();
  std::vector<uint64_t> grants;
  while (grants.empty() || grants.back() <= 900) {
    const uint64_t g = nextGrant(*r0, 10s);
    ASSERT_NE(g, 0u) << "no grant past frame 900; got " << fmt::format("{}", fmt::join(grants, ","))
                     << "\n"
                     << c.process->log();
    grants.push_back(g);
  }
  EXPECT_EQ(grants.back(), 901u);
  for (size_t i = 0; i + 1 < grants.size(); ++i) {
    EXPECT_LT(grants[i], grants[i + 1]);
    EXPECT_LT(grants[i], 710u) << "only the frames in flight before the jump";
  }
  // The stats lines follow: every number above 700, increasing, 901 among them.
  ASSERT_TRUE(waitForLines(c.stats(), 3, 10s)) << c.process->log();
  const auto end = std::chrono::steady_clock::now() + 10s;
  std::vector<StatsLine> stats;
  while (std::chrono::steady_clock::now() < end) {
    stats = readStats(c.stats());
    if (!stats.empty() && stats.back().frame >= 901) break;
    std::this_thread::sleep_for(50ms);
  }
  ASSERT_FALSE(stats.empty());
  EXPECT_EQ(stats.front().frame, 701u);
  EXPECT_GE(stats.back().frame, 901u) << c.process->log();
  for (size_t i = 0; i + 1 < stats.size(); ++i) EXPECT_LT(stats[i].frame, stats[i + 1].frame);
  EXPECT_EQ(c.process->stop(SIGTERM, 5s), 0) << c.process->log();
}

TEST(CompositordTest, SwapBarrierAcrossNineCompositorProcesses) {
  TempDir dir;
  TestWallSpec spec;
  spec.tile_w = 32;
  spec.tile_h = 24;
  spec.scales = {3};
  spec.renderers = 1;
  for (int row = 0; row < 3; ++row) {
    for (int col = 0; col < 3; ++col) spec.compositors.push_back({{col, row}});
  }
  fs::path wall_path;
  const auto w = writeTestWall(spec, dir.path(), &wall_path);
  ASSERT_EQ(w.compositors_size(), 9);
  const auto geometry = wall::geometryOf(w);
  constexpr int kFrames = 5;
  const auto key = writeTestStreamKey(dir.path() / "stream.key");
  ASSERT_TRUE(key);

  auto start = [&](int id, const std::string& master) {
    std::vector<std::string> argv = {compositordPath(),
                                     "--stream-key",
                                     (dir.path() / "stream.key").string(),
                                     "--wall",
                                     wall_path.string(),
                                     "--id",
                                     std::to_string(id),
                                     "--listen",
                                     "127.0.0.1:0",
                                     "--port-file",
                                     (dir.path() / fmt::format("ports{}", id)).string(),
                                     "--stats",
                                     (dir.path() / fmt::format("stats{}.jsonl", id)).string(),
                                     "--frames",
                                     std::to_string(kFrames),
                                     "--out",
                                     "png:" + dir.path().string(),
                                     "--start-wait-ms",
                                     "8000"};
    if (!master.empty()) {
      argv.push_back("--master");
      argv.push_back(master);
    }
    return std::make_unique<DaemonProcess>(argv, dir.path() / fmt::format("log{}", id));
  };
  std::vector<std::unique_ptr<DaemonProcess>> procs;
  procs.push_back(start(0, ""));
  auto master_ports = waitForPortFile(dir.path() / "ports0", 5s);
  ASSERT_TRUE(master_ports) << procs[0]->log();
  std::vector<uint16_t> ports = {master_ports->listen};
  for (int id = 1; id < 9; ++id) {
    procs.push_back(start(id, fmt::format("127.0.0.1:{}", master_ports->listen)));
  }
  for (int id = 1; id < 9; ++id) {
    auto p = waitForPortFile(dir.path() / fmt::format("ports{}", id), 5s);
    ASSERT_TRUE(p) << procs[id]->log();
    ports.push_back(p->listen);
  }
  std::vector<std::vector<wall::Rect>> tiles;
  for (int id = 0; id < 9; ++id) tiles.push_back({geometry.tileRect(id % 3, id / 3)});
  FakeRenderer::Options o;
  o.key = key;
  o.placement = {0, 0, 3};
  o.holes = true;
  FakeRenderer renderer(w, ports, tiles, o);
  for (int id = 0; id < 9; ++id) {
    EXPECT_EQ(procs[id]->wait(15s), 0) << "compositor " << id << ":\n" << procs[id]->log();
  }

  // Every frame presented by all nine, released in order, the same release for all.
  std::vector<std::vector<StatsLine>> stats;
  for (int id = 0; id < 9; ++id) {
    stats.push_back(readStats(dir.path() / fmt::format("stats{}.jsonl", id)));
    ASSERT_EQ(stats[id].size(), static_cast<size_t>(kFrames)) << "compositor " << id;
  }
  int64_t worst_spread = 0;
  for (int f = 0; f < kFrames; ++f) {
    int64_t lo = INT64_MAX, hi = INT64_MIN;
    for (int id = 0; id < 9; ++id) {
      EXPECT_EQ(stats[id][f].frame, static_cast<uint64_t>(f + 1));
      EXPECT_EQ(stats[id][f].release_time_us, stats[0][f].release_time_us);
      EXPECT_FALSE(stats[id][f].degraded);
      lo = std::min(lo, stats[id][f].skew_us);
      hi = std::max(hi, stats[id][f].skew_us);
    }
    if (f > 0) {
      EXPECT_GT(stats[0][f].release_time_us, stats[0][f - 1].release_time_us);
    }
    worst_spread = std::max(worst_spread, hi - lo);
  }
  std::printf("swap skew spread across 9 compositors: worst %lld us over %d frames\n",
              static_cast<long long>(worst_spread), kFrames);
  EXPECT_LT(worst_spread, 500000);

  // The tiles stitch into the expected wall: renderer 0's picture magnified 3×, holes showing
  // the background.
  for (uint64_t frame = 1; frame <= kFrames; ++frame) {
    ASSERT_TRUE(scanout::StitchedWallSink::stitchFromTileDir(dir.path(), geometry, frame).ok());
    auto img = scanout::readPng(scanout::wallFramePath(dir.path(), frame));
    ASSERT_TRUE(img.ok()) << img.error().message();
    ASSERT_EQ(img->width, 96);
    ASSERT_EQ(img->height, 72);
    int bad = 0;
    for (int y = 0; y < img->height; ++y) {
      for (int x = 0; x < img->width; ++x) {
        const int i = x / 3, j = y / 3;
        const uint32_t want = (i + 2 * j) % 7 == 0 ? pixels::packRgba(kBackgroundRgb >> 16,
                                                                      (kBackgroundRgb >> 8) & 0xFF,
                                                                      kBackgroundRgb & 0xFF)
                                                   : syntheticColour(0, i, j);
        bad += img->pixel(x, y) != want;
      }
    }
    EXPECT_EQ(bad, 0) << "frame " << frame;
  }
}

TEST(CompositordTest, BarrierGoesOnWithoutALostCompositorAndTakesItBack) {
  TempDir dir;
  TestWallSpec spec;
  spec.columns = 3;
  spec.rows = 1;
  spec.tile_w = 32;
  spec.tile_h = 24;
  spec.scales = {3};
  spec.renderers = 1;
  spec.deadline_ms = 300;
  spec.compositors = {{{0, 0}}, {{1, 0}}, {{2, 0}}};
  fs::path wall_path;
  const auto w = writeTestWall(spec, dir.path(), &wall_path);
  const auto geometry = wall::geometryOf(w);
  auto stats = [&](int id, int run) {
    return dir.path() / fmt::format("stats{}-{}.jsonl", id, run);
  };
  const auto key = writeTestStreamKey(dir.path() / "stream.key");
  ASSERT_TRUE(key);
  auto start = [&](int id, int run, const std::string& listen, const std::string& master) {
    std::vector<std::string> argv = {compositordPath(),
                                     "--stream-key",
                                     (dir.path() / "stream.key").string(),
                                     "--wall",
                                     wall_path.string(),
                                     "--id",
                                     std::to_string(id),
                                     "--listen",
                                     listen,
                                     "--port-file",
                                     (dir.path() / fmt::format("ports{}-{}", id, run)).string(),
                                     "--stats",
                                     stats(id, run).string(),
                                     "--start-wait-ms",
                                     "5000"};
    if (!master.empty()) {
      argv.push_back("--master");
      argv.push_back(master);
    }
    return std::make_unique<DaemonProcess>(argv, dir.path() / fmt::format("log{}-{}", id, run));
  };
  auto master = start(0, 0, "127.0.0.1:0", "");
  auto mp = waitForPortFile(dir.path() / "ports0-0", 5s);
  ASSERT_TRUE(mp) << master->log();
  const std::string master_addr = fmt::format("127.0.0.1:{}", mp->listen);
  auto c1 = start(1, 0, "127.0.0.1:0", master_addr);
  auto c2 = start(2, 0, "127.0.0.1:0", master_addr);
  auto p1 = waitForPortFile(dir.path() / "ports1-0", 5s);
  auto p2 = waitForPortFile(dir.path() / "ports2-0", 5s);
  ASSERT_TRUE(p1 && p2);
  FakeRenderer::Options o;
  o.key = key;
  o.placement = {0, 0, 3};
  o.frame_pause = 2ms;
  FakeRenderer renderer(
      w, {mp->listen, p1->listen, p2->listen},
      {{geometry.tileRect(0, 0)}, {geometry.tileRect(1, 0)}, {geometry.tileRect(2, 0)}}, o);
  ASSERT_TRUE(waitForLines(stats(2, 0), 3, 5s)) << master->log();

  // Compositor 2 dies: the other two go on (well before 10 deadlines would pass).
  c2.reset();  // SIGKILL
  const size_t before = readLines(stats(0, 0)).size();
  ASSERT_TRUE(waitForLines(stats(0, 0), before + 10, 3s)) << master->log();
  ASSERT_TRUE(waitForLines(stats(1, 0), before + 5, 3s)) << c1->log();

  // It comes back on the same port and presents frames in step with the others again.
  c2 = start(2, 1, fmt::format("127.0.0.1:{}", p2->listen), master_addr);
  ASSERT_TRUE(waitForLines(stats(2, 1), 5, 5s)) << c2->log() << master->log();
  const auto back = readStats(stats(2, 1));
  const StatsLine& last = back.back();
  // The master presents the same frame on the same release: wait for its line of that frame
  // (it may be written a moment after compositor 2's), then compare the releases.
  std::optional<StatsLine> masters_line;
  const auto until = std::chrono::steady_clock::now() + 5s;
  while (!masters_line && std::chrono::steady_clock::now() < until) {
    for (const auto& m : readStats(stats(0, 0))) {
      if (m.frame == last.frame) masters_line = m;
    }
    if (!masters_line) std::this_thread::sleep_for(20ms);
  }
  ASSERT_TRUE(masters_line) << "the master never presented frame " << last.frame << "\n"
                            << master->log();
  EXPECT_EQ(masters_line->release_time_us, last.release_time_us);
  EXPECT_FALSE(last.degraded);
  EXPECT_EQ(master->stop(SIGTERM, 5s), 0) << master->log();
  EXPECT_EQ(c1->stop(SIGTERM, 5s), 0);
  EXPECT_EQ(c2->stop(SIGTERM, 5s), 0);
}

TEST(CompositordTest, WindowSinkUnderXvfb) {
  if (!fs::exists("/usr/bin/Xvfb")) GTEST_SKIP() << "Xvfb is not installed";
  TempDir xdir;
  DaemonProcess xvfb(
      {"/usr/bin/Xvfb", "-displayfd", "1", "-nolisten", "tcp", "-screen", "0", "640x480x24"},
      xdir.path() / "xvfb.log");
  std::string display;
  const auto end = std::chrono::steady_clock::now() + 5s;
  while (display.empty() && std::chrono::steady_clock::now() < end) {
    std::this_thread::sleep_for(20ms);
    std::istringstream in(xvfb.log());
    std::string line;
    while (std::getline(in, line)) {
      if (!line.empty() && line.find_first_not_of("0123456789") == std::string::npos) {
        display = ":" + line;
      }
    }
  }
  if (display.empty()) GTEST_SKIP() << "Xvfb did not start: " << xvfb.log();
  SingleCompositor c(TestWallSpec{},
                     [](const fs::path&) {
                       return std::vector<std::string>{"--frames",        "3",   "--out", "window",
                                                       "--start-wait-ms", "5000"};
                     },
                     {"DISPLAY=" + display, "SDL_VIDEODRIVER=x11"});
  ASSERT_NE(c.ports.listen, 0) << c.process->log();
  auto r0 = c.renderer(levelOptions(0));
  auto r1 = c.renderer(levelOptions(1));
  auto r2 = c.renderer(levelOptions(2));
  ASSERT_EQ(c.process->wait(10s), 0) << c.process->log();
  EXPECT_EQ(readLines(c.stats()).size(), 3u);
}

TEST(CompositordTest, StatsLinesCarryGazeViewportsAndGazeToPhotonLatency) {
  SingleCompositor c(TestWallSpec{}, [](const fs::path& d) {
    return std::vector<std::string>{"--frames",        "3",   "--out", "png:" + d.string(),
                                    "--start-wait-ms", "5000"};
  });
  ASSERT_NE(c.ports.listen, 0) << c.process->log();
  std::vector<std::unique_ptr<FakeRenderer>> renderers;
  for (uint32_t r = 0; r < 3; ++r) {
    auto o = levelOptions(r);
    o.gaze_x_px = 96.5f;
    o.gaze_y_px = 72.0f;
    // Renderer 0 drew an older packet than the others (the newest arrival counts).
    o.gaze_age = r == 0 ? 400ms : 30ms;
    renderers.push_back(c.renderer(o));
  }
  ASSERT_EQ(c.process->wait(10s), 0) << c.process->log();
  const auto lines = readLines(c.stats());
  ASSERT_EQ(lines.size(), 3u);
  for (const auto& line : lines) {
    const v1::FrameStats m = parseLine(line);
    ASSERT_EQ(m.gaze_px_size(), 2) << line;
    EXPECT_DOUBLE_EQ(m.gaze_px(0), 96.5) << line;
    EXPECT_DOUBLE_EQ(m.gaze_px(1), 72.0) << line;
    ASSERT_TRUE(m.has_gaze_to_photon_us()) << line;
    const int64_t g2p = m.gaze_to_photon_us();
    EXPECT_GE(g2p, 30'000) << line;   // at least the age of the newest packet
    EXPECT_LT(g2p, 400'000) << line;  // the older packet of renderer 0 does not count
    const uint64_t present = m.present_time_us();
    const uint64_t grant = m.grant_time_us();
    EXPECT_GT(grant, 0u) << line;
    EXPECT_LE(grant, present) << line;
    EXPECT_LT(present - grant, 10'000'000u) << line;
    ASSERT_GE(m.renderers_size(), 2) << line;
    const auto& r0 = m.renderers(0);
    EXPECT_EQ(r0.id(), 0u) << line;
    EXPECT_EQ(r0.level(), 0u) << line;
    EXPECT_EQ(r0.render_us(), 1000u) << line;
    EXPECT_EQ(r0.triangles_drawn(), 10u) << line;
    EXPECT_EQ(r0.viewport_x(), 64) << line;
    EXPECT_EQ(r0.viewport_y(), 48) << line;
    EXPECT_EQ(r0.scale(), 1u) << line;
    EXPECT_EQ(r0.cpu_us(), 2000u) << line;
    const auto& r1 = m.renderers(1);
    EXPECT_EQ(r1.viewport_x(), 32) << line;
    EXPECT_EQ(r1.viewport_y(), 24) << line;
    EXPECT_EQ(r1.scale(), 2u) << line;
    EXPECT_EQ(r1.cpu_us(), 2001u) << line;
  }
}

TEST(CompositordTest, StatsLinesWithoutADeviceHaveNoGazeToPhotonLatency) {
  SingleCompositor c(TestWallSpec{}, [](const fs::path&) {
    return std::vector<std::string>{"--frames", "1", "--start-wait-ms", "5000"};
  });
  ASSERT_NE(c.ports.listen, 0) << c.process->log();
  auto r0 = c.renderer(levelOptions(0));
  auto r1 = c.renderer(levelOptions(1));
  auto r2 = c.renderer(levelOptions(2));
  ASSERT_EQ(c.process->wait(10s), 0) << c.process->log();
  const auto lines = readLines(c.stats());
  ASSERT_EQ(lines.size(), 1u);
  const v1::FrameStats m = parseLine(lines[0]);
  EXPECT_EQ(m.gaze_arrival_time_us(), 0u) << lines[0];
  EXPECT_FALSE(m.has_gaze_to_photon_us()) << lines[0];
  EXPECT_EQ(lines[0].find("gaze_to_photon_us"), std::string::npos) << lines[0];
}

// --mode fullres: every renderer's viewport is the whole 192 x 144 wall at s = 1 and they are
// depth-composited as such; the default foveated mode refuses the same fragments.
TEST(CompositordTest, FullresModeCompositesWholeWallViewports) {
  TestWallSpec spec;
  constexpr int kW = 192, kH = 144;
  auto options = [&](uint32_t r) {
    FakeRenderer::Options o;
    o.id = r;
    o.level = 0;
    o.placement = {0, 0, 1};
    o.width = kW;
    o.height = kH;
    o.depth = 100 * (r + 1);
    o.holes = r == 0;  // renderer 0 is nearest; its holes show renderer 1
    return o;
  };
  SingleCompositor c(spec, [](const fs::path& d) {
    return std::vector<std::string>{"--frames", "2",       "--out",           "wall:" + d.string(),
                                    "--mode",   "fullres", "--start-wait-ms", "5000"};
  });
  ASSERT_NE(c.ports.listen, 0) << c.process->log();
  {
    auto r0 = c.renderer(options(0));
    auto r1 = c.renderer(options(1));
    auto r2 = c.renderer(options(2));
    ASSERT_EQ(c.process->wait(10s), 0) << c.process->log();
  }
  auto img = scanout::readPng(scanout::wallFramePath(c.dir.path(), 2));
  ASSERT_TRUE(img.ok()) << img.error().message();
  ASSERT_EQ(img->width, kW);
  ASSERT_EQ(img->height, kH);
  int bad = 0;
  for (int y = 0; y < kH && bad < 5; ++y) {
    for (int x = 0; x < kW && bad < 5; ++x) {
      const uint32_t want =
          (x + 2 * y) % 7 == 0 ? syntheticColour(1, x, y) : syntheticColour(0, x, y);
      if (img->pixel(x, y) != want) {
        ADD_FAILURE() << "pixel (" << x << ", " << y << ") is " << std::hex << img->pixel(x, y)
                      << ", expected " << want;
        ++bad;
      }
    }
  }
  for (const auto& s : readStats(c.stats())) EXPECT_FALSE(s.degraded);

  // The same renderers against a foveated compositor: each stream is closed as bad input.
  SingleCompositor f(spec, [](const fs::path&) {
    return std::vector<std::string>{"--frames",      "1",   "--start-wait-ms", "5000",
                                    "--deadline-ms", "300", "--renderers",     "0"};
  });
  ASSERT_NE(f.ports.listen, 0) << f.process->log();
  auto r0 = f.renderer(options(0));
  ASSERT_EQ(f.process->wait(15s), 0) << f.process->log();
  EXPECT_NE(f.process->log().find("past the viewport"), std::string::npos) << f.process->log();
  const auto stats = readStats(f.stats());
  ASSERT_EQ(stats.size(), 1u);
  EXPECT_TRUE(stats[0].degraded);
}

TEST(CompositordTest, CommandLine) {
  auto help = runProgram({compositordPath(), "--help"}, 10.0);
  EXPECT_EQ(help.exit_code, 0);
  EXPECT_NE(help.out.find("--wall"), std::string::npos);
  auto version = runProgram({compositordPath(), "--version"}, 10.0);
  EXPECT_EQ(version.exit_code, 0);
  EXPECT_NE(version.out.find("metawall-compositord"), std::string::npos);
  EXPECT_EQ(runProgram({compositordPath(), "--id", "0"}, 10.0).exit_code, 2);
  TempDir dir;
  fs::path wall_path;
  writeTestWall(TestWallSpec{}, dir.path(), &wall_path);
  auto unknown = runProgram({compositordPath(), "--wall", wall_path.string(), "--id", "7"}, 10.0);
  EXPECT_EQ(unknown.exit_code, 3);
  EXPECT_NE(unknown.err.find("no compositor 7"), std::string::npos) << unknown.err;
  auto bad_mode = runProgram(
      {compositordPath(), "--wall", wall_path.string(), "--id", "0", "--mode", "tiled"}, 10.0);
  EXPECT_EQ(bad_mode.exit_code, 2);
  ASSERT_TRUE(writeTestStreamKey(dir.path() / "stream.key"));
  auto bad_out = runProgram(
      {compositordPath(), "--wall", wall_path.string(), "--id", "0", "--stream-key",
       (dir.path() / "stream.key").string(), "--listen", "127.0.0.1:0", "--out", "nonsense:x"},
      10.0);
  EXPECT_EQ(bad_out.exit_code, 3);
  EXPECT_NE(bad_out.err.find("nonsense:x"), std::string::npos) << bad_out.err;
}

TEST(CompositordTest, BareKmsOutputTakesConnectorAndModeFromTheWallFile) {
  if (fs::exists("/dev/dri/card0")) GTEST_SKIP() << "this machine has a KMS device";
  TempDir dir;
  std::string text = testWallText(TestWallSpec{});
  const std::string block = "compositors { id: 0";
  ASSERT_NE(text.find(block), std::string::npos) << text;
  text.replace(text.find(block), block.size(),
               block + " kms_connector: \"HDMI-A-1\" kms_mode: \"1920x1080@60\"");
  const fs::path wall_path = fs::path(dir.path()) / "kms.textproto";
  std::ofstream(wall_path) << text;
  ASSERT_TRUE(writeTestStreamKey(dir.path() / "stream.key"));
  auto r =
      runProgram({compositordPath(), "--wall", wall_path.string(), "--id", "0", "--stream-key",
                  (dir.path() / "stream.key").string(), "--listen", "127.0.0.1:0", "--out", "kms"},
                 10.0);
  EXPECT_EQ(r.exit_code, 3);
  EXPECT_NE(r.err.find("kms:HDMI-A-1@1920x1080@60"), std::string::npos) << r.err;
  EXPECT_NE(r.err.find("no KMS device"), std::string::npos) << r.err;
}

// ---------------------------------------------------------------------------------------------
// The stream handshake, as an outsider would try it against a running wall (docs/SECURITY.md).

// Every message `s` receives until the compositor closes it (at most `timeout`).
std::vector<v1::StreamMessage> untilClosed(TestStream& s, std::chrono::milliseconds timeout) {
  std::vector<v1::StreamMessage> got;
  const auto end = std::chrono::steady_clock::now() + timeout;
  while (!s.closed() && std::chrono::steady_clock::now() < end) {
    if (auto m = s.receive(50ms)) got.push_back(*m);
  }
  return got;
}

// The reason of the Refused among `messages` ("" if none); fails the test if a Grant is among
// them (nothing but the handshake's answers may reach a stream that did not prove itself).
std::string refusedAmong(const std::vector<v1::StreamMessage>& messages) {
  std::string reason;
  for (const auto& m : messages) {
    EXPECT_FALSE(m.has_grant()) << "a grant reached a stream that did not prove itself";
    if (m.has_refused()) reason = m.refused().reason();
  }
  return reason;
}

std::string randomBytes(size_t n) {
  const auto nonce = auth::randomNonce();  // 32 random bytes, repeated as needed
  std::string out;
  while (out.size() < n) out.append(reinterpret_cast<const char*>(nonce.data()), nonce.size());
  out.resize(n);
  return out;
}

double authFailures(const std::string& metrics, const std::string& reason) {
  return metricValue(metrics, fmt::format("metawall_auth_failures_total{{reason=\"{}\"}}", reason));
}

// The foveated wall of three fake renderers on one compositor, running until the test ends,
// and the check that it ran on undisturbed: frames still complete, none degraded, every real
// renderer still on its own stream.
class RunningWall {
 public:
  RunningWall()
      : c(TestWallSpec{}, [](const fs::path&) {
          return std::vector<std::string>{"--start-wait-ms", "5000", "--metrics", "127.0.0.1:0"};
        }) {
    fp = wall::wallFingerprint(c.wall);
    if (c.ports.listen == 0) return;
    for (uint32_t r = 0; r < 3; ++r) renderers.push_back(c.renderer(levelOptions(r)));
  }
  // Waits for the first frames; call before the attack.
  bool started() { return c.ports.listen != 0 && waitForLines(c.stats(), 3, 10s); }
  // The frames after `mark` (a count of stats lines): at least 5 more, none degraded, and
  // renderers 0..n-1 still connected (their streams were not displaced).
  void expectUndisturbed(size_t mark, uint32_t n = 3) {
    ASSERT_TRUE(waitForLines(c.stats(), mark + 5, 10s)) << c.process->log();
    const auto stats = readStats(c.stats());
    for (size_t i = mark; i < stats.size(); ++i) {
      EXPECT_FALSE(stats[i].degraded) << "frame " << stats[i].frame << "\n" << c.process->log();
    }
    for (uint32_t r = 0; r < n; ++r) EXPECT_TRUE(renderers[r]->connected()) << "renderer " << r;
    EXPECT_EQ(c.process->log().find("replaces"), std::string::npos) << c.process->log();
  }
  size_t mark() const { return readLines(c.stats()).size(); }
  std::string metrics() const { return fetchMetrics(c.ports.metrics); }

  SingleCompositor c;
  uint64_t fp = 0;
  std::vector<std::unique_ptr<FakeRenderer>> renderers;
};

TEST(CompositordHandshakeTest, ForeignProcessWithTheFingerprintButNoKeyIsRefused) {
  RunningWall w;
  ASSERT_TRUE(w.started()) << w.c.process->log();
  const size_t mark = w.mark();

  // It says Hello as renderer 0 (the compositor answers with its Challenge), then sends
  // Fragments without a Proof.
  auto eager = TestStream::connect(w.c.ports.listen);
  ASSERT_TRUE(eager->send(helloMessage(v1::Hello::RENDERER, 0, w.fp)));
  auto challenge = eager->receive(5s);
  ASSERT_TRUE(challenge && challenge->has_challenge()) << w.c.process->log();
  v1::StreamMessage fragment;
  auto* f = fragment.mutable_fragment();
  f->set_frame(challenge->challenge().id() + 1);
  f->set_renderer_id(0);
  f->set_scale(1);
  f->set_width(64);
  f->set_height(48);
  f->set_empty(true);
  for (int i = 0; i < 3; ++i) ASSERT_TRUE(eager->send(fragment));
  EXPECT_EQ(refusedAmong(untilClosed(*eager, 5s)), "the answer to the Challenge is not Proof");
  EXPECT_TRUE(eager->closed());

  // It answers the Challenge with a Proof of random bytes.
  auto forger = TestStream::connect(w.c.ports.listen);
  ASSERT_TRUE(forger->send(helloMessage(v1::Hello::RENDERER, 0, w.fp)));
  challenge = forger->receive(5s);
  ASSERT_TRUE(challenge && challenge->has_challenge()) << w.c.process->log();
  v1::StreamMessage proof;
  proof.mutable_proof()->set_mac(randomBytes(32));
  ASSERT_TRUE(forger->send(proof));
  EXPECT_EQ(refusedAmong(untilClosed(*forger, 5s)),
            "authentication failed: the proof is not the wall's stream key's");
  EXPECT_TRUE(forger->closed());

  w.expectUndisturbed(mark);
  const std::string metrics = w.metrics();
  EXPECT_EQ(authFailures(metrics, "protocol"), 1) << metrics;
  EXPECT_EQ(authFailures(metrics, "bad_proof"), 1) << metrics;
  EXPECT_EQ(metricValue(metrics, "metawall_compositor_connected_renderers"), 3) << metrics;
  EXPECT_NE(w.c.process->log().find("handshake refused (bad_proof)"), std::string::npos)
      << w.c.process->log();
  EXPECT_EQ(w.c.process->stop(SIGTERM, 5s), 0) << w.c.process->log();
}

TEST(CompositordHandshakeTest, ClientWithAWrongKeyFindsTheCompositorWantingAndIsNotJoined) {
  RunningWall w;
  ASSERT_TRUE(w.started()) << w.c.process->log();
  const size_t mark = w.mark();
  TempDir other_dir;
  const auto wrong = writeTestStreamKey(other_dir.path() / "other.key");
  ASSERT_TRUE(wrong);

  // Its ClientHandshake checks the compositor's proof first, finds it is not its key's, and
  // answers Refused; it never gets to prove anything, and no grant reaches it.
  auto s = TestStream::connect(w.c.ports.listen);
  const HandshakeRecord record =
      shakeHands(*s, *wrong, w.fp, {v1::Hello::RENDERER, 1}, {v1::Hello::COMPOSITOR, 0});
  EXPECT_EQ(record.error,
            "bad_server: authentication failed: compositor 0 does not hold the wall's stream key");
  EXPECT_FALSE(record.proof);
  refusedAmong(untilClosed(*s, 5s));
  EXPECT_TRUE(s->closed());

  w.expectUndisturbed(mark);
  const std::string metrics = w.metrics();
  EXPECT_EQ(authFailures(metrics, "refused"), 1) << metrics;
  EXPECT_NE(w.c.process->log().find("refused us: authentication failed"), std::string::npos)
      << w.c.process->log();
  EXPECT_EQ(w.c.process->stop(SIGTERM, 5s), 0) << w.c.process->log();
}

// A relay between a client and a compositor on loopback that records what the client sends,
// as someone on the wall's network would see it.
class RecordingRelay {
 public:
  explicit RecordingRelay(uint16_t target) : target_(target), listener_(TestListener::listen()) {
    thread_ = std::thread([this] { run(); });
  }
  ~RecordingRelay() {
    stop_ = true;
    thread_.join();
  }
  uint16_t port() const { return listener_->port(); }
  // The client's first `n` messages, once it has sent them (within 5 s).
  std::vector<v1::StreamMessage> clientMessages(size_t n) {
    const auto end = std::chrono::steady_clock::now() + 5s;
    while (std::chrono::steady_clock::now() < end) {
      {
        std::lock_guard<std::mutex> lock(mutex_);
        if (recorded_.size() >= n) return {recorded_.begin(), recorded_.begin() + n};
      }
      std::this_thread::sleep_for(10ms);
    }
    return {};
  }

 private:
  void run() {
    std::unique_ptr<TestStream> client;
    while (!stop_ && !client) client = listener_->accept(50ms);
    auto server = TestStream::connect(target_);
    if (!client || !server) return;
    // Message by message both ways (a relay that reframes what it forwards is still byte-exact:
    // a StreamMessage serializes back to the bytes it was parsed from for our messages).
    while (!stop_ && !client->closed() && !server->closed()) {
      if (auto m = client->receive(1ms)) {
        {
          std::lock_guard<std::mutex> lock(mutex_);
          recorded_.push_back(*m);
        }
        server->send(*m);
      }
      while (auto m = server->receive(0ms)) client->send(*m);
    }
  }

  uint16_t target_;
  std::unique_ptr<TestListener> listener_;
  std::mutex mutex_;
  std::vector<v1::StreamMessage> recorded_;
  std::atomic<bool> stop_{false};
  std::thread thread_;
};

TEST(CompositordHandshakeTest, ReplayedHandshakeIsRefusedAsBadProof) {
  SingleCompositor c(TestWallSpec{}, [](const fs::path&) {
    return std::vector<std::string>{"--start-wait-ms", "5000", "--metrics", "127.0.0.1:0"};
  });
  ASSERT_NE(c.ports.listen, 0) << c.process->log();
  // Renderer 0 reaches the compositor through the relay, which records its Hello and Proof.
  RecordingRelay relay(c.ports.listen);
  std::vector<std::unique_ptr<FakeRenderer>> renderers;
  renderers.push_back(
      std::make_unique<FakeRenderer>(c.wall, std::vector<uint16_t>{relay.port()},
                                     std::vector<std::vector<wall::Rect>>{allTiles(c.wall)}, [&] {
                                       auto o = levelOptions(0);
                                       o.key = c.key;
                                       return o;
                                     }()));
  for (uint32_t r = 1; r < 3; ++r) renderers.push_back(c.renderer(levelOptions(r)));
  ASSERT_TRUE(waitForLines(c.stats(), 3, 10s)) << c.process->log();
  const auto recorded = relay.clientMessages(2);
  ASSERT_EQ(recorded.size(), 2u);
  ASSERT_TRUE(recorded[0].has_hello());
  ASSERT_TRUE(recorded[1].has_proof());
  const size_t mark = readLines(c.stats()).size();

  // The replay on a new stream: the Hello passes (the compositor answers with a fresh
  // Challenge), the recorded Proof does not, since it proves the old stream's nonces.
  auto replay = TestStream::connect(c.ports.listen);
  ASSERT_TRUE(replay->send(recorded[0]));
  auto challenge = replay->receive(5s);
  ASSERT_TRUE(challenge && challenge->has_challenge()) << c.process->log();
  ASSERT_TRUE(replay->send(recorded[1]));
  EXPECT_EQ(refusedAmong(untilClosed(*replay, 5s)),
            "authentication failed: the proof is not the wall's stream key's");

  ASSERT_TRUE(waitForLines(c.stats(), mark + 5, 10s)) << c.process->log();
  const auto stats = readStats(c.stats());
  for (size_t i = mark; i < stats.size(); ++i) EXPECT_FALSE(stats[i].degraded);
  EXPECT_TRUE(renderers[0]->connected());
  const std::string metrics = fetchMetrics(c.ports.metrics);
  EXPECT_EQ(authFailures(metrics, "bad_proof"), 1) << metrics;
  EXPECT_EQ(metricValue(metrics, "metawall_compositor_connected_renderers"), 3) << metrics;
  EXPECT_EQ(c.process->log().find("replaces"), std::string::npos) << c.process->log();
  EXPECT_EQ(c.process->stop(SIGTERM, 5s), 0) << c.process->log();
}

TEST(CompositordHandshakeTest, SecondStreamForALiveIdReplacesItOnlyOnceItProvedItself) {
  RunningWall w;
  ASSERT_TRUE(w.started()) << w.c.process->log();
  const size_t mark = w.mark();

  // A second stream for renderer 2 that says Hello and stays, and one that answers with a
  // forged Proof: neither displaces the real renderer 2.
  auto waiting = TestStream::connect(w.c.ports.listen);
  ASSERT_TRUE(waiting->send(helloMessage(v1::Hello::RENDERER, 2, w.fp)));
  auto challenge = waiting->receive(5s);
  ASSERT_TRUE(challenge && challenge->has_challenge());
  auto forger = TestStream::connect(w.c.ports.listen);
  ASSERT_TRUE(forger->send(helloMessage(v1::Hello::RENDERER, 2, w.fp)));
  ASSERT_TRUE(forger->receive(5s));
  v1::StreamMessage proof;
  proof.mutable_proof()->set_mac(randomBytes(32));
  ASSERT_TRUE(forger->send(proof));
  EXPECT_EQ(refusedAmong(untilClosed(*forger, 5s)),
            "authentication failed: the proof is not the wall's stream key's");
  w.expectUndisturbed(mark);
  // Nothing but its Challenge reached the waiting stream meanwhile.
  EXPECT_FALSE(waiting->receive(0ms));
  EXPECT_FALSE(waiting->closed());

  // One that proves itself replaces the live stream of renderer 2, and the log says so. (The
  // live stream is the test's own here: a FakeRenderer would reconnect at its next frame, as a
  // real renderer does, and replace the replacement.)
  w.renderers[2]->stop();
  const auto left_by = std::chrono::steady_clock::now() + 5s;
  while (metricValue(w.metrics(), "metawall_compositor_connected_renderers") != 2 &&
         std::chrono::steady_clock::now() < left_by) {
    std::this_thread::sleep_for(10ms);
  }
  auto live = connectProven(w.c.ports.listen, *w.c.key, w.fp, {v1::Hello::RENDERER, 2});
  ASSERT_TRUE(live) << w.c.process->log();
  auto proven = connectProven(w.c.ports.listen, *w.c.key, w.fp, {v1::Hello::RENDERER, 2});
  ASSERT_TRUE(proven) << w.c.process->log();
  EXPECT_TRUE(live->waitClosed(5s)) << "the old stream is closed";
  bool granted = false;
  for (int i = 0; i < 50 && !granted; ++i) {
    auto m = proven->receive(100ms);
    granted = m && m->has_grant();
  }
  EXPECT_TRUE(granted) << "the new stream takes part in the frames";
  EXPECT_FALSE(proven->closed());
  const std::string log = w.c.process->log();
  EXPECT_NE(log.find("renderer 2 (127.0.0.1:"), std::string::npos) << log;
  EXPECT_NE(log.find("a new stream proved itself; it replaces the one from 127.0.0.1:"),
            std::string::npos)
      << log;
  const std::string metrics = w.metrics();
  EXPECT_EQ(metricValue(metrics, "metawall_streams_closed_total{reason=\"replaced\"}"), 1)
      << metrics;
  EXPECT_EQ(metricValue(metrics, "metawall_compositor_connected_renderers"), 3) << metrics;
  EXPECT_EQ(w.c.process->stop(SIGTERM, 5s), 0) << log;
}

// Two compositors (one tile each) and one renderer drawing the whole wall at s = 2.
struct TwoCompositorWall {
  TwoCompositorWall() {
    spec.columns = 2;
    spec.rows = 1;
    spec.tile_w = 32;
    spec.tile_h = 24;
    spec.scales = {2};
    spec.renderers = 1;
    spec.compositors = {{{0, 0}}, {{1, 0}}};
    wall = writeTestWall(spec, dir.path(), &wall_path);
    fp = wall::wallFingerprint(wall);
    key = writeTestStreamKey(dir.path() / "stream.key");
  }
  // Compositor `id` with `key_path`'s key (the wall's when empty); `name` names its files.
  std::unique_ptr<DaemonProcess> start(uint32_t id, const std::string& name,
                                       const std::string& master, fs::path key_path = {}) {
    if (key_path.empty()) key_path = dir.path() / "stream.key";
    std::vector<std::string> argv = {compositordPath(),
                                     "--wall",
                                     wall_path.string(),
                                     "--id",
                                     std::to_string(id),
                                     "--stream-key",
                                     key_path.string(),
                                     "--listen",
                                     "127.0.0.1:0",
                                     "--metrics",
                                     "127.0.0.1:0",
                                     "--port-file",
                                     (dir.path() / ("ports-" + name)).string(),
                                     "--stats",
                                     stats(name).string(),
                                     "--start-wait-ms",
                                     "5000"};
    if (!master.empty()) {
      argv.push_back("--master");
      argv.push_back(master);
    }
    return std::make_unique<DaemonProcess>(argv, dir.path() / ("log-" + name));
  }
  std::optional<Ports> ports(const std::string& name) {
    return waitForPortFile(dir.path() / ("ports-" + name), 5s);
  }
  fs::path stats(const std::string& name) const { return dir.path() / ("stats-" + name); }

  TempDir dir;
  TestWallSpec spec;
  fs::path wall_path;
  v1::WallFile wall;
  uint64_t fp = 0;
  std::shared_ptr<const auth::StreamKey> key;
};

TEST(CompositordHandshakeTest, CompositorWithAWrongKeyIsRefusedAndTheRealOneRunsOn) {
  TwoCompositorWall t;
  ASSERT_TRUE(t.key);
  auto master = t.start(0, "master", "");
  auto mp = t.ports("master");
  ASSERT_TRUE(mp) << master->log();
  const std::string master_addr = fmt::format("127.0.0.1:{}", mp->listen);
  auto follower = t.start(1, "follower", master_addr);
  auto fp1 = t.ports("follower");
  ASSERT_TRUE(fp1) << follower->log();
  const auto geometry = wall::geometryOf(t.wall);
  FakeRenderer::Options o;
  o.key = t.key;
  o.placement = {0, 0, 2};
  FakeRenderer renderer(t.wall, {mp->listen, fp1->listen},
                        {{geometry.tileRect(0, 0)}, {geometry.tileRect(1, 0)}}, o);
  ASSERT_TRUE(waitForLines(t.stats("follower"), 3, 10s)) << master->log() << follower->log();
  const size_t mark = readLines(t.stats("follower")).size();

  // An impostor compositor 1 with another wall's key: it finds the master's proof wanting,
  // says so, and tries again after its backoff.
  ASSERT_TRUE(writeTestStreamKey(t.dir.path() / "other.key"));
  auto impostor = t.start(1, "impostor", master_addr, t.dir.path() / "other.key");
  auto ip = t.ports("impostor");
  ASSERT_TRUE(ip) << impostor->log();
  const auto end = std::chrono::steady_clock::now() + 10s;
  while (authFailures(fetchMetrics(ip->metrics), "bad_server") < 2 &&
         std::chrono::steady_clock::now() < end) {
    std::this_thread::sleep_for(50ms);
  }
  const std::string impostor_metrics = fetchMetrics(ip->metrics);
  EXPECT_GE(authFailures(impostor_metrics, "bad_server"), 2) << "it reconnects after a failure";
  EXPECT_EQ(metricValue(impostor_metrics, "metawall_compositor_connected_compositors"), 0);
  EXPECT_NE(impostor->log().find("handshake refused (bad_server): authentication failed: "
                                 "compositor 0 does not hold the wall's stream key"),
            std::string::npos)
      << impostor->log();

  // The real follower is undisturbed: frames presented in step, none degraded.
  ASSERT_TRUE(waitForLines(t.stats("follower"), mark + 5, 10s)) << follower->log();
  for (const auto& s : readStats(t.stats("follower"))) EXPECT_FALSE(s.degraded);
  const std::string metrics = fetchMetrics(mp->metrics);
  EXPECT_GE(authFailures(metrics, "refused"), 2) << metrics;
  EXPECT_EQ(metricValue(metrics, "metawall_compositor_connected_compositors"), 1) << metrics;
  EXPECT_NE(master->log().find("refused us: authentication failed"), std::string::npos)
      << master->log();
  EXPECT_EQ(master->log().find("replaces"), std::string::npos) << master->log();
  EXPECT_TRUE(renderer.connected());
  EXPECT_EQ(master->stop(SIGTERM, 5s), 0) << master->log();
  EXPECT_EQ(follower->stop(SIGTERM, 5s), 0) << follower->log();
}

TEST(CompositordHandshakeTest, CompositorSayingVersionOneIsRefusedWithTheReason) {
  TwoCompositorWall t;
  ASSERT_TRUE(t.key);
  auto master = t.start(0, "master", "");
  auto mp = t.ports("master");
  ASSERT_TRUE(mp) << master->log();
  auto old = TestStream::connect(mp->listen);
  ASSERT_TRUE(old->send(helloMessage(v1::Hello::COMPOSITOR, 1, t.fp, /*version=*/1)));
  EXPECT_EQ(refusedAmong(untilClosed(*old, 5s)), "protocol version 1, this build speaks 2");
  EXPECT_TRUE(old->closed());
  const std::string metrics = fetchMetrics(mp->metrics);
  EXPECT_EQ(authFailures(metrics, "version"), 1) << metrics;
  EXPECT_EQ(metricValue(metrics, "metawall_compositor_connected_compositors"), 0) << metrics;
  EXPECT_EQ(master->stop(SIGTERM, 5s), 0) << master->log();
}

// A stream that has not proved itself may send only handshake-sized messages: one that announces
// a large message is closed at its length prefix, not after the compositor buffered the body
// (40 such strangers used to pin 1.9 GB), and one that has joined may send fragments as before.
TEST(CompositordHandshakeTest, UnprovenStreamAnnouncingALargeMessageIsClosedAtItsPrefix) {
  TwoCompositorWall t;
  ASSERT_TRUE(t.key);
  auto master = t.start(0, "master", "");
  auto mp = t.ports("master");
  ASSERT_TRUE(mp) << master->log();
  for (const bool after_hello : {false, true}) {
    auto stranger = TestStream::connect(mp->listen);
    if (after_hello) {
      ASSERT_TRUE(stranger->send(helloMessage(v1::Hello::RENDERER, 0, t.fp)));
      auto challenge = stranger->receive(5s);
      ASSERT_TRUE(challenge && challenge->has_challenge()) << master->log();
    }
    const uint32_t announced = 8u << 20;
    std::string prefix(4, '\0');
    for (int i = 0; i < 4; ++i) prefix[i] = static_cast<char>(announced >> (8 * i) & 0xff);
    ASSERT_TRUE(stranger->sendRaw(prefix + std::string(1000, 'x')));
    // Well before the 5 s handshake timeout, and with the 8 MiB never sent.
    EXPECT_TRUE(stranger->waitClosed(2s)) << "after_hello " << after_hello << "\n" << master->log();
  }
  EXPECT_EQ(master->stop(SIGTERM, 5s), 0) << master->log();
}

TEST(CompositordHandshakeTest, FollowerRefusesAMasterThatCannotProveItself) {
  TwoCompositorWall t;
  ASSERT_TRUE(t.key);
  auto fake_master = TestListener::listen();
  ASSERT_TRUE(fake_master);
  auto follower = t.start(1, "follower", fmt::format("127.0.0.1:{}", fake_master->port()));
  auto fp1 = t.ports("follower");
  ASSERT_TRUE(fp1) << follower->log();

  // It says Hello as compositor 1 of this wall, with a fresh nonce.
  auto s = fake_master->accept(5s);
  ASSERT_TRUE(s) << follower->log();
  auto hello = s->receive(5s);
  ASSERT_TRUE(hello && hello->has_hello()) << follower->log();
  EXPECT_EQ(hello->hello().role(), v1::Hello::COMPOSITOR);
  EXPECT_EQ(hello->hello().id(), 1u);
  EXPECT_EQ(hello->hello().version(), auth::kStreamProtocolVersion);
  EXPECT_EQ(hello->hello().wall_fingerprint(), t.fp);
  EXPECT_EQ(hello->hello().nonce().size(), auth::kNonceBytes);

  // A Challenge with a proof of random bytes: refused, and the stream dropped.
  v1::StreamMessage challenge;
  challenge.mutable_challenge()->set_role(v1::Hello::COMPOSITOR);
  challenge.mutable_challenge()->set_id(0);
  challenge.mutable_challenge()->set_nonce(randomBytes(32));
  challenge.mutable_challenge()->set_mac(randomBytes(32));
  ASSERT_TRUE(s->send(challenge));
  auto got = untilClosed(*s, 5s);
  ASSERT_FALSE(got.empty());
  EXPECT_TRUE(got[0].has_refused());
  EXPECT_EQ(got[0].refused().reason(),
            "authentication failed: compositor 0 does not hold the wall's stream key");
  EXPECT_TRUE(s->closed());

  // It comes back with a new Hello; a Grant before any Challenge is refused too.
  auto again = fake_master->accept(5s);
  ASSERT_TRUE(again) << follower->log();
  auto hello2 = again->receive(5s);
  ASSERT_TRUE(hello2 && hello2->has_hello());
  EXPECT_NE(hello2->hello().nonce(), hello->hello().nonce()) << "a fresh nonce per stream";
  v1::StreamMessage grant;
  grant.mutable_grant()->set_frame(1);
  grant.mutable_grant()->set_deadline_us(1);
  ASSERT_TRUE(again->send(grant));
  got = untilClosed(*again, 5s);
  ASSERT_FALSE(got.empty());
  EXPECT_EQ(got[0].refused().reason(), "a Grant before the master proved itself");

  const std::string metrics = fetchMetrics(fp1->metrics);
  EXPECT_EQ(authFailures(metrics, "bad_server"), 1) << metrics;
  EXPECT_EQ(authFailures(metrics, "protocol"), 1) << metrics;
  EXPECT_EQ(metricValue(metrics, "metawall_compositor_connected_compositors"), 0) << metrics;
  EXPECT_EQ(metricValue(metrics, "metawall_compositor_frames_composited_total"), 0) << metrics;
  EXPECT_EQ(follower->stop(SIGTERM, 5s), 0) << follower->log();
}

TEST(CompositordHandshakeTest, RefusesToStartWithoutAUsableStreamKey) {
  TempDir dir;
  fs::path wall_path;
  writeTestWall(TestWallSpec{}, dir.path(), &wall_path);
  const std::vector<std::string> base = {compositordPath(),
                                         "--wall",
                                         wall_path.string(),
                                         "--id",
                                         "0",
                                         "--listen",
                                         "127.0.0.1:0",
                                         "--port-file",
                                         (dir.path() / "ports").string()};
  {
    // No flag, and no systemd credential (an empty $CREDENTIALS_DIRECTORY counts as none).
    DaemonProcess p(base, dir.path() / "none.log", {"CREDENTIALS_DIRECTORY="});
    EXPECT_EQ(p.wait(10s), 3) << p.log();
    EXPECT_NE(p.log().find("metawall-compositord needs the wall's stream key: give --stream-key "
                           "FILE, or run it under systemd with LoadCredential=stream-key:FILE"),
              std::string::npos)
        << p.log();
  }
  // A key file that others may read.
  const fs::path key = dir.path() / "stream.key";
  ASSERT_TRUE(writeTestStreamKey(key));
  fs::permissions(key, fs::perms::others_read, fs::perm_options::add);
  auto args = base;
  args.insert(args.end(), {"--stream-key", key.string()});
  auto loose = runProgram(args, 10.0);
  EXPECT_EQ(loose.exit_code, 3);
  EXPECT_NE(loose.err.find("--stream-key: " + key.string() + ": mode 0604 lets others read it"),
            std::string::npos)
      << loose.err;
  EXPECT_FALSE(fs::exists(dir.path() / "ports"));

  // The systemd credential: started without the flag, it finishes a frame with a renderer that
  // proves the credential's key.
  const fs::path credentials = dir.path() / "credentials";
  fs::create_directory(credentials);
  const auto credential_key = writeTestStreamKey(credentials / "stream-key");
  ASSERT_TRUE(credential_key);
  auto with_frames = base;
  with_frames.insert(with_frames.end(),
                     {"--frames", "1", "--start-wait-ms", "100", "--renderers", "0"});
  DaemonProcess p(with_frames, dir.path() / "credential.log",
                  {"CREDENTIALS_DIRECTORY=" + credentials.string()});
  auto ports = waitForPortFile(dir.path() / "ports", 5s);
  ASSERT_TRUE(ports) << p.log();
  auto o = levelOptions(0);
  o.key = credential_key;
  v1::WallFile w;
  {
    auto loaded = wall::loadWallFile(wall_path.string());
    ASSERT_TRUE(loaded.ok());
    w = *loaded;
  }
  FakeRenderer r(w, {ports->listen}, {allTiles(w)}, o);
  EXPECT_EQ(p.wait(10s), 0) << p.log();
}

}  // namespace
}  // namespace metawall::testing

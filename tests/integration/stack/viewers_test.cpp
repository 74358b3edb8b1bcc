// Several viewers at one wall (max_viewers in the wall file): each viewer's gaze device drives a
// pyramid of its own, and the renderers are split between the pyramids at every frame.
//  - Exactness: two and three viewers, foveae apart and overlapping, in the exact LOD and the
//    cluster cut: in every frame each viewer's fovea (less its seam band) equals the
//    full-resolution frame of the same view pixel for pixel.
//  - A viewer whose tracker goes quiet leaves (its device goes stale) and comes back; the
//    renderers are dealt again each time, the run never stalls, and at most the frames of each
//    change are degraded.
//  - Four viewers on a wall of six renderers, fewer than their pyramids want: the later viewers'
//    outer levels are left out and every fovea is still drawn.
#include <gtest/gtest.h>

#include <cmath>
#include <set>
#include <thread>

#include <fmt/format.h>

#include "metawall/pixels/image_compare.h"
#include "stack_support.h"

namespace metawall::testing {
namespace {

namespace fs = std::filesystem;
using namespace std::chrono_literals;
using nlohmann::json;

constexpr char kScriptHeader[] =
    "t_s,gaze_x,gaze_y,x_axis_x,x_axis_y,y_axis_x,y_axis_y,z_axis_x,z_axis_y,zoom,viewer\n";

struct Gaze {
  double x, y;
};

// A frame-locked script: frame i's row of viewer v at gazes[i][v], every viewer the same view of
// the model (only viewer 0's orientation drives it, the others' is the same anyway).
std::string viewersScript(const std::vector<std::vector<Gaze>>& gazes) {
  std::string s = kScriptHeader;
  for (size_t i = 0; i < gazes.size(); ++i) {
    for (size_t v = 0; v < gazes[i].size(); ++v) {
      s += fmt::format("{:.3f},{},{},1,0,0,-1,0.3,0.3,1.6,{}\n", 0.05 * static_cast<double>(i),
                       gazes[i][v].x, gazes[i][v].y, v);
    }
  }
  return s;
}

std::optional<wall::Rect> foveaOf(const json& viewer) {
  for (const json& v : viewer["viewports"]) {
    if (v["level"] == 0) return viewportRect(v);
  }
  return std::nullopt;  // inside an earlier viewer's fovea: that one draws it
}

// Both LODs, as the single viewer's correctness test: the exact one, and the cluster cut (each
// fovea draws the cut of level 0's hierarchy at the wall's own pixels, as fullres does).
class ViewersExact : public ::testing::TestWithParam<const char*> {};

TEST_P(ViewersExact, EachViewersFoveaEqualsTheFullResolutionFrameWithTwoAndThreeViewers) {
  if (!haveStackBinaries()) GTEST_SKIP() << "the stack's programs are not all built (build/bin)";
  const std::string lod = GetParam();
  // The triangle budget at its largest, as in the single viewer's exactness test.
  const StackData data =
      makeStackData(128, 96, 20000, "max_viewers: 3\nmax_triangles_per_px: 64\n");
  ASSERT_TRUE(data.error.empty()) << data.error;
  // Viewer 2 looks where viewer 0 does in the first frames: two viewers in effect (its fovea
  // adds nothing), then three.
  const std::vector<std::vector<Gaze>> gazes = {
      {{0.3, 0.35}, {0.7, 0.65}, {0.3, 0.35}},    // two apart
      {{0.45, 0.5}, {0.55, 0.56}, {0.45, 0.5}},   // two overlapping
      {{0.25, 0.3}, {0.75, 0.35}, {0.5, 0.72}},   // three apart
      {{0.42, 0.45}, {0.5, 0.52}, {0.58, 0.47}},  // three overlapping
  };
  const auto script = writeFile(data.dir->file("viewers.csv"), viewersScript(gazes));
  const fs::path fov_out = data.dir->path() / "foveated";
  const fs::path full_out = data.dir->path() / "fullres";
  ASSERT_NO_FATAL_FAILURE(runFoveatedAndFullres(data, script, lod, fov_out, full_out));
  const json fov = readStatsJson(fov_out);
  const json full = readStatsJson(full_out);
  ASSERT_EQ(fov["frames"].size(), gazes.size());
  ASSERT_EQ(full["frames"].size(), gazes.size());
  const int band = static_cast<int>(data.wall_file.border_band_px());
  const std::vector<size_t> drawn_foveae = {2, 2, 3, 3};
  for (size_t i = 0; i < gazes.size(); ++i) {
    const uint64_t n = i + 1;
    SCOPED_TRACE(fmt::format("frame {}", n));
    const json& f = fov["frames"][i];
    EXPECT_FALSE(f["degraded"].get<bool>());
    ASSERT_TRUE(f.contains("viewers"));
    const json& viewers = f["viewers"];
    ASSERT_EQ(viewers.size(), 3u);
    auto a = wallFrame(fov_out, data.geometry, n);
    auto b = wallFrame(full_out, data.geometry, n);
    ASSERT_TRUE(a && b);
    const uint32_t background = b->pixel(0, 0);
    size_t foveae = 0, model_px = 0;
    std::set<int> renderers;
    for (size_t v = 0; v < viewers.size(); ++v) {
      EXPECT_TRUE(viewers[v]["served"].get<bool>()) << "viewer " << v;
      // Its gaze is the script's.
      EXPECT_NEAR(viewers[v]["gaze_px"][0].get<double>(), gazes[i][v].x * data.geometry.widthPx(),
                  0.6);
      for (const json& r : viewers[v]["renderers"]) {
        EXPECT_TRUE(renderers.insert(r.get<int>()).second) << "renderer " << r << " dealt twice";
      }
      const auto fovea = foveaOf(viewers[v]);
      if (!fovea) continue;
      ++foveae;
      const wall::Rect exact = lessInnerBand(*fovea, band, data.geometry);
      auto c = pixels::compareImages(viewOf(*a), viewOf(*b), {exact, {}});
      ASSERT_TRUE(c) << c.error().message();
      for (int y = exact.y; y < exact.bottom(); ++y) {
        for (int x = exact.x; x < exact.right(); ++x) model_px += b->pixel(x, y) != background;
      }
      EXPECT_EQ(c->differing, 0u) << "viewer " << v << "'s fovea " << exact.x << "," << exact.y
                                  << " " << exact.width << "x" << exact.height << ": "
                                  << c->differing << " of " << c->pixels << " pixels differ";
      fmt::print("frame {} viewer {}: fovea {} px compared exactly, {} differ\n", n, v, c->pixels,
                 c->differing);
    }
    EXPECT_EQ(foveae, drawn_foveae[i]);
    EXPECT_EQ(renderers.size(), 10u) << "every renderer draws for some viewer";
    EXPECT_GT(model_px, 500u) << "the model is hardly in the foveae";
  }
}

INSTANTIATE_TEST_SUITE_P(Lod, ViewersExact, ::testing::Values("cluster", "exact"),
                         [](const ::testing::TestParamInfo<const char*>& p) {
                           return std::string(p.param);
                         });

TEST(Viewers, AViewerWhoLeavesAndComesBackGetsRenderersAgainWithoutAStall) {
  if (!haveStackBinaries()) GTEST_SKIP() << "the stack's programs are not all built (build/bin)";
  const StackData data = makeStackData(128, 96, 20000, "max_viewers: 2\n");
  ASSERT_TRUE(data.error.empty()) << data.error;
  // A real-time trace: viewer 0 throughout; viewer 1's tracker is silent from 1 s to 3.5 s, so
  // its device goes stale (after stated's 2 s) and comes back with its next sample.
  std::string script = kScriptHeader;
  for (int i = 0; i <= 400; ++i) {
    const double t = 0.02 * i;
    script += fmt::format("{:.3f},0.3,0.4,1,0,0,-1,0.3,0.3,1.6,0\n", t);
    if (t <= 1.0 || t >= 3.5) script += fmt::format("{:.3f},0.72,0.6,1,0,0,-1,0.3,0.3,1.6,1\n", t);
  }
  const auto trace = writeFile(data.dir->file("leave.csv"), script);
  const fs::path out = data.dir->path() / "leave";
  // A long compositing deadline: a frame degraded here is one the re-deal cost, not one a loaded
  // machine was slow for.
  LaunchRun run(data, out,
                {"--gaze", trace, "--realtime", "--frames", "100000", "--no-images",
                 "--deadline-ms", "20000"});
  // Until the trace's end (8 s from shortly after the first frame), and a little more.
  ASSERT_TRUE(run.waitForFrames(1, 120s)) << run.log();
  std::this_thread::sleep_for(9500ms);
  const auto stopped = run.interrupt(30s);
  ASSERT_TRUE(stopped.has_value()) << run.log();
  const json stats = readStatsJson(out);
  ASSERT_FALSE(stats.is_discarded());
  // The viewer count over the run, with each change's frame.
  std::vector<std::pair<size_t, uint64_t>> phases;  // (viewers, first frame)
  size_t degraded = 0;
  for (const json& f : stats["frames"]) {
    if (!f.contains("viewers")) continue;
    const size_t k = f["viewers"].size();
    if (phases.empty() || phases.back().first != k) phases.emplace_back(k, f["number"]);
    degraded += f["degraded"].get<bool>() ? 1 : 0;
    // Every renderer has a viewer whatever their number.
    std::set<int> dealt;
    for (const json& v : f["viewers"]) {
      for (const json& r : v["renderers"]) dealt.insert(r.get<int>());
    }
    EXPECT_EQ(dealt.size(), 10u) << "frame " << f["number"];
  }
  std::string seen;
  for (const auto& [k, frame] : phases) seen += fmt::format(" {} from frame {}", k, frame);
  fmt::print("viewers:{}; {} degraded frames of {}\n", seen, degraded, stats["frames"].size());
  // Two, then one, then two again (the first frames, before the trace began, may show one).
  std::vector<size_t> counts;
  for (const auto& p : phases) counts.push_back(p.first);
  const auto two = std::find(counts.begin(), counts.end(), 2u);
  ASSERT_NE(two, counts.end()) << seen;
  const std::vector<size_t> rest(two, counts.end());
  EXPECT_EQ(rest, (std::vector<size_t>{2, 1, 2})) << seen;
  EXPECT_LE(degraded, 4u) << "at most two frames at each change";
}

TEST(Viewers, FourViewersOnSixRenderersLeaveOutOuterLevelsAndDrawEveryFovea) {
  if (!haveStackBinaries()) GTEST_SKIP() << "the stack's programs are not all built (build/bin)";
  const StackData data = makeStackData(128, 96, 20000, "max_viewers: 4\n", 6);
  ASSERT_TRUE(data.error.empty()) << data.error;
  const std::vector<std::vector<Gaze>> gazes(
      3, {{0.15, 0.15}, {0.85, 0.15}, {0.15, 0.85}, {0.85, 0.85}});
  const auto script = writeFile(data.dir->file("four.csv"), viewersScript(gazes));
  const fs::path out = data.dir->path() / "four";
  LaunchRun run(data, out, {"--gaze", script, "--deadline-ms", "20000"});
  const auto code = run.wait(180s);
  ASSERT_TRUE(code.has_value()) << run.log();
  ASSERT_EQ(*code, 0) << run.log();
  const json stats = readStatsJson(out);
  ASSERT_EQ(stats["frames"].size(), gazes.size());
  for (const json& f : stats["frames"]) {
    SCOPED_TRACE(fmt::format("frame {}", f["number"].get<uint64_t>()));
    EXPECT_FALSE(f["degraded"].get<bool>());
    ASSERT_EQ(f["viewers"].size(), 4u);
    // Viewer 0's whole pyramid and the three other foveae: the six renderers, one each.
    size_t viewports = 0;
    for (size_t v = 0; v < 4; ++v) {
      const json& viewer = f["viewers"][v];
      EXPECT_TRUE(viewer["served"].get<bool>());
      EXPECT_TRUE(foveaOf(viewer).has_value()) << "viewer " << v;
      EXPECT_EQ(viewer["viewports"].size(), v == 0 ? 3u : 1u) << "viewer " << v;
      viewports += viewer["viewports"].size();
    }
    EXPECT_EQ(viewports, 6u);
  }
}

}  // namespace
}  // namespace metawall::testing

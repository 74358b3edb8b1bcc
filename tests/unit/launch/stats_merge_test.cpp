// Merging the compositors' stats lines into stats.json (tools/launch stats_merge.h): per-frame
// fields as DESIGN.md names them, the maxima, sums and unions across compositors, frame time
// from the master's swaps, and a summary with medians and percentiles.
#include <gtest/gtest.h>

#include <string>
#include <vector>

#include <fmt/format.h>

#include "metawall/launch/stats_merge.h"

namespace metawall::launch {
namespace {

using nlohmann::json;

// demo-3x3: 3 x 3 tiles of 320 x 240, scales 1, 2, 3.
StatsMergeOptions demoOptions(std::string mode = "foveated") {
  StatsMergeOptions o;
  o.mode = std::move(mode);
  o.geometry.columns = 3;
  o.geometry.rows = 3;
  o.geometry.tile_width_px = 320;
  o.geometry.tile_height_px = 240;
  o.scales = {1, 2, 3};
  return o;
}

// One compositor's line for `frame`: renderer 0 (level 0 at (320, 240)) and renderer 5
// (level 2 at (0, 0) s=3) sent to it.
// `g2p` is the line's gaze_to_photon_us ("null" without a device): the packet arrived that long
// before the present (release + 1 ms); the grant was 30 ms before the present.
std::string line(uint64_t frame, uint32_t compositor, uint64_t release_us, double composite_ms,
                 std::string g2p, bool degraded = false, uint64_t bytes0 = 1000,
                 uint64_t tris0 = 5000) {
  const uint64_t present = release_us + 1000;
  const uint64_t arrival = g2p == "null" ? 0 : present - std::stoull(g2p);
  const uint64_t grant = present - 30'000;
  return fmt::format(
      R"({{"frame":{},"compositor":{},"degraded":{},"missing_renderers":[{}],"composite_ms":{},)"
      R"("bytes_in":0,"skew_us":0,"release_time_us":{},"present_ms":0.1,"present_time_us":{},)"
      R"("grant_time_us":{},"gaze_px":[480.0,360.0],"gaze_arrival_time_us":{},)"
      R"("gaze_to_photon_us":{},"renderers":[)"
      R"({{"id":0,"level":0,"render_us":2000,"triangles_drawn":{},"bytes":{},"viewport_x":320,)"
      R"("viewport_y":240,"scale":1,"cpu_us":1500}},)"
      R"({{"id":5,"level":2,"render_us":3000,"triangles_drawn":700,"bytes":300,"viewport_x":0,)"
      R"("viewport_y":0,"scale":3,"cpu_us":{}}}]}})",
      frame, compositor, degraded ? "true" : "false", degraded ? "4" : "", composite_ms, release_us,
      present, grant, arrival, g2p, tris0, bytes0, 2500 + 500 * (frame % 2));
}

TEST(StatsMergeTest, MergesOneRecordPerFrameAcrossCompositors) {
  std::vector<CompositorStats> in(2);
  in[0].compositor = 0;
  in[1].compositor = 1;
  for (uint64_t f = 1; f <= 3; ++f) {
    in[0].lines.push_back(line(f, 0, 1'000'000 + f * 40'000, 1.0, "20000"));
    in[1].lines.push_back(line(f, 1, 1'000'000 + f * 40'000, 2.5, "25000", f == 2));
  }
  const auto m = mergeStats(demoOptions(), in);
  EXPECT_EQ(m.skipped_lines, 0u);
  ASSERT_EQ(m.frames, (std::vector<uint64_t>{1, 2, 3}));
  const json& j = m.json;
  EXPECT_EQ(j["mode"], "foveated");
  ASSERT_EQ(j["frames"].size(), 3u);
  const json& f1 = j["frames"][0];
  EXPECT_EQ(f1["number"], 1);
  EXPECT_TRUE(f1["frame_ms"].is_null());  // no previous swap
  EXPECT_DOUBLE_EQ(j["frames"][1]["frame_ms"].get<double>(), 40.0);
  EXPECT_DOUBLE_EQ(f1["composite_ms"].get<double>(), 2.5);        // the slowest compositor
  EXPECT_DOUBLE_EQ(f1["gaze_to_photon_ms"].get<double>(), 25.0);  // the last tile shown
  EXPECT_DOUBLE_EQ(f1["packet_to_photon_ms"].get<double>(), 25.0);
  EXPECT_EQ(f1["gaze_px"], json::array({480.0, 360.0}));
  EXPECT_FALSE(f1["degraded"].get<bool>());
  EXPECT_TRUE(j["frames"][1]["degraded"].get<bool>());
  EXPECT_EQ(j["frames"][1]["missing_renderers"], json::array({4}));

  // Renderers: bytes summed over compositors, triangles and render time as the renderer said.
  ASSERT_EQ(f1["renderers"].size(), 2u);
  EXPECT_EQ(f1["renderers"][0]["id"], 0);
  EXPECT_EQ(f1["renderers"][0]["level"], 0);
  EXPECT_EQ(f1["renderers"][0]["triangles_drawn"], 5000);
  EXPECT_DOUBLE_EQ(f1["renderers"][0]["render_ms"].get<double>(), 2.0);
  EXPECT_EQ(f1["renderers"][0]["bytes_sent"], 2000);
  EXPECT_EQ(f1["renderers"][1]["bytes_sent"], 600);
  // CPU time as the renderer said; the frame's busiest renderer.
  EXPECT_DOUBLE_EQ(f1["renderers"][0]["cpu_ms"].get<double>(), 1.5);
  EXPECT_DOUBLE_EQ(f1["renderers"][1]["cpu_ms"].get<double>(), 3.0);
  EXPECT_DOUBLE_EQ(f1["renderer_cpu_ms_max"].get<double>(), 3.0);
  EXPECT_DOUBLE_EQ(j["frames"][1]["renderer_cpu_ms_max"].get<double>(), 2.5);

  // Viewports: levels 0 and 2 from fragments, level 1 (no fragment) from the pyramid at the gaze.
  ASSERT_EQ(f1["viewports"].size(), 3u);
  EXPECT_EQ(
      f1["viewports"][0],
      json({{"level", 0}, {"x", 320}, {"y", 240}, {"width", 320}, {"height", 240}, {"scale", 1}}));
  EXPECT_EQ(
      f1["viewports"][1],
      json({{"level", 1}, {"x", 160}, {"y", 120}, {"width", 640}, {"height", 480}, {"scale", 2}}));
  EXPECT_EQ(f1["viewports"][2]["width"], 960);
  EXPECT_EQ(f1["viewports"][2]["scale"], 3);

  const json& s = j["summary"];
  EXPECT_EQ(s["frames"], 3);
  EXPECT_EQ(s["frames_degraded"], 1);
  EXPECT_DOUBLE_EQ(s["frame_ms_median"].get<double>(), 40.0);
  EXPECT_DOUBLE_EQ(s["fps"].get<double>(), 25.0);
  EXPECT_DOUBLE_EQ(s["frame_ms_cv"].get<double>(), 0.0);
  EXPECT_DOUBLE_EQ(s["gaze_to_photon_ms_p50"].get<double>(), 25.0);
  EXPECT_DOUBLE_EQ(s["gaze_to_photon_ms_p99"].get<double>(), 25.0);
  EXPECT_DOUBLE_EQ(s["renderer_cpu_ms_max_median"].get<double>(), 3.0);  // of 3, 2.5, 3
  EXPECT_NEAR(s["renderer_cpu_ms_max_cv"].get<double>(), 0.0832, 1e-4);
  EXPECT_EQ(s["bytes_per_frame"], 2600);
  ASSERT_EQ(s["levels"].size(), 2u);
  EXPECT_EQ(s["levels"][0]["level"], 0);
  EXPECT_DOUBLE_EQ(s["levels"][0]["triangles_max_over_mean"].get<double>(), 1.0);
}

TEST(StatsMergeTest, FlatnessAndPercentilesOverFrames) {
  std::vector<CompositorStats> in(1);
  // Triangles of level 0: 900, 1000, 1100 -> max/mean 1.1; frame times 40, 60 ms.
  in[0].lines = {line(1, 0, 1'000'000, 1, "10000", false, 10, 900),
                 line(2, 0, 1'040'000, 1, "30000", false, 10, 1000),
                 line(3, 0, 1'100'000, 1, "20000", false, 10, 1100)};
  const auto m = mergeStats(demoOptions(), in);
  const json& s = m.json["summary"];
  EXPECT_DOUBLE_EQ(s["frame_ms_median"].get<double>(), 50.0);
  EXPECT_NEAR(s["frame_ms_cv"].get<double>(), 0.2, 1e-9);
  EXPECT_DOUBLE_EQ(s["gaze_to_photon_ms_p50"].get<double>(), 20.0);
  EXPECT_DOUBLE_EQ(s["gaze_to_photon_ms_p99"].get<double>(), 30.0);
  EXPECT_NEAR(s["levels"][0]["triangles_max_over_mean"].get<double>(), 1.1, 1e-9);
}

TEST(StatsMergeTest, FrameLockedPacketQueuedBeforeItsGrantCountsFromTheGrant) {
  std::vector<CompositorStats> in(1);
  // The packet arrived 2 s before the present, the grant 30 ms before it.
  in[0].lines = {line(1, 0, 1'000'000'000, 1, "2000000")};
  const auto m = mergeStats(demoOptions(), in);
  EXPECT_DOUBLE_EQ(m.json["frames"][0]["gaze_to_photon_ms"].get<double>(), 30.0);
  EXPECT_DOUBLE_EQ(m.json["frames"][0]["packet_to_photon_ms"].get<double>(), 2000.0);
  EXPECT_DOUBLE_EQ(m.json["summary"]["gaze_to_photon_ms_p50"].get<double>(), 30.0);
  EXPECT_DOUBLE_EQ(m.json["summary"]["packet_to_photon_ms_p99"].get<double>(), 2000.0);
}

TEST(StatsMergeTest, CutLinesAreSkippedAndARestartedCompositorsLaterLineWins) {
  std::vector<CompositorStats> in(2);
  in[0].compositor = 0;
  in[1].compositor = 1;
  in[0].lines = {line(1, 0, 1'000, 1, "null"), line(2, 0, 41'000, 1, "null"),
                 R"({"frame":3,"compo)", "", "not json"};
  in[1].lines = {line(1, 1, 1'000, 9.0, "null"), line(1, 1, 1'000, 4.0, "null")};
  const auto m = mergeStats(demoOptions(), in);
  EXPECT_EQ(m.skipped_lines, 2u);
  ASSERT_EQ(m.frames, (std::vector<uint64_t>{1, 2}));
  EXPECT_DOUBLE_EQ(m.json["frames"][0]["composite_ms"].get<double>(), 4.0);
  EXPECT_TRUE(m.json["frames"][0]["gaze_to_photon_ms"].is_null());
  // Compositor 1 never reported frame 2: its tiles are missing, the frame is degraded.
  EXPECT_TRUE(m.json["frames"][1]["degraded"].get<bool>());
  EXPECT_EQ(m.json["frames"][1]["compositors"], 1);
  EXPECT_TRUE(m.json["summary"]["gaze_to_photon_ms_p50"].is_null());
  EXPECT_NE(summaryLine(m.json["summary"]).find("gaze-to-photon n/a"), std::string::npos);
}

TEST(StatsMergeTest, FullresHasOneWholeWallViewport) {
  std::vector<CompositorStats> in(1);
  in[0].lines = {line(1, 0, 1'000, 1, "5000")};
  const auto m = mergeStats(demoOptions("fullres"), in);
  EXPECT_EQ(m.json["mode"], "fullres");
  EXPECT_EQ(
      m.json["frames"][0]["viewports"],
      json::array({json(
          {{"level", 0}, {"x", 0}, {"y", 0}, {"width", 960}, {"height", 720}, {"scale", 1}})}));
}

TEST(StatsMergeTest, PercentileAndMedian) {
  EXPECT_DOUBLE_EQ(percentile({}, 0.5), 0.0);
  EXPECT_DOUBLE_EQ(percentile({5, 1, 3}, 0.5), 3.0);
  std::vector<double> hundred;
  for (int i = 1; i <= 100; ++i) hundred.push_back(i);
  EXPECT_DOUBLE_EQ(percentile(hundred, 0.99), 99.0);
  EXPECT_DOUBLE_EQ(percentile(hundred, 1.0), 100.0);
  EXPECT_DOUBLE_EQ(median({4, 1, 3, 2}), 2.5);
  EXPECT_DOUBLE_EQ(median({7}), 7.0);
}

TEST(StatsMergeTest, SummaryLineSaysFramesFrameTimeAndLatency) {
  json s = {{"frames", 120},
            {"frame_ms_median", 41.25},
            {"fps", 24.24},
            {"gaze_to_photon_ms_p50", 63.0},
            {"gaze_to_photon_ms_p99", 88.1},
            {"frames_degraded", 2}};
  EXPECT_EQ(summaryLine(s),
            "120 frames, median frame 41.2 ms (24.2 fps), gaze-to-photon p50 63.0 ms / p99 "
            "88.1 ms, 2 degraded");
}

}  // namespace
}  // namespace metawall::launch

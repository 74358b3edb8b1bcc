// Merging the compositors' stats lines into stats.json (tools/launch stats_merge.h): per-frame
// fields as docs/ARCHITECTURE.md names them, the maxima, sums and unions across compositors, frame
// time from the master's swaps, and a summary with medians and percentiles.
#include <gtest/gtest.h>

#include <google/protobuf/util/json_util.h>

#include <algorithm>
#include <cmath>
#include <string>
#include <vector>

#include <fmt/format.h>

#include "metawall/launch/stats_merge.h"
#include "metawall/v1/frame_stats.pb.h"

namespace metawall::launch {
namespace {

using nlohmann::json;

// demo-3x3: 3 x 3 tiles of 320 x 240, scales 1, 2, 3.
StatsMergeOptions demoOptions(wall::ViewMode mode = wall::ViewMode::kFoveated) {
  StatsMergeOptions o;
  o.mode = mode;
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
  const auto m = mergeStats(demoOptions(wall::ViewMode::kFullres), in);
  EXPECT_EQ(m.json["mode"], "fullres");
  EXPECT_EQ(
      m.json["frames"][0]["viewports"],
      json::array({json(
          {{"level", 0}, {"x", 0}, {"y", 0}, {"width", 960}, {"height", 720}, {"scale", 1}})}));
}

// A line with the governor's fields: `lod`, `quality_step` and `tau_px` at the top level (the
// last two left out for "" / "null"), and for renderer 0 its partition and seam-band passes.
std::string governedLine(uint64_t frame, uint32_t compositor, std::string lod, std::string quality,
                         std::string tau, uint64_t partition, uint64_t band) {
  std::string extra = fmt::format(R"("lod":"{}",)", lod);
  if (quality != "null") extra += fmt::format(R"("quality_step":{},)", quality);
  if (!tau.empty()) extra += fmt::format(R"("tau_px":{},)", tau);
  return fmt::format(
      R"({{"frame":{},"compositor":{},{}"degraded":false,"missing_renderers":[],)"
      R"("composite_ms":1,"release_time_us":{},"present_time_us":0,"gaze_px":null,)"
      R"("gaze_to_photon_us":null,"renderers":[)"
      R"({{"id":0,"level":0,"render_us":0,"triangles_drawn":{},"partition_triangles":{},)"
      R"("band_triangles":{},"bytes":10,"viewport_x":0,"viewport_y":0,"scale":1,"cpu_us":0}},)"
      R"({{"id":5,"level":2,"render_us":0,"triangles_drawn":700,"bytes":10,"viewport_x":0,)"
      R"("viewport_y":0,"scale":3,"cpu_us":0}}]}})",
      frame, compositor, extra, 1'000'000 + frame * 40'000, partition + band, partition, band);
}

TEST(StatsMergeTest, GovernorFieldsComeFromTheMastersLineAndPassesFromTheRenderers) {
  std::vector<CompositorStats> in(2);
  in[0].compositor = 0;
  in[1].compositor = 1;
  // The master (0) steps quality 0, 2, 2, 1 and says its renderer 0 drew 4000 + 100 x frame;
  // compositor 1 says otherwise: its governor fields must not count, its smaller passes lose.
  const std::vector<std::string> steps = {"0", "2", "2", "1"};
  for (uint64_t f = 1; f <= 4; ++f) {
    in[0].lines.push_back(governedLine(f, 0, f < 3 ? "cluster" : "exact", steps[f - 1],
                                       "[1.5,3.0,6.25]", 4000, 100 * f));
    in[1].lines.push_back(governedLine(f, 1, "exact", "7", "[9]", 3000, 50));
  }
  const auto m = mergeStats(demoOptions(), in);
  const json& f1 = m.json["frames"][0];
  EXPECT_EQ(f1["lod"], "cluster");
  EXPECT_EQ(m.json["frames"][2]["lod"], "exact");
  EXPECT_EQ(f1["quality"], 0);
  EXPECT_EQ(m.json["frames"][1]["quality"], 2);
  EXPECT_EQ(f1["tau_px"], json::array({1.5, 3.0, 6.25}));
  // Each pass is the max over compositors, as triangles_drawn (their sum) is.
  EXPECT_EQ(f1["renderers"][0]["partition_triangles"], 4000);
  EXPECT_EQ(f1["renderers"][0]["band_triangles"], 100);
  EXPECT_EQ(f1["renderers"][0]["triangles_drawn"], 4100);
  EXPECT_EQ(m.json["frames"][3]["renderers"][0]["band_triangles"], 400);
  // Renderer 5's lines have no passes: the keys are left out, not 0.
  EXPECT_FALSE(f1["renderers"][1].contains("partition_triangles"));
  EXPECT_FALSE(f1["renderers"][1].contains("band_triangles"));
  const json& s = m.json["summary"];
  EXPECT_EQ(s["quality_changes"], 2);  // 0 -> 2 and 2 -> 1
  // The busiest renderer's triangles per frame: 4100, 4200, 4300, 4400.
  EXPECT_EQ(s["busiest_triangles_median"], 4250);
}

TEST(StatsMergeTest, GovernorFieldsAreLeftOutWhereTheMastersLineLacksThem) {
  std::vector<CompositorStats> in(2);
  in[0].compositor = 0;
  in[1].compositor = 1;
  // Frame 1: the master has no quality and an empty tau_px; frame 2: only compositor 1 reported
  // it; frame 3: the master's quality 3 (the first one seen: no change).
  in[0].lines = {governedLine(1, 0, "exact", "null", "[]", 10, 0),
                 governedLine(3, 0, "exact", "3", "", 10, 0)};
  in[1].lines = {governedLine(1, 1, "cluster", "1", "[2]", 10, 0),
                 governedLine(2, 1, "cluster", "1", "[2]", 10, 0)};
  const auto m = mergeStats(demoOptions(), in);
  const json& frames = m.json["frames"];
  ASSERT_EQ(frames.size(), 3u);
  EXPECT_EQ(frames[0]["lod"], "exact");
  EXPECT_FALSE(frames[0].contains("quality"));
  EXPECT_FALSE(frames[0].contains("tau_px"));
  EXPECT_FALSE(frames[1].contains("lod"));
  EXPECT_FALSE(frames[1].contains("quality"));
  EXPECT_FALSE(frames[1].contains("tau_px"));
  EXPECT_EQ(frames[2]["quality"], 3);
  EXPECT_FALSE(frames[2].contains("tau_px"));
  EXPECT_EQ(m.json["summary"]["quality_changes"], 0);

  // Lines from before the governor: no keys per frame, and no count of changes.
  std::vector<CompositorStats> old(1);
  old[0].lines = {line(1, 0, 1'000, 1, "null"), line(2, 0, 41'000, 1, "null")};
  const auto o = mergeStats(demoOptions(), old);
  for (const char* key : {"lod", "quality", "tau_px"}) {
    EXPECT_FALSE(o.json["frames"][0].contains(key)) << key;
  }
  EXPECT_FALSE(o.json["frames"][0]["renderers"][0].contains("partition_triangles"));
  EXPECT_TRUE(o.json["summary"]["quality_changes"].is_null());
  EXPECT_EQ(o.json["summary"]["busiest_triangles_median"], 5000);
}

// A line as the compositor writes it: v1::FrameStats in protobuf's JSON mapping, every field
// printed, 64-bit integers as strings.
std::string protoLine(const v1::FrameStats& m) {
  google::protobuf::util::JsonPrintOptions options;
  options.preserve_proto_field_names = true;
  options.always_print_primitive_fields = true;
  std::string out;
  EXPECT_TRUE(google::protobuf::util::MessageToJsonString(m, &out, options).ok());
  return out;
}

TEST(StatsMergeTest, ReadsTheCompositorsJsonMappingWithIntegersAsStrings) {
  // Microsecond times beyond 2^32 (today's wall clock), which the mapping writes as strings.
  constexpr uint64_t kT0 = 1'765'000'000'000'000;
  std::vector<CompositorStats> in(1);
  for (uint64_t f = 1; f <= 2; ++f) {
    v1::FrameStats m;
    m.set_frame(f);
    m.set_composite_ms(1.5);
    m.set_release_time_us(kT0 + f * 40'000);
    m.set_present_time_us(kT0 + f * 40'000 + 1000);
    m.set_grant_time_us(kT0 + f * 40'000 - 29'000);
    m.set_gaze_arrival_time_us(kT0 + f * 40'000 - 9000);
    m.set_gaze_to_photon_us(10'000);
    m.set_lod("cluster");
    m.set_quality_step(static_cast<uint32_t>(f));
    m.add_tau_px(1.0);
    m.add_tau_px(0.625);
    // Frame 2's gaze is not finite (network input): no gaze, as a null was.
    m.add_gaze_px(f == 1 ? 480.0 : std::nan(""));
    m.add_gaze_px(360.0);
    auto* r = m.add_renderers();
    r->set_id(0);
    r->set_triangles_drawn(5000);
    r->set_partition_triangles(4000);
    r->set_band_triangles(1000);
    r->set_bytes(100);
    r->set_scale(1);
    in[0].lines.push_back(protoLine(m));
  }
  ASSERT_NE(in[0].lines[0].find("\"frame\":\"1\""), std::string::npos) << in[0].lines[0];
  const auto m = mergeStats(demoOptions(), in);
  EXPECT_EQ(m.skipped_lines, 0u);
  ASSERT_EQ(m.frames, (std::vector<uint64_t>{1, 2}));
  const json& f = m.json["frames"];
  EXPECT_DOUBLE_EQ(f[1]["frame_ms"].get<double>(), 40.0);
  EXPECT_DOUBLE_EQ(f[0]["gaze_to_photon_ms"].get<double>(), 10.0);
  EXPECT_DOUBLE_EQ(f[0]["packet_to_photon_ms"].get<double>(), 10.0);
  EXPECT_EQ(f[0]["gaze_px"], json::array({480.0, 360.0}));
  EXPECT_TRUE(f[1]["gaze_px"].is_null());
  EXPECT_EQ(f[0]["lod"], "cluster");
  EXPECT_EQ(f[0]["quality"], 1);
  // tau as the lines used to hold it: a whole number stays an integer in stats.json.
  EXPECT_EQ(f[0]["tau_px"].dump(), "[1,0.625]");
  EXPECT_EQ(f[0]["renderers"][0]["partition_triangles"], 4000);
  EXPECT_EQ(f[0]["renderers"][0]["band_triangles"], 1000);
  EXPECT_EQ(m.json["summary"]["quality_changes"], 1);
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

// A frame-locked line for `frame` whose state came from script frame `state_frame` ("" leaves
// the field out, as lines written before it did).
std::string stateLine(uint64_t frame, uint32_t compositor, std::string state_frame) {
  std::string extra;
  if (!state_frame.empty()) extra = fmt::format(R"("state_frame":"{}",)", state_frame);
  return fmt::format(
      R"({{"frame":"{}","compositor":{},{}"degraded":false,"missing_renderers":[],)"
      R"("composite_ms":1,"release_time_us":"{}","present_time_us":"0","gaze_px":[1,1],)"
      R"("renderers":[{{"id":0,"level":0,"bytes":10,"viewport_x":0,"viewport_y":0,"scale":1}}]}})",
      frame, compositor, extra, 1'000'000 + frame * 40'000);
}

// Frame N of a frame-locked run shows script frame N: a frame that shows another (stated lost
// its packet, a renderer drew an older state) is off-script and degraded, and the summary counts
// it. One compositor that saw an older state is enough.
TEST(StatsMergeTest, AFrameLockedFrameThatDidNotShowItsScriptFrameIsOffScriptAndDegraded) {
  std::vector<CompositorStats> in(2);
  in[0].compositor = 0;
  in[1].compositor = 1;
  // Frames 1..8: frame 4 shows frame 3's state (its packet was lost), frame 5 shows no script
  // state at all (a restarted stated without the device), frame 6 is right on compositor 0 only.
  const std::vector<std::string> seen0 = {"1", "2", "3", "3", "0", "6", "7", "8"};
  const std::vector<std::string> seen1 = {"1", "2", "3", "3", "0", "5", "7", "8"};
  for (uint64_t f = 1; f <= 8; ++f) {
    in[0].lines.push_back(stateLine(f, 0, seen0[f - 1]));
    in[1].lines.push_back(stateLine(f, 1, seen1[f - 1]));
  }
  const auto m = mergeStats(demoOptions(), in);
  const json& frames = m.json["frames"];
  ASSERT_EQ(frames.size(), 8u);
  for (size_t i = 0; i < 8; ++i) {
    SCOPED_TRACE(frames[i].dump());
    const bool off = i == 3 || i == 4 || i == 5;
    EXPECT_EQ(frames[i]["off_script"].get<bool>(), off);
    EXPECT_EQ(frames[i]["degraded"].get<bool>(), off);
  }
  EXPECT_EQ(frames[3]["state_frame"], 3);
  EXPECT_EQ(frames[4]["state_frame"], 0);
  EXPECT_EQ(frames[5]["state_frame"], 5);  // the stalest compositor's
  EXPECT_EQ(m.json["summary"]["frames_off_script"], 3);
  EXPECT_EQ(m.json["summary"]["frames_degraded"], 3);
  const std::string summary = summaryLine(m.json["summary"]);
  EXPECT_NE(summary.find("3 degraded (3 off-script)"), std::string::npos) << summary;
}

// After the script's last frame the handheld sends that frame's state for every later frame: those
// frames expect it, not their own number.
TEST(StatsMergeTest, FramesAfterTheScriptsEndExpectItsLastFrame) {
  std::vector<CompositorStats> in(1);
  for (uint64_t f = 1; f <= 6; ++f) {
    in[0].lines.push_back(stateLine(f, 0, std::to_string(std::min<uint64_t>(f, 4))));
  }
  StatsMergeOptions o = demoOptions();
  o.script_frames = 4;
  auto m = mergeStats(o, in);
  EXPECT_EQ(m.json["summary"]["frames_off_script"], 0);
  EXPECT_EQ(m.json["summary"]["frames_degraded"], 0);
  for (const json& f : m.json["frames"]) EXPECT_FALSE(f["off_script"].get<bool>()) << f.dump();
  EXPECT_NE(summaryLine(m.json["summary"]).find("0 degraded (0 off-script)"), std::string::npos);
  // Told a longer path, frames 5 and 6 expect themselves.
  o.script_frames = 6;
  m = mergeStats(o, in);
  EXPECT_EQ(m.json["summary"]["frames_off_script"], 2);
  EXPECT_TRUE(m.json["frames"][4]["off_script"].get<bool>());
  EXPECT_TRUE(m.json["frames"][5]["degraded"].get<bool>());
  // Not told: the path may have ended at the newest state shown (4), so frames 5 and 6 are not
  // judged; the others are.
  o.script_frames = 0;
  m = mergeStats(o, in);
  EXPECT_EQ(m.json["summary"]["frames_off_script"], 0);
  EXPECT_EQ(m.json["summary"]["frames_degraded"], 0);
  EXPECT_FALSE(m.json["frames"][3]["off_script"].get<bool>());
  EXPECT_FALSE(m.json["frames"][4].contains("off_script"));
  EXPECT_EQ(m.json["frames"][5]["state_frame"], 4);
}

// Not told the path's end, a frame that showed an older state before the newest state of the run
// is still judged: a stale stretch in the middle of a run is off-script.
TEST(StatsMergeTest, WithoutThePathsEndAStaleStretchBeforeTheNewestStateIsOffScript) {
  std::vector<CompositorStats> in(1);
  const std::vector<uint64_t> shown = {1, 2, 2, 2, 5, 6};
  for (uint64_t f = 1; f <= 6; ++f)
    in[0].lines.push_back(stateLine(f, 0, std::to_string(shown[f - 1])));
  const auto m = mergeStats(demoOptions(), in);
  EXPECT_EQ(m.json["summary"]["frames_off_script"], 2);
  EXPECT_TRUE(m.json["frames"][2]["off_script"].get<bool>());
  EXPECT_TRUE(m.json["frames"][3]["off_script"].get<bool>());
  EXPECT_FALSE(m.json["frames"][4]["off_script"].get<bool>());
}

// A run whose frames never had the handheld's state (none reached stated) is off-script
// throughout, told the path's end or not.
TEST(StatsMergeTest, FramesWithoutAnyFrameLockedStateAreOffScript) {
  std::vector<CompositorStats> in(1);
  for (uint64_t f = 1; f <= 5; ++f) in[0].lines.push_back(stateLine(f, 0, "0"));
  const auto m = mergeStats(demoOptions(), in);
  EXPECT_EQ(m.json["summary"]["frames_off_script"], 5);
  EXPECT_EQ(m.json["summary"]["frames_degraded"], 5);
}

// Lines without state_frame (older compositors) and runs that are not frame-locked judge no
// frame: the summary says so with null, not with 0, and its line says nothing of the script.
TEST(StatsMergeTest, FramesWithoutAStateFrameOrARunNotFrameLockedAreNotJudged) {
  std::vector<CompositorStats> in(1);
  for (uint64_t f = 1; f <= 3; ++f) in[0].lines.push_back(stateLine(f, 0, ""));
  auto m = mergeStats(demoOptions(), in);
  EXPECT_TRUE(m.json["summary"]["frames_off_script"].is_null());
  EXPECT_FALSE(m.json["frames"][0].contains("off_script"));
  EXPECT_FALSE(m.json["frames"][0].contains("state_frame"));
  EXPECT_EQ(summaryLine(m.json["summary"]).find("off-script"), std::string::npos);

  in[0].lines.clear();
  for (uint64_t f = 1; f <= 3; ++f) in[0].lines.push_back(stateLine(f, 0, "0"));
  StatsMergeOptions o = demoOptions();
  o.frame_locked = false;
  m = mergeStats(o, in);
  EXPECT_TRUE(m.json["summary"]["frames_off_script"].is_null());
  EXPECT_EQ(m.json["summary"]["frames_degraded"], 0);
  EXPECT_EQ(m.json["frames"][0]["state_frame"], 0);
  EXPECT_FALSE(m.json["frames"][0].contains("off_script"));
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
  s["frames_off_script"] = 1;
  EXPECT_EQ(summaryLine(s),
            "120 frames, median frame 41.2 ms (24.2 fps), gaze-to-photon p50 63.0 ms / p99 "
            "88.1 ms, 2 degraded (1 off-script)");
}

// A real-time run: each frame records where the trace's gaze was at its swap (its newest row by
// the latest present time), how far that was from the gaze it was drawn for, and whether the
// fovea (level 0's viewport less the seam band) held it; frames before the trace began, none.
TEST(StatsMergeTest, ARealtimeRunSaysWhereTheTracesGazeWasAtEachSwap) {
  StatsMergeOptions o = demoOptions();
  o.geometry.width_m = 2.6;
  o.geometry.height_m = 1.95;
  o.geometry.viewer_distance_m = 2.0;
  o.frame_locked = false;
  o.border_band_px = 4;
  o.trace = {{0.0, 0.5, 0.5}, {0.05, 0.9, 0.5}};
  o.trace_start_us = 1'002'000;
  std::vector<CompositorStats> in(1);
  // Swaps (presents) at 1.001 s (before the trace), 1.034 s and 1.067 s.
  for (uint64_t f = 1; f <= 3; ++f)
    in[0].lines.push_back(line(f, 0, 1'000'000 + (f - 1) * 33'000, 1.0, "20000"));
  const auto m = mergeStats(o, in);
  const json& frames = m.json["frames"];
  ASSERT_EQ(frames.size(), 3u);
  EXPECT_FALSE(frames[0].contains("true_gaze_px"));
  EXPECT_EQ(frames[1]["true_gaze_px"], json::array({480.0, 360.0}));  // row 0: the drawn gaze
  EXPECT_DOUBLE_EQ(frames[1]["gaze_error_deg"].get<double>(), 0.0);
  EXPECT_TRUE(frames[1]["true_gaze_in_fovea"].get<bool>());
  EXPECT_NEAR(frames[2]["true_gaze_px"][0].get<double>(), 864.0, 1e-9);  // row 1, off level 0
  EXPECT_NEAR(frames[2]["gaze_error_deg"].get<double>(), std::atan(0.4 * 2.6 / 2.0) * 180 / M_PI,
              1e-3);
  EXPECT_FALSE(frames[2]["true_gaze_in_fovea"].get<bool>());
  const json& r = m.json["summary"]["realtime"];
  EXPECT_EQ(r["frames"], 2);
  EXPECT_DOUBLE_EQ(r["in_fovea_share"].get<double>(), 0.5);
  EXPECT_NEAR(r["gaze_error_deg_p99"].get<double>(), 27.474, 1e-3);
  EXPECT_FALSE(frames[1].contains("off_script"));  // nothing is frame-locked
  EXPECT_NE(summaryLine(m.json["summary"])
                .find("the trace's gaze at the swap in the fovea in "
                      "50.0% of 2 frames"),
            std::string::npos)
      << summaryLine(m.json["summary"]);
}

// Where the time goes: the stages along the renderer whose fragment came last to the compositor
// that presented last, each from one point to the next, adding up to send-to-photon.
TEST(StatsMergeTest, StagesFollowTheCriticalRendererAndAddUpToSendToPhoton) {
  constexpr uint64_t kT0 = 1'765'000'000'000'000;
  auto frameLine = [&](uint64_t frame, uint32_t compositor, uint64_t late_us) {
    const uint64_t t = kT0 + frame * 40'000;
    v1::FrameStats m;
    m.set_frame(frame);
    m.set_compositor(compositor);
    m.set_release_time_us(t + 28'000);
    m.set_skew_us(static_cast<int64_t>(late_us) + 500);
    m.set_gaze_arrival_time_us(t + 1'000);
    m.set_composite_done_time_us(t + 25'000 + late_us);
    m.set_present_time_us(t + 31'000 + late_us);
    for (uint32_t id : {0u, 1u}) {
      auto* r = m.add_renderers();
      r->set_id(id);
      v1::FrameTimes& times = *r->mutable_times();
      times.set_gaze_send_us(t);
      times.set_latch_us(t + 3'000);
      times.set_render_start_us(t + 4'000);
      // Renderer 1 draws 6 ms longer: its fragment is the one the frame waited for.
      times.set_render_end_us(t + 10'000 + id * 6'000);
      times.set_readback_end_us(t + 12'000 + id * 6'000);
      times.set_sent_us(t + 13'000 + id * 6'000);
      r->set_arrival_time_us(t + 14'000 + id * 6'000 + late_us);
    }
    return protoLine(m);
  };
  std::vector<CompositorStats> in(2);
  in[0].compositor = 0;
  in[1].compositor = 1;
  for (uint64_t f = 1; f <= 4; ++f) {
    in[0].lines.push_back(frameLine(f, 0, 0));
    // Compositor 1 presents frame 4 a millisecond later: its line is the one that counts.
    in[1].lines.push_back(frameLine(f, 1, f == 4 ? 1'000 : 0));
  }
  // An older line without times: no stages rather than made-up ones.
  v1::FrameStats old;
  old.set_frame(5);
  old.set_present_time_us(kT0 + 5 * 40'000);
  old.add_renderers()->set_id(0);
  in[0].lines.push_back(protoLine(old));

  const auto m = mergeStats(demoOptions(), in);
  const json& frames = m.json["frames"];
  ASSERT_EQ(frames.size(), 5u);
  const json& st = frames[3]["stages_ms"];
  EXPECT_EQ(frames[3]["critical_renderer"], 1);
  EXPECT_DOUBLE_EQ(st["to_stated"].get<double>(), 1.0);
  EXPECT_DOUBLE_EQ(st["at_stated"].get<double>(), 2.0);
  EXPECT_DOUBLE_EQ(st["to_render"].get<double>(), 1.0);
  EXPECT_DOUBLE_EQ(st["render"].get<double>(), 12.0);
  EXPECT_DOUBLE_EQ(st["readback"].get<double>(), 2.0);
  EXPECT_DOUBLE_EQ(st["encode"].get<double>(), 1.0);
  EXPECT_DOUBLE_EQ(st["transfer"].get<double>(), 2.0);  // compositor 1's, a millisecond late
  EXPECT_DOUBLE_EQ(st["composite"].get<double>(), 5.0);
  EXPECT_DOUBLE_EQ(st["release"].get<double>(), 3.5);  // at 28.5 ms on its clock
  EXPECT_DOUBLE_EQ(st["scanout"].get<double>(), 2.5);
  double sum = 0;
  for (const auto& [name, ms] : st.items()) sum += ms.get<double>();
  EXPECT_DOUBLE_EQ(sum, 32.0);  // present - send
  EXPECT_FALSE(frames[4].contains("stages_ms"));
  EXPECT_FALSE(frames[4].contains("critical_renderer"));

  const json& s = m.json["summary"]["stages_ms"];
  ASSERT_EQ(s.size(), kStageNames.size());
  EXPECT_DOUBLE_EQ(s["transfer"]["p50"].get<double>(), 1.0);
  EXPECT_DOUBLE_EQ(s["transfer"]["p99"].get<double>(), 2.0);
  const std::string stages = stagesLine(m.json["summary"]);
  EXPECT_EQ(stages.rfind("where the time goes, p50 / p99 ms: to_stated 1.0/1.0 at_stated", 0), 0u)
      << stages;
  EXPECT_NE(stages.find("transfer 1.0/2.0 composite 5.0/5.0 release 3.5/3.5 scanout 2.5/2.5"),
            std::string::npos)
      << stages;
  EXPECT_EQ(stagesLine(json::object()), "");
}

// A line of a wall with several viewers: `viewers` is the line's FrameViewer list (JSON, or "" to
// leave it out); the line's own gaze_px is (100.5, 50.25), viewer 1's, whose fragment came newest.
// Renderers 0 (level 0 at (320, 240)), 2 (level 1 at (160, 120) s=2) and 5 (level 2 at (0, 0)
// s=3) drew viewer 0's pyramid, renderer 1 (level 0 at (0, 0)) viewer 1's fovea.
std::string viewersLine(uint64_t frame, uint32_t compositor, const std::string& viewers) {
  return fmt::format(
      R"({{"frame":{},"compositor":{},"degraded":false,"missing_renderers":[],)"
      R"("composite_ms":1,"release_time_us":{},"present_time_us":0,)"
      R"("gaze_px":[100.5,50.25],{}"renderers":[)"
      R"({{"id":0,"level":0,"render_us":0,"triangles_drawn":10,"bytes":10,"viewport_x":320,)"
      R"("viewport_y":240,"scale":1,"cpu_us":0,"viewer":0}},)"
      R"({{"id":1,"level":0,"render_us":0,"triangles_drawn":10,"bytes":10,"viewport_x":0,)"
      R"("viewport_y":0,"scale":1,"cpu_us":0,"viewer":1}},)"
      R"({{"id":2,"level":1,"render_us":0,"triangles_drawn":10,"bytes":10,"viewport_x":160,)"
      R"("viewport_y":120,"scale":2,"cpu_us":0,"viewer":0}},)"
      R"({{"id":5,"level":2,"render_us":0,"triangles_drawn":10,"bytes":10,"viewport_x":0,)"
      R"("viewport_y":0,"scale":3,"cpu_us":0,"viewer":0}}]}})",
      frame, compositor, 1'000'000 + frame * 40'000,
      viewers.empty() ? std::string() : fmt::format(R"("viewers":{},)", viewers));
}

// Three viewers: devices 1 and 2 served, a third without a device and without renderers.
const std::string kThreeViewers =
    R"([{"device":1,"gaze_x_px":480,"gaze_y_px":360,"served":true},)"
    R"({"device":2,"gaze_x_px":100.5,"gaze_y_px":50.25,"served":true},)"
    R"({"gaze_x_px":900,"gaze_y_px":700,"served":false}])";

TEST(StatsMergeTest, SeveralViewersEachGetTheirGazeViewportsAndRenderers) {
  std::vector<CompositorStats> in(2);
  in[0].compositor = 0;
  in[1].compositor = 1;
  in[0].lines = {viewersLine(1, 0, kThreeViewers)};
  in[1].lines = {viewersLine(1, 1, kThreeViewers)};
  const auto m = mergeStats(demoOptions(), in);
  ASSERT_EQ(m.frames, (std::vector<uint64_t>{1}));
  const json& f = m.json["frames"][0];
  // The frame's gaze and viewports are viewer 0's, not the newest fragment's (viewer 1's).
  EXPECT_EQ(f["gaze_px"], json::array({480.0, 360.0}));
  ASSERT_EQ(f["viewports"].size(), 3u);
  EXPECT_EQ(
      f["viewports"][0],
      json({{"level", 0}, {"x", 320}, {"y", 240}, {"width", 320}, {"height", 240}, {"scale", 1}}));

  ASSERT_TRUE(f.contains("viewers"));
  const json& v = f["viewers"];
  ASSERT_EQ(v.size(), 3u);
  EXPECT_EQ(v[0]["device"], 1);
  EXPECT_EQ(v[0]["gaze_px"], json::array({480.0, 360.0}));
  EXPECT_EQ(v[0]["served"], true);
  EXPECT_EQ(v[0]["renderers"], json::array({0, 2, 5}));
  EXPECT_EQ(v[0]["viewports"], json::array({json({{"level", 0},
                                                  {"x", 320},
                                                  {"y", 240},
                                                  {"width", 320},
                                                  {"height", 240},
                                                  {"scale", 1}}),
                                            json({{"level", 1},
                                                  {"x", 160},
                                                  {"y", 120},
                                                  {"width", 640},
                                                  {"height", 480},
                                                  {"scale", 2}}),
                                            json({{"level", 2},
                                                  {"x", 0},
                                                  {"y", 0},
                                                  {"width", 960},
                                                  {"height", 720},
                                                  {"scale", 3}})}));
  EXPECT_EQ(v[1]["device"], 2);
  EXPECT_EQ(v[1]["gaze_px"], json::array({100.5, 50.25}));
  EXPECT_EQ(v[1]["renderers"], json::array({1}));
  EXPECT_EQ(
      v[1]["viewports"],
      json::array({json(
          {{"level", 0}, {"x", 0}, {"y", 0}, {"width", 320}, {"height", 240}, {"scale", 1}})}));
  EXPECT_TRUE(v[2]["device"].is_null());
  EXPECT_EQ(v[2]["served"], false);
  EXPECT_EQ(v[2]["viewports"], json::array());
  EXPECT_EQ(v[2]["renderers"], json::array());

  // Each renderer says whose pyramid it drew.
  ASSERT_EQ(f["renderers"].size(), 4u);
  EXPECT_EQ(f["renderers"][0]["viewer"], 0);
  EXPECT_EQ(f["renderers"][1]["viewer"], 1);
  EXPECT_EQ(f["renderers"][3]["viewer"], 0);
  EXPECT_EQ(m.json["summary"]["viewers_max"], 3);
}

// The viewers come from the master's line, else another compositor's (the master's line left
// them out, or the master did not report the frame).
TEST(StatsMergeTest, ViewersComeFromTheMastersLineElseAnotherCompositors) {
  const std::string two = R"([{"device":4,"gaze_x_px":10,"gaze_y_px":20,"served":true},)"
                          R"({"device":7,"gaze_x_px":30,"gaze_y_px":40,"served":true}])";
  const std::string master_two = R"([{"device":4,"gaze_x_px":50,"gaze_y_px":60,"served":true},)"
                                 R"({"device":7,"gaze_x_px":30,"gaze_y_px":40,"served":false}])";
  std::vector<CompositorStats> in(2);
  in[0].compositor = 0;
  in[1].compositor = 1;
  in[0].lines = {viewersLine(1, 0, master_two), viewersLine(2, 0, "")};
  in[1].lines = {viewersLine(1, 1, two), viewersLine(2, 1, two), viewersLine(3, 1, two)};
  const auto m = mergeStats(demoOptions(), in);
  ASSERT_EQ(m.frames, (std::vector<uint64_t>{1, 2, 3}));
  const json& frames = m.json["frames"];
  EXPECT_EQ(frames[0]["viewers"][0]["gaze_px"], json::array({50.0, 60.0}));
  EXPECT_EQ(frames[0]["viewers"][1]["served"], false);
  EXPECT_EQ(frames[0]["gaze_px"], json::array({50.0, 60.0}));
  EXPECT_EQ(frames[1]["viewers"][0]["device"], 4);
  EXPECT_EQ(frames[1]["viewers"][0]["gaze_px"], json::array({10.0, 20.0}));
  EXPECT_EQ(frames[1]["gaze_px"], json::array({10.0, 20.0}));
  EXPECT_EQ(frames[2]["viewers"].size(), 2u);
  // A float's gaze as its shortest text reads: 216.00002, not 216.00001525878906.
  std::vector<CompositorStats> odd(1);
  odd[0].lines = {
      viewersLine(1, 0, R"([{"device":1,"gaze_x_px":288,"gaze_y_px":216.00002,"served":true}])")};
  const auto o = mergeStats(demoOptions(), odd);
  EXPECT_EQ(o.json["frames"][0]["gaze_px"], json::array({288.0, 216.00002}));
  EXPECT_EQ(o.json["frames"][0]["viewers"][0]["gaze_px"], json::array({288.0, 216.00002}));
  EXPECT_EQ(m.json["summary"]["viewers_max"], 2);
}

// One viewer (lines without viewers, renderers without a viewer): stats.json as before, with no
// viewers, no renderer's viewer and no viewers_max; the gaze the newest fragment's.
TEST(StatsMergeTest, OneViewerLeavesTheViewerFieldsOut) {
  std::vector<CompositorStats> in(1);
  in[0].lines = {line(1, 0, 1'000'000, 1.0, "20000"), line(2, 0, 1'040'000, 1.0, "20000")};
  const auto m = mergeStats(demoOptions(), in);
  for (const json& f : m.json["frames"]) {
    EXPECT_FALSE(f.contains("viewers"));
    EXPECT_EQ(f["gaze_px"], json::array({480.0, 360.0}));
    for (const json& r : f["renderers"]) EXPECT_FALSE(r.contains("viewer"));
  }
  EXPECT_FALSE(m.json["summary"].contains("viewers_max"));
  // A frame of several viewers' renderers but no viewers list: every renderer's viewport counts,
  // as before (the lines' gaze, the first placement of each level).
  std::vector<CompositorStats> old(1);
  old[0].lines = {viewersLine(1, 0, "")};
  const auto o = mergeStats(demoOptions(), old);
  const json& f = o.json["frames"][0];
  EXPECT_FALSE(f.contains("viewers"));
  EXPECT_EQ(f["gaze_px"], json::array({100.5, 50.25}));
  EXPECT_EQ(f["viewports"][0]["x"], 0);
  EXPECT_EQ(f["renderers"][1]["viewer"], 1);
  EXPECT_FALSE(o.json["summary"].contains("viewers_max"));
}

}  // namespace
}  // namespace metawall::launch

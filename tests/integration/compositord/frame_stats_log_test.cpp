// FrameStatsLog's JSON lines (daemons/compositord/frame_stats_log.h), read back as the launcher
// reads them, into v1::FrameStats with JsonStringToMessage: every field the launcher merges into
// stats.json, and input from the network (NaN gaze) that must not make the line unreadable.
#include <gtest/gtest.h>

#include <google/protobuf/util/json_util.h>

#include <cmath>
#include <cstdint>
#include <filesystem>
#include <fstream>
#include <limits>
#include <string>

#include "frame_stats_log.h"
#include "temp_dir.h"

namespace metawall::compositord {
namespace {

FrameStats sampleStats() {
  FrameStats s;
  s.frame = 7;
  s.compositor = 2;
  s.degraded = true;
  s.missing_renderers = {3};
  s.composite_ms = 1.25;
  s.bytes_in = 4096;
  s.skew_us = -3;
  s.release_time_us = 1'000'000;
  s.present_ms = 0.5;
  s.present_time_us = 1'020'000;
  s.grant_time_us = 990'000;
  s.has_gaze = true;
  s.gaze_x_px = 480.5;
  s.gaze_y_px = 360;
  s.gaze_arrival_time_us = 1'000'500;
  s.cluster_lod = true;
  s.quality_step = 2;
  s.tau_px = {0.5, 0.625};
  s.composite_done_time_us = 1'019'000;
  s.renderers = {{0, 0, 1500, 1000, 3000, 320, 240, 1, 2100, 100, {}, 1'010'000, std::nullopt, 700},
                 {4, 1, 900, 200, 1096, -160, 0, 2, 800, 0, {}, 1'012'000, std::nullopt, 90}};
  s.renderers[1].times.set_gaze_send_us(999'000);
  s.renderers[1].times.set_latch_us(1'001'000);
  s.renderers[1].times.set_render_start_us(1'002'000);
  s.renderers[1].times.set_render_end_us(1'006'000);
  s.renderers[1].times.set_readback_end_us(1'007'000);
  s.renderers[1].times.set_sent_us(1'008'000);
  return s;
}

v1::FrameStats parseLine(const std::string& line) {
  v1::FrameStats m;
  const auto status = google::protobuf::util::JsonStringToMessage(line, &m);
  EXPECT_TRUE(status.ok()) << status.ToString() << "\n" << line;
  return m;
}

TEST(FrameStatsLogTest, LineHoldsGazeLatencyAndRendererViewports) {
  const auto m = parseLine(formatFrameStats(sampleStats()));
  EXPECT_EQ(m.frame(), 7u);
  EXPECT_EQ(m.compositor(), 2u);
  EXPECT_TRUE(m.degraded());
  ASSERT_EQ(m.missing_renderers_size(), 1);
  EXPECT_EQ(m.missing_renderers(0), 3u);
  EXPECT_DOUBLE_EQ(m.composite_ms(), 1.25);
  EXPECT_EQ(m.bytes_in(), 4096u);
  EXPECT_EQ(m.skew_us(), -3);
  EXPECT_EQ(m.release_time_us(), 1'000'000u);
  EXPECT_DOUBLE_EQ(m.present_ms(), 0.5);
  EXPECT_EQ(m.present_time_us(), 1'020'000u);
  EXPECT_EQ(m.grant_time_us(), 990'000u);
  ASSERT_EQ(m.gaze_px_size(), 2);
  EXPECT_DOUBLE_EQ(m.gaze_px(0), 480.5);
  EXPECT_DOUBLE_EQ(m.gaze_px(1), 360.0);
  EXPECT_EQ(m.gaze_arrival_time_us(), 1'000'500u);
  ASSERT_TRUE(m.has_gaze_to_photon_us());
  EXPECT_EQ(m.gaze_to_photon_us(), 19'500);
  EXPECT_EQ(m.lod(), "cluster");
  EXPECT_EQ(m.quality_step(), 2u);
  ASSERT_EQ(m.tau_px_size(), 2);
  EXPECT_DOUBLE_EQ(m.tau_px(1), 0.625);
  ASSERT_EQ(m.renderers_size(), 2);
  EXPECT_EQ(m.renderers(1).id(), 4u);
  EXPECT_EQ(m.renderers(1).level(), 1u);
  EXPECT_EQ(m.renderers(1).viewport_x(), -160);
  EXPECT_EQ(m.renderers(1).scale(), 2u);
  EXPECT_EQ(m.renderers(0).render_us(), 1500u);
  EXPECT_EQ(m.renderers(0).triangles_drawn(), 1000u);
  EXPECT_EQ(m.renderers(0).bytes(), 3000u);
  EXPECT_EQ(m.renderers(0).cpu_us(), 2100u);
  EXPECT_EQ(m.renderers(0).band_triangles(), 100u);
  EXPECT_EQ(m.renderers(0).partition_triangles(), 900u);
  EXPECT_EQ(m.renderers(0).pixels(), 700u);
  // The frame's path: the renderer's times as its fragment said them, when this compositor had
  // each fragment, and when it had composited the frame.
  EXPECT_EQ(m.composite_done_time_us(), 1'019'000u);
  EXPECT_EQ(m.renderers(0).arrival_time_us(), 1'010'000u);
  EXPECT_EQ(m.renderers(1).arrival_time_us(), 1'012'000u);
  EXPECT_EQ(m.renderers(1).times().gaze_send_us(), 999'000u);
  EXPECT_EQ(m.renderers(1).times().latch_us(), 1'001'000u);
  EXPECT_EQ(m.renderers(1).times().render_end_us(), 1'006'000u);
  EXPECT_EQ(m.renderers(1).times().sent_us(), 1'008'000u);
  // One viewer: no viewers, no renderer's viewer.
  EXPECT_EQ(m.viewers_size(), 0);
  EXPECT_FALSE(m.renderers(1).has_viewer());
}

// Several viewers: the frame's viewers and each renderer's, as its fragments said them.
TEST(FrameStatsLogTest, LineNamesEveryViewerAndTheViewerOfEachRenderer) {
  FrameStats s = sampleStats();
  s.renderers[1].viewer = 1;
  s.renderers[0].viewer = 0;
  for (uint32_t device : {3u, 5u}) {
    v1::FrameViewer& v = s.viewers.emplace_back();
    v.set_device(device);
    v.set_gaze_x_px(100.0f * static_cast<float>(device));
    v.set_gaze_y_px(50.0f);
    v.set_served(true);
  }
  const auto m = parseLine(formatFrameStats(s));
  ASSERT_EQ(m.viewers_size(), 2);
  EXPECT_EQ(m.viewers(1).device(), 5u);
  EXPECT_FLOAT_EQ(m.viewers(1).gaze_x_px(), 500.0f);
  EXPECT_TRUE(m.viewers(0).served());
  ASSERT_TRUE(m.renderers(1).has_viewer());
  EXPECT_EQ(m.renderers(1).viewer(), 1u);
  EXPECT_EQ(m.renderers(0).viewer(), 0u);
}

TEST(FrameStatsLogTest, LineIsTheJsonMappingWithEveryFieldAndTheProtoNames) {
  FrameStats s = sampleStats();
  s.degraded = false;
  s.quality_step = 0;
  s.cluster_lod = false;
  const std::string line = formatFrameStats(s);
  EXPECT_EQ(line.find('\n'), std::string::npos);
  // 64-bit integers are strings in the mapping; 32-bit ones and doubles are numbers.
  EXPECT_NE(line.find("\"frame\":\"7\""), std::string::npos) << line;
  EXPECT_NE(line.find("\"skew_us\":\"-3\""), std::string::npos) << line;
  EXPECT_NE(line.find("\"gaze_to_photon_us\":\"19500\""), std::string::npos) << line;
  EXPECT_NE(line.find("\"compositor\":2"), std::string::npos) << line;
  EXPECT_NE(line.find("\"composite_ms\":1.25"), std::string::npos) << line;
  // Defaults are printed, not left out, and names are the proto's (not lowerCamelCase).
  EXPECT_NE(line.find("\"degraded\":false"), std::string::npos) << line;
  EXPECT_NE(line.find("\"quality_step\":0"), std::string::npos) << line;
  EXPECT_NE(line.find("\"lod\":\"exact\""), std::string::npos) << line;
  EXPECT_NE(line.find("\"band_triangles\":0"), std::string::npos) << line;
  EXPECT_EQ(line.find("qualityStep"), std::string::npos) << line;
}

TEST(FrameStatsLogTest, DoublesKeepTheRoundingTheLinesAlwaysHad) {
  FrameStats s = sampleStats();
  s.composite_ms = 0.123456;
  s.present_ms = 2.0004;
  s.gaze_x_px = 96.54;
  s.gaze_y_px = 71.96;
  s.tau_px = {0.623456, 12.34567};
  const auto m = parseLine(formatFrameStats(s));
  EXPECT_DOUBLE_EQ(m.composite_ms(), 0.123);
  EXPECT_DOUBLE_EQ(m.present_ms(), 2.0);
  EXPECT_DOUBLE_EQ(m.gaze_px(0), 96.5);
  EXPECT_DOUBLE_EQ(m.gaze_px(1), 72.0);
  EXPECT_DOUBLE_EQ(m.tau_px(0), 0.6235);
  EXPECT_DOUBLE_EQ(m.tau_px(1), 12.35);
}

TEST(FrameStatsLogTest, CountsSaturateAtThirtyTwoBits) {
  FrameStats s = sampleStats();
  s.bytes_in = uint64_t{1} << 40;
  s.renderers[0].triangles_drawn = uint64_t{5} << 32;
  const auto m = parseLine(formatFrameStats(s));
  EXPECT_EQ(m.bytes_in(), UINT32_MAX);
  EXPECT_EQ(m.renderers(0).triangles_drawn(), UINT32_MAX);
  EXPECT_EQ(m.renderers(0).bytes(), 3000u);
}

TEST(FrameStatsLogTest, NoArrivalTimeMeansNoLatencyAndNoFragmentMeansNoGaze) {
  FrameStats s = sampleStats();
  s.gaze_arrival_time_us = 0;
  EXPECT_FALSE(gazeToPhotonUs(s).has_value());
  auto m = parseLine(formatFrameStats(s));
  EXPECT_FALSE(m.has_gaze_to_photon_us());
  s.has_gaze = false;
  s.renderers.clear();
  m = parseLine(formatFrameStats(s));
  EXPECT_EQ(m.gaze_px_size(), 0);
  EXPECT_EQ(m.renderers_size(), 0);
}

// The script frame of the state drawn: said as a 64-bit string where a fragment came (0 too: a
// frame drawn without a frame-locked state is not a frame of the script), left out where none did.
TEST(FrameStatsLogTest, StateFrameIsSaidWhereAFragmentCameAndLeftOutOtherwise) {
  FrameStats s = sampleStats();
  s.has_state_frame = true;
  s.state_frame = 4097;
  std::string line = formatFrameStats(s);
  EXPECT_NE(line.find("\"state_frame\":\"4097\""), std::string::npos) << line;
  auto m = parseLine(line);
  ASSERT_TRUE(m.has_state_frame());
  EXPECT_EQ(m.state_frame(), 4097u);
  s.state_frame = 0;
  m = parseLine(formatFrameStats(s));
  ASSERT_TRUE(m.has_state_frame());
  EXPECT_EQ(m.state_frame(), 0u);
  s.has_state_frame = false;
  line = formatFrameStats(s);
  EXPECT_EQ(line.find("state_frame"), std::string::npos) << line;
  EXPECT_FALSE(parseLine(line).has_state_frame());
}

TEST(FrameStatsLogTest, NonFiniteGazeFromTheNetworkStaysReadable) {
  FrameStats s = sampleStats();
  s.gaze_x_px = std::numeric_limits<double>::quiet_NaN();
  s.gaze_y_px = std::numeric_limits<double>::infinity();
  const auto m = parseLine(formatFrameStats(s));
  ASSERT_EQ(m.gaze_px_size(), 2);
  EXPECT_TRUE(std::isnan(m.gaze_px(0)));
  EXPECT_TRUE(std::isinf(m.gaze_px(1)));
}

TEST(FrameStatsLogTest, AppendWritesOneWholeLinePerFrame) {
  testing::TempDir dir;
  const auto path = dir.path() / "stats.jsonl";
  auto log = FrameStatsLog::open(path.string());
  ASSERT_TRUE(log.ok()) << log.error().message();
  FrameStats s = sampleStats();
  ASSERT_TRUE(log->append(s).ok());
  s.frame = 8;
  ASSERT_TRUE(log->append(s).ok());
  std::ifstream in(path);
  std::string line;
  uint64_t n = 0;
  while (std::getline(in, line)) {
    EXPECT_EQ(parseLine(line).frame(), 7 + n);
    ++n;
  }
  EXPECT_EQ(n, 2u);
  EXPECT_FALSE(FrameStatsLog::open((dir.path() / "no/such/dir/x").string()).ok());
}

}  // namespace
}  // namespace metawall::compositord

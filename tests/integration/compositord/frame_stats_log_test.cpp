// FrameStatsLog's JSON lines (daemons/compositord/frame_stats_log.h), read back with a real JSON
// parser: every field the launcher merges into stats.json, and input from the network (NaN gaze)
// that must not make the line invalid JSON.
#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <limits>
#include <string>

#include <nlohmann/json.hpp>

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
  s.renderers = {{0, 0, 1500, 1000, 3000, 320, 240, 1, 2100},
                 {4, 1, 900, 200, 1096, -160, 0, 2, 800}};
  return s;
}

TEST(FrameStatsLogTest, LineHoldsGazeLatencyAndRendererViewports) {
  const auto j = nlohmann::json::parse(formatFrameStats(sampleStats()));
  EXPECT_EQ(j["frame"], 7);
  EXPECT_EQ(j["compositor"], 2);
  EXPECT_EQ(j["degraded"], true);
  EXPECT_EQ(j["missing_renderers"], nlohmann::json::array({3}));
  EXPECT_DOUBLE_EQ(j["composite_ms"].get<double>(), 1.25);
  EXPECT_EQ(j["skew_us"], -3);
  EXPECT_EQ(j["present_time_us"], 1'020'000);
  EXPECT_EQ(j["grant_time_us"], 990'000);
  EXPECT_DOUBLE_EQ(j["gaze_px"][0].get<double>(), 480.5);
  EXPECT_DOUBLE_EQ(j["gaze_px"][1].get<double>(), 360.0);
  EXPECT_EQ(j["gaze_arrival_time_us"], 1'000'500);
  EXPECT_EQ(j["gaze_to_photon_us"], 19'500);
  ASSERT_EQ(j["renderers"].size(), 2u);
  EXPECT_EQ(j["renderers"][1]["id"], 4);
  EXPECT_EQ(j["renderers"][1]["level"], 1);
  EXPECT_EQ(j["renderers"][1]["viewport_x"], -160);
  EXPECT_EQ(j["renderers"][1]["scale"], 2);
  EXPECT_EQ(j["renderers"][0]["bytes"], 3000);
  EXPECT_EQ(j["renderers"][0]["cpu_us"], 2100);
}

TEST(FrameStatsLogTest, NoArrivalTimeMeansNoLatencyAndNoFragmentMeansNoGaze) {
  FrameStats s = sampleStats();
  s.gaze_arrival_time_us = 0;
  EXPECT_FALSE(s.gazeToPhotonUs().has_value());
  auto j = nlohmann::json::parse(formatFrameStats(s));
  EXPECT_TRUE(j["gaze_to_photon_us"].is_null());
  s.has_gaze = false;
  s.renderers.clear();
  j = nlohmann::json::parse(formatFrameStats(s));
  EXPECT_TRUE(j["gaze_px"].is_null());
  EXPECT_TRUE(j["renderers"].empty());
}

TEST(FrameStatsLogTest, NonFiniteGazeFromTheNetworkStaysValidJson) {
  FrameStats s = sampleStats();
  s.gaze_x_px = std::numeric_limits<double>::quiet_NaN();
  s.gaze_y_px = std::numeric_limits<double>::infinity();
  const auto j = nlohmann::json::parse(formatFrameStats(s));
  EXPECT_TRUE(j["gaze_px"][0].is_null());
  EXPECT_TRUE(j["gaze_px"][1].is_null());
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
  int n = 0;
  while (std::getline(in, line)) {
    EXPECT_EQ(nlohmann::json::parse(line)["frame"], 7 + n);
    ++n;
  }
  EXPECT_EQ(n, 2);
  EXPECT_FALSE(FrameStatsLog::open((dir.path() / "no/such/dir/x").string()).ok());
}

}  // namespace
}  // namespace metawall::compositord

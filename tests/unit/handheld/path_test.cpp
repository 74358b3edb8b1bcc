#include "metawall/handheld/path.h"

#include <gtest/gtest.h>

#include "metawall/handheld/orbit.h"

namespace metawall::handheld {
namespace {

std::vector<ScriptRow> threeRows() {
  std::vector<ScriptRow> rows(3);
  for (size_t i = 0; i < rows.size(); ++i) {
    rows[i].t_s = 0.5 * static_cast<double>(i) + 0.1;  // 0.1, 0.6, 1.1
    rows[i].state.gaze_x = 0.1 * static_cast<double>(i + 1);
  }
  return rows;
}

TEST(OrbitStep, FrameLockedSendsEachFrameOnceThenHoldsTheLast) {
  for (uint64_t tick = 0; tick < kOrbitFrames; ++tick) {
    const PathStep s = orbitStep(tick, 0, true);
    ASSERT_EQ(s.frame, tick + 1);
    ASSERT_EQ(s.state, orbitState(static_cast<int>(tick)));
    ASSERT_EQ(s.at_end, tick == kOrbitFrames - 1);
  }
  const PathStep after = orbitStep(5000, 0, true);
  EXPECT_EQ(after.frame, uint64_t{kOrbitFrames});
  EXPECT_EQ(after.state, orbitState(kOrbitFrames - 1));
  EXPECT_TRUE(after.at_end);
}

TEST(OrbitStep, FramesLimitTheFrameLockedPathAndMayWrap) {
  EXPECT_EQ(orbitStep(9, 10, true).frame, 10u);
  EXPECT_TRUE(orbitStep(9, 10, true).at_end);
  EXPECT_EQ(orbitStep(50, 10, true).frame, 10u);
  const PathStep wrapped = orbitStep(kOrbitFrames + 3, 1000, true);
  EXPECT_EQ(wrapped.frame, uint64_t{kOrbitFrames + 4});
  EXPECT_EQ(wrapped.state, orbitState(3));
}

TEST(OrbitStep, StrideSamplesTheWholeOrbitInFewerFrames) {
  // 40 frames, every 18th orbit frame: frame i + 1 shows orbit frame 18 i, the last 702.
  for (uint64_t tick = 0; tick < 40; ++tick) {
    const PathStep s = orbitStep(tick, 40, true, 18);
    ASSERT_EQ(s.frame, tick + 1);
    ASSERT_EQ(s.state, orbitState(static_cast<int>(18 * tick)));
  }
  EXPECT_TRUE(orbitStep(39, 40, true, 18).at_end);
  EXPECT_EQ(orbitStep(99, 40, true, 18).state, orbitState(702));
  EXPECT_EQ(orbitStep(41, 0, false, 18).state, orbitState(18 * 41 - kOrbitFrames));
  EXPECT_EQ(orbitStep(3, 0, true, 0).state, orbitState(3));  // 0 counts as 1
}

TEST(OrbitStep, FreeRunningOrbitLoopsWithoutFrameNumbers) {
  const PathStep s = orbitStep(kOrbitFrames + 7, 0, false);
  EXPECT_EQ(s.frame, 0u);
  EXPECT_EQ(s.state, orbitState(7));
  EXPECT_FALSE(s.at_end);
  EXPECT_TRUE(orbitStep(4, 5, false).at_end);
  EXPECT_EQ(orbitStep(100, 5, false).state, orbitState(4));
}

TEST(ScriptStep, FrameLockedSendsRowIAsFrameIPlusOne) {
  const auto rows = threeRows();
  for (uint64_t tick = 0; tick < 3; ++tick) {
    const PathStep s = scriptStep(rows, tick, 99.0, 0, true);  // time does not matter
    EXPECT_EQ(s.frame, tick + 1);
    EXPECT_EQ(s.state, rows[tick].state);
    EXPECT_EQ(s.at_end, tick == 2);
  }
  EXPECT_EQ(scriptStep(rows, 10, 0, 0, true).frame, 3u);
  EXPECT_EQ(scriptStep(rows, 10, 0, 2, true).frame, 2u);  // --frames 2
}

TEST(ScriptStep, FollowsTheTimeColumn) {
  const auto rows = threeRows();
  EXPECT_EQ(scriptStep(rows, 0, 0.0, 0, false).state, rows[0].state);  // before its time
  EXPECT_EQ(scriptStep(rows, 1, 0.59, 0, false).state, rows[0].state);
  EXPECT_EQ(scriptStep(rows, 2, 0.6, 0, false).state, rows[1].state);
  EXPECT_FALSE(scriptStep(rows, 2, 1.09, 0, false).at_end);
  const PathStep last = scriptStep(rows, 3, 1.1, 0, false);
  EXPECT_EQ(last.state, rows[2].state);
  EXPECT_EQ(last.frame, 0u);
  EXPECT_TRUE(last.at_end);
  EXPECT_EQ(scriptStep(rows, 3, 50, 2, false).state, rows[1].state);  // --frames 2
  EXPECT_TRUE(scriptStep(rows, 3, 50, 2, false).at_end);
}

TEST(ScriptStep, RowsAtTheSameTimeResolveToTheLast) {
  auto rows = threeRows();
  rows[1].t_s = rows[0].t_s;
  EXPECT_EQ(scriptStep(rows, 0, rows[0].t_s, 0, false).state, rows[1].state);
}

TEST(Path, RealtimePlaysEachRowAtItsOwnTimeThenHoldsTheLast) {
  std::vector<ScriptRow> rows(3);
  rows[0].t_s = 0.5;
  rows[1].t_s = 0.504;
  rows[2].t_s = 0.9;
  for (int i = 0; i < 3; ++i) rows[static_cast<size_t>(i)].state.gaze_x = 0.1 * (i + 1);
  EXPECT_EQ(realtimeDue(rows, 0, 0), 0.5);
  EXPECT_EQ(realtimeDue(rows, 2, 0), 0.9);
  EXPECT_EQ(realtimeDue(rows, 3, 0), std::nullopt);
  EXPECT_EQ(realtimeDue(rows, 2, 2), std::nullopt);  // --frames 2
  EXPECT_DOUBLE_EQ(realtimeStep(rows, 1, 0).state.gaze_x, 0.2);
  EXPECT_EQ(realtimeStep(rows, 1, 0).frame, 0u);
  EXPECT_FALSE(realtimeStep(rows, 1, 0).at_end);
  EXPECT_TRUE(realtimeStep(rows, 2, 0).at_end);
  EXPECT_DOUBLE_EQ(realtimeStep(rows, 7, 0).state.gaze_x, 0.3);
  EXPECT_DOUBLE_EQ(realtimeStep(rows, 7, 2).state.gaze_x, 0.2);
}

}  // namespace
}  // namespace metawall::handheld

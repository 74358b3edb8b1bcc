#include "metawall/handheld/orbit.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <array>
#include <cmath>

#include "metawall/wall/hypervolume.h"

namespace metawall::handheld {
namespace {

TEST(Orbit, VisitsAllFourCornersOfTheWall) {
  // Closest approach of the gaze to each corner (Chebyshev distance in wall fractions).
  const std::array<std::array<double, 2>, 4> corners{{{0, 0}, {1, 0}, {0, 1}, {1, 1}}};
  std::array<double, 4> closest{1, 1, 1, 1};
  for (int f = 0; f < kOrbitFrames; ++f) {
    const HandheldState s = orbitState(f);
    for (size_t c = 0; c < 4; ++c) {
      closest[c] = std::min(closest[c], std::max(std::abs(s.gaze_x - corners[c][0]),
                                                 std::abs(s.gaze_y - corners[c][1])));
    }
  }
  for (size_t c = 0; c < 4; ++c) EXPECT_LT(closest[c], 0.01) << "corner " << c;
}

TEST(Orbit, GazeStaysOnTheWallAndCoversIt) {
  // Every cell of a 4x4 grid over the wall is visited.
  std::array<int, 16> visits{};
  for (int f = 0; f < kOrbitFrames; ++f) {
    const HandheldState s = orbitState(f);
    ASSERT_GE(s.gaze_x, 0.0);
    ASSERT_LE(s.gaze_x, 1.0);
    ASSERT_GE(s.gaze_y, 0.0);
    ASSERT_LE(s.gaze_y, 1.0);
    const int cx = std::min(3, static_cast<int>(s.gaze_x * 4));
    const int cy = std::min(3, static_cast<int>(s.gaze_y * 4));
    ++visits[static_cast<size_t>(cy * 4 + cx)];
  }
  for (size_t i = 0; i < visits.size(); ++i) EXPECT_GT(visits[i], 0) << "cell " << i;
}

TEST(Orbit, IsDeterministicAndLoops) {
  for (int f = 0; f < kOrbitFrames; f += 7) {
    EXPECT_EQ(orbitState(f), orbitState(f));
    EXPECT_EQ(orbitState(f), orbitState(f + kOrbitFrames));
    EXPECT_EQ(orbitState(f), orbitState(f - kOrbitFrames));
  }
  // Consecutive frames differ (the path moves every frame) and move smoothly.
  for (int f = 0; f < kOrbitFrames; ++f) {
    const HandheldState a = orbitState(f), b = orbitState(f + 1);
    EXPECT_NE(a, b);
    EXPECT_LT(std::hypot(a.gaze_x - b.gaze_x, a.gaze_y - b.gaze_y), 0.1) << f;
  }
}

TEST(Orbit, ZoomsInAndOut) {
  double lo = 1e9, hi = 0;
  for (int f = 0; f < kOrbitFrames; ++f) {
    lo = std::min(lo, orbitState(f).zoom);
    hi = std::max(hi, orbitState(f).zoom);
  }
  EXPECT_NEAR(lo, 0.5, 0.01);
  EXPECT_NEAR(hi, 2.0, 0.01);
}

TEST(Orbit, RotatesAboutMoreThanOneAxisAtScaleOne) {
  // The view's rotation: the vertical axis turns right round (yaw), and the data's Y axis tilts
  // out of the screen plane (tilt about x) and sideways (roll about z).
  double max_y_axis_z = 0, max_y_axis_x = 0;
  bool x_axis_pointed_away = false;
  for (int f = 0; f < kOrbitFrames; ++f) {
    const HandheldState s = orbitState(f);
    const wall::HypervolumeView view = wall::hypervolumeView(s.axes);
    ASSERT_FALSE(view.degenerate) << f;
    EXPECT_NEAR(view.scale, 1.0, 1e-6) << f;
    max_y_axis_z = std::max(max_y_axis_z, std::abs(view.rotation[1][2]));
    max_y_axis_x = std::max(max_y_axis_x, std::abs(view.rotation[1][0]));
    if (view.rotation[0][0] < -0.5) x_axis_pointed_away = true;  // half a turn of yaw
  }
  EXPECT_GT(max_y_axis_z, 0.5);
  EXPECT_GT(max_y_axis_x, 0.2);
  EXPECT_TRUE(x_axis_pointed_away);
}

}  // namespace
}  // namespace metawall::handheld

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

TEST(Orbit, IsThePathTheMoviesWereMadeAlong) {
  // Pinned frames of the path: benchmarks and movies from different builds and machines are
  // comparable only if they show the same views (the frame-locked integration test checks that
  // stated gets what orbitState computes, across processes).
  struct Pinned {
    int frame;
    double gaze_x, gaze_y, zoom;
    std::array<double, 6> axes;
  };
  const Pinned pinned[] = {
      {0, 0.5, 0.565263096, 1.0, {1, 0, 0, 1, 0, 0}},
      {90,
       0.5,
       0.804380715,
       2.0,
       {0.607193875, 0.539190281, -0.173769973, 0.806835097, 0.775319027, -0.241435224}},
      {300,
       0.5,
       0.195619285,
       0.548656308,
       {-0.753975951, -0.493112358, -0.256514581, 0.829241907, 0.604748324, -0.263055245}},
      {630,
       0.5,
       0.103323330,
       0.5,
       {0.775319027, 0.241435224, 0.173769973, 0.806835097, -0.607193875, 0.539190281}},
      {719,
       0.447735768,
       0.620960948,
       0.987975789,
       {0.999931807, -0.007761330, 0.007852573, 0.999914341, -0.008644039, 0.010539060}},
  };
  for (const Pinned& p : pinned) {
    SCOPED_TRACE(p.frame);
    const HandheldState s = orbitState(p.frame);
    EXPECT_NEAR(s.gaze_x, p.gaze_x, 1e-8);
    EXPECT_NEAR(s.gaze_y, p.gaze_y, 1e-8);
    EXPECT_NEAR(s.zoom, p.zoom, 1e-8);
    for (size_t a = 0; a < 3; ++a) {
      EXPECT_NEAR(s.axes[a].x, p.axes[2 * a], 1e-8);
      EXPECT_NEAR(s.axes[a].y, p.axes[2 * a + 1], 1e-8);
    }
  }
}

TEST(Orbit, LoopsAndMovesSmoothly) {
  for (int f = 0; f < kOrbitFrames; f += 7) {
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

#include "metawall/wall/frustum.h"

#include <gtest/gtest.h>
#include <glm/gtc/matrix_transform.hpp>
#include <glm/vec4.hpp>

#include "metawall/wall/pyramid.h"
#include "test_walls.h"

namespace metawall::wall {
namespace {

using testing::bezelWall;
using testing::paperWall;

constexpr double kNear = 0.1;
constexpr double kFar = 100.0;

TEST(WallFrustum, IsSymmetricAndScaledToTheNearPlane) {
  const WallGeometry g = paperWall();  // 2.6 m x 1.95 m at 2 m
  const Frustum f = wallFrustum(g, kNear, kFar);
  EXPECT_EQ(f.left, -f.right);
  EXPECT_EQ(f.bottom, -f.top);
  EXPECT_DOUBLE_EQ(f.right, 1.3 * kNear / 2.0);
  EXPECT_DOUBLE_EQ(f.top, 0.975 * kNear / 2.0);
  EXPECT_EQ(f.near_plane, kNear);
  EXPECT_EQ(f.far_plane, kFar);
}

TEST(SubFrustum, OfTheWholeWallIsTheWallFrustum) {
  for (const WallGeometry& g : testing::allWalls())
    EXPECT_EQ(subFrustum(g, g.planeRect(), kNear, kFar), wallFrustum(g, kNear, kFar));
}

TEST(SubFrustum, NineTilesTileTheWallFrustumExactly) {
  const WallGeometry g = paperWall();
  const Frustum wall = wallFrustum(g, kNear, kFar);
  Frustum tiles[3][3];
  for (int c = 0; c < 3; ++c)
    for (int r = 0; r < 3; ++r) tiles[c][r] = subFrustum(g, g.tileRect(c, r), kNear, kFar);
  for (int i = 0; i < 3; ++i) {
    EXPECT_EQ(tiles[0][i].left, wall.left);
    EXPECT_EQ(tiles[2][i].right, wall.right);
    EXPECT_EQ(tiles[i][0].top, wall.top);  // row 0 is the top row
    EXPECT_EQ(tiles[i][2].bottom, wall.bottom);
    for (int j = 0; j < 2; ++j) {
      EXPECT_EQ(tiles[j][i].right, tiles[j + 1][i].left);
      EXPECT_EQ(tiles[i][j].bottom, tiles[i][j + 1].top);
    }
    for (int j = 0; j < 3; ++j) {
      EXPECT_EQ(tiles[i][j].left, tiles[i][0].left);  // columns share their vertical edges
      EXPECT_EQ(tiles[j][i].top, tiles[0][i].top);    // rows share their horizontal edges
      EXPECT_LT(tiles[i][j].left, tiles[i][j].right);
      EXPECT_LT(tiles[i][j].bottom, tiles[i][j].top);
    }
  }
  EXPECT_EQ(tiles[1][1].left, -tiles[1][1].right);  // the centre tile is on axis
}

TEST(SubFrustum, BezelsLeaveGapsOfTheirPhysicalWidth) {
  const WallGeometry g = bezelWall();
  const double k = kNear / g.viewer_distance_m;
  const Frustum a = subFrustum(g, g.tileRect(0, 0), kNear, kFar);
  const Frustum b = subFrustum(g, g.tileRect(1, 1), kNear, kFar);
  EXPECT_NEAR(b.left - a.right, g.bezel_x_px * g.pixelPitchXm() * k, 1e-15);
  EXPECT_NEAR(a.bottom - b.top, g.bezel_y_px * g.pixelPitchYm() * k, 1e-15);
}

TEST(SubFrustum, ExtendsBeyondTheWallForLargeViewports) {
  const WallGeometry g = bezelWall();
  const std::vector<Viewport> vps = layoutPyramid(g, defaultScales(g), 0.5, 0.5);
  const Frustum wall = wallFrustum(g, kNear, kFar);
  const Frustum last = subFrustum(g, vps.back().rect, kNear, kFar);
  EXPECT_LT(last.left, wall.left);
  EXPECT_GT(last.right, wall.right);
  EXPECT_LT(last.bottom, wall.bottom);
  EXPECT_GT(last.top, wall.top);
}

// The pixel rectangle's corners on the physical wall plane project to the corners of clip space.
TEST(SubFrustum, ViewportCornersOnTheWallProjectToNdcCorners) {
  const WallGeometry g = testing::oddWall();
  const Rect r{100, 200, 1023, 767};
  const glm::dmat4 p = subFrustum(g, r, kNear, kFar).projection();
  const double d = g.viewer_distance_m;
  auto wallPoint = [&](int x_px, int y_px) {
    return glm::dvec4((x_px - 0.5 * g.widthPx()) * g.pixelPitchXm(),
                      (0.5 * g.heightPx() - y_px) * g.pixelPitchYm(), -d, 1.0);
  };
  const glm::dvec4 top_left = p * wallPoint(r.x, r.y);
  const glm::dvec4 bottom_right = p * wallPoint(r.right(), r.bottom());
  EXPECT_NEAR(top_left.x / top_left.w, -1.0, 1e-12);
  EXPECT_NEAR(top_left.y / top_left.w, 1.0, 1e-12);
  EXPECT_NEAR(bottom_right.x / bottom_right.w, 1.0, 1e-12);
  EXPECT_NEAR(bottom_right.y / bottom_right.w, -1.0, 1e-12);
}

// A head 50 cm to the left of the wall's normal: every edge moves right by 0.5 m at the wall
// plane (scaled to the near plane), the frustum leans right, and shared edges still agree bit for
// bit. The eye on the normal gives exactly the frustum without one.
TEST(SubFrustum, AnEyeOffTheNormalShiftsEveryEdgeAsTheGeometrySays) {
  const WallGeometry g = paperWall();  // 2.6 m x 1.95 m at 2 m
  const glm::dvec3 left_eye(-0.5, 0.0, 2.0);
  const Frustum centred = wallFrustum(g, kNear, kFar);
  const Frustum moved = wallFrustum(g, kNear, kFar, left_eye);
  EXPECT_EQ(wallFrustum(g, kNear, kFar, defaultEye(g)), centred);
  EXPECT_DOUBLE_EQ(moved.left, (-1.3 + 0.5) * kNear / 2.0);
  EXPECT_DOUBLE_EQ(moved.right, (1.3 + 0.5) * kNear / 2.0);
  EXPECT_DOUBLE_EQ(moved.top, centred.top);
  EXPECT_DOUBLE_EQ(moved.bottom, centred.bottom);
  // Nearer the wall, the same wall fills a wider angle.
  const Frustum near_eye = wallFrustum(g, kNear, kFar, {0.0, 0.0, 1.0});
  EXPECT_DOUBLE_EQ(near_eye.right, 1.3 * kNear / 1.0);
  // Two tiles that share an edge share it exactly, from any eye.
  const glm::dvec3 odd_eye(-0.37, 0.21, 1.63);
  const Frustum a = subFrustum(g, g.tileRect(0, 0), kNear, kFar, odd_eye);
  const Frustum b = subFrustum(g, g.tileRect(1, 0), kNear, kFar, odd_eye);
  const Frustum c = subFrustum(g, g.tileRect(0, 1), kNear, kFar, odd_eye);
  EXPECT_EQ(a.right, b.left);
  EXPECT_EQ(a.bottom, c.top);
}

TEST(Frustum, ProjectionIsTheGlFrustumMatrix) {
  const Frustum f{
      .left = -0.2, .right = 0.6, .bottom = -0.1, .top = 0.3, .near_plane = 0.5, .far_plane = 50.0};
  // glFrustum by hand, row by row:
  //   2n/(r-l)  0         (r+l)/(r-l)   0
  //   0         2n/(t-b)  (t+b)/(t-b)   0
  //   0         0         -(f+n)/(f-n)  -2fn/(f-n)
  //   0         0         -1            0
  const double expected[4][4] = {{1.0 / 0.8, 0, 0.4 / 0.8, 0},
                                 {0, 1.0 / 0.4, 0.2 / 0.4, 0},
                                 {0, 0, -50.5 / 49.5, -50.0 / 49.5},
                                 {0, 0, -1, 0}};
  const glm::dmat4 m = f.projection();
  const glm::dmat4 reference =
      glm::frustum(f.left, f.right, f.bottom, f.top, f.near_plane, f.far_plane);
  for (int row = 0; row < 4; ++row) {
    for (int col = 0; col < 4; ++col) {
      EXPECT_NEAR(m[col][row], expected[row][col], 1e-12) << row << "," << col;
      EXPECT_NEAR(m[col][row], reference[col][row], 1e-12) << row << "," << col;
    }
  }
}

}  // namespace
}  // namespace metawall::wall

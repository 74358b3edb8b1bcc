#include "metawall/wall/pyramid.h"

#include <gtest/gtest.h>
#include <algorithm>
#include <cmath>
#include <limits>
#include <string>
#include <vector>

#include "test_walls.h"

namespace metawall::wall {
namespace {

using testing::allWalls;
using testing::bezelWall;
using testing::paperWall;
using testing::singleTile;

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();
constexpr double kInf = std::numeric_limits<double>::infinity();

// Corners, edges, just inside and outside, thirds, the centre, NaN and infinities.
const std::vector<double> kGazes = {-kInf, -0.5, -1e-9, 0.0,  1e-4, 0.01,  0.1, 0.25, 1.0 / 3, 0.5,
                                    0.6,   0.75, 0.9,   0.99, 1.0,  1.001, 1.5, kInf, kNaN};

double expectedGaze(double g) {
  return std::isnan(g) ? 0.5 : std::clamp(g, 0.0, 1.0);
}

TEST(DefaultScales, RunFromOneToTheFirstScaleCoveringTheWall) {
  EXPECT_EQ(defaultScales(paperWall()), (std::vector<int>{1, 2, 3}));
  EXPECT_EQ(defaultScales(singleTile()), (std::vector<int>{1}));
  // 9648 px wide over 1920 px tiles: 5 tiles fall 48 px short, so 6.
  EXPECT_EQ(defaultScales(bezelWall()), (std::vector<int>{1, 2, 3, 4, 5, 6}));
}

TEST(ValidateScales, AcceptsDefaultScales) {
  for (const WallGeometry& g : allWalls()) EXPECT_TRUE(validateScales(g, defaultScales(g)).ok());
}

TEST(ValidateScales, RejectsBadScales) {
  const WallGeometry g = paperWall();
  EXPECT_FALSE(validateScales(g, std::vector<int>{}).ok());
  EXPECT_FALSE(validateScales(g, std::vector<int>{0, 1, 3}).ok());
  EXPECT_FALSE(validateScales(g, std::vector<int>{1, 3, 2}).ok());
  EXPECT_FALSE(validateScales(g, std::vector<int>{1, 2, 2, 3}).ok());
  auto short_pyramid = validateScales(g, std::vector<int>{1, 2});
  ASSERT_FALSE(short_pyramid.ok());
  EXPECT_NE(short_pyramid.error().message().find("must cover the wall"), std::string::npos);
  EXPECT_TRUE(validateScales(g, std::vector<int>{1, 4}).ok());
}

// Every property the renderers and compositors rely on, for every wall and every gaze.
TEST(LayoutPyramid, HoldsItsGuaranteesForEveryGazeOnEveryWall) {
  for (const WallGeometry& g : allWalls()) {
    const std::vector<int> scales = defaultScales(g);
    const int W = g.widthPx();
    const int H = g.heightPx();
    const Rect wall = g.planeRect();
    for (double gx : kGazes) {
      for (double gy : kGazes) {
        SCOPED_TRACE(::testing::Message() << W << "x" << H << " gaze " << gx << "," << gy);
        const std::vector<Viewport> vps = layoutPyramid(g, scales, gx, gy);
        ASSERT_EQ(vps.size(), scales.size());
        for (size_t k = 0; k < vps.size(); ++k) {
          const Viewport& v = vps[k];
          EXPECT_EQ(v.level, static_cast<int>(k));
          EXPECT_EQ(v.scale, scales[k]);
          EXPECT_EQ(v.rect.width, scales[k] * g.tile_width_px);
          EXPECT_EQ(v.rect.height, scales[k] * g.tile_height_px);
          // Inside the wall in each dimension where it fits; centred on it where it does not.
          if (v.rect.width <= W) {
            EXPECT_GE(v.rect.x, 0);
            EXPECT_LE(v.rect.right(), W);
          } else {
            EXPECT_LE(v.rect.x, 0);
            EXPECT_GE(v.rect.right(), W);
            EXPECT_LE(std::abs(-v.rect.x - (v.rect.right() - W)), 1);
          }
          if (v.rect.height <= H) {
            EXPECT_GE(v.rect.y, 0);
            EXPECT_LE(v.rect.bottom(), H);
          } else {
            EXPECT_LE(v.rect.y, 0);
            EXPECT_GE(v.rect.bottom(), H);
            EXPECT_LE(std::abs(-v.rect.y - (v.rect.bottom() - H)), 1);
          }
          if (k > 0) {
            EXPECT_TRUE(v.rect.contains(vps[k - 1].rect)) << "level " << k;
          }
        }
        EXPECT_TRUE(vps.back().rect.contains(wall));

        // Level 0 is centred on the gaze pixel unless clamped, and then it touches the edge.
        const Rect& fovea = vps[0].rect;
        const int px = static_cast<int>(std::lround(expectedGaze(gx) * W));
        const int py = static_cast<int>(std::lround(expectedGaze(gy) * H));
        if (fovea.x != px - fovea.width / 2) {
          EXPECT_TRUE(fovea.x == 0 || fovea.right() == W || fovea.width > W);
          EXPECT_TRUE(px - fovea.width / 2 < 0 || px - fovea.width / 2 > W - fovea.width);
        }
        if (fovea.y != py - fovea.height / 2) {
          EXPECT_TRUE(fovea.y == 0 || fovea.bottom() == H || fovea.height > H);
          EXPECT_TRUE(py - fovea.height / 2 < 0 || py - fovea.height / 2 > H - fovea.height);
        }
      }
    }
  }
}

TEST(LayoutPyramid, CentresEveryLevelOnTheWallCentre) {
  const std::vector<Viewport> vps =
      layoutPyramid(paperWall(), defaultScales(paperWall()), 0.5, 0.5);
  EXPECT_EQ(vps[0].rect, (Rect{1024, 768, 1024, 768}));
  EXPECT_EQ(vps[1].rect, (Rect{512, 384, 2048, 1536}));
  EXPECT_EQ(vps[2].rect, (Rect{0, 0, 3072, 2304}));
}

TEST(LayoutPyramid, ClampsToTheCornerWhenLookingThere) {
  const std::vector<Viewport> vps = layoutPyramid(paperWall(), defaultScales(paperWall()), 0, 1);
  EXPECT_EQ(vps[0].rect, (Rect{0, 2304 - 768, 1024, 768}));
  EXPECT_EQ(vps[1].rect, (Rect{0, 2304 - 1536, 2048, 1536}));
}

TEST(LayoutPyramid, TreatsNaNAsTheCentreAndClampsOutsideGazes) {
  const WallGeometry g = bezelWall();
  const std::vector<int> s = defaultScales(g);
  EXPECT_EQ(layoutPyramid(g, s, kNaN, kNaN), layoutPyramid(g, s, 0.5, 0.5));
  EXPECT_EQ(layoutPyramid(g, s, -3, 7), layoutPyramid(g, s, 0, 1));
  EXPECT_EQ(layoutPyramid(g, s, kInf, -kInf), layoutPyramid(g, s, 1, 0));
}

TEST(LayoutPyramid, CentresViewportsLargerThanTheWall) {
  const WallGeometry g = bezelWall();  // 9648 x 2174
  const std::vector<Viewport> vps = layoutPyramid(g, defaultScales(g), 0.1, 0.9);
  // Scale 3 is 3240 px tall: 1066 px more than the wall, 533 above and 533 below.
  EXPECT_EQ(vps[2].rect.y, -533);
  EXPECT_EQ(vps[2].rect.bottom(), 2174 + 533);
  // Scale 6 is 11520 px wide: 1872 px more, 936 each side.
  EXPECT_EQ(vps[5].rect.x, -936);
}

TEST(LayoutPyramid, SingleTileWallHasOneLevelCoveringIt) {
  const std::vector<Viewport> vps =
      layoutPyramid(singleTile(), defaultScales(singleTile()), 0.2, 0.8);
  ASSERT_EQ(vps.size(), 1u);
  EXPECT_EQ(vps[0].rect, (Rect{0, 0, 800, 600}));
}

TEST(LayoutPyramid, AcceptsScalesThatSkipIntegers) {
  const WallGeometry g = paperWall();
  const std::vector<int> scales = {1, 4};
  const std::vector<Viewport> vps = layoutPyramid(g, scales, 0.9, 0.1);
  ASSERT_EQ(vps.size(), 2u);
  EXPECT_EQ(vps[1].rect, (Rect{-512, -384, 4096, 3072}));
  EXPECT_TRUE(vps[1].rect.contains(vps[0].rect));
}

}  // namespace
}  // namespace metawall::wall

#include "metawall/wall/geometry.h"

#include <gtest/gtest.h>
#include <limits>
#include <string>

#include "test_walls.h"

namespace metawall::wall {
namespace {

using testing::bezelWall;
using testing::paperWall;

TEST(Rect, EdgesAreOnePastTheLastPixel) {
  const Rect r{10, 20, 30, 40};
  EXPECT_EQ(r.right(), 40);
  EXPECT_EQ(r.bottom(), 60);
  EXPECT_FALSE(r.empty());
}

TEST(Rect, IsEmptyWithoutArea) {
  EXPECT_TRUE(Rect{}.empty());
  EXPECT_TRUE((Rect{5, 5, 0, 10}.empty()));
  EXPECT_TRUE((Rect{5, 5, 10, -1}.empty()));
}

TEST(Rect, ContainsItselfAndInnerRects) {
  const Rect outer{0, 0, 100, 50};
  EXPECT_TRUE(outer.contains(outer));
  EXPECT_TRUE(outer.contains(Rect{10, 10, 90, 40}));
  EXPECT_FALSE(outer.contains(Rect{10, 10, 91, 40}));
  EXPECT_FALSE(outer.contains(Rect{-1, 0, 10, 10}));
  EXPECT_FALSE((Rect{10, 10, 5, 5}.contains(outer)));
}

TEST(Rect, ContainmentOfEmptyRectsIsSetContainment) {
  EXPECT_TRUE((Rect{0, 0, 10, 10}.contains(Rect{500, 500, 0, 0})));
  EXPECT_TRUE(Rect{}.contains(Rect{}));
  EXPECT_FALSE(Rect{}.contains(Rect{0, 0, 1, 1}));
}

TEST(Intersect, GivesTheCommonPixels) {
  EXPECT_EQ(intersect(Rect{0, 0, 10, 10}, Rect{5, 2, 10, 3}), (Rect{5, 2, 5, 3}));
  EXPECT_EQ(intersect(Rect{-5, -5, 10, 10}, Rect{0, 0, 100, 100}), (Rect{0, 0, 5, 5}));
}

TEST(Intersect, GivesEmptyRectWhenDisjointOrTouching) {
  EXPECT_EQ(intersect(Rect{0, 0, 10, 10}, Rect{20, 0, 5, 5}), Rect{});
  EXPECT_EQ(intersect(Rect{0, 0, 10, 10}, Rect{10, 0, 5, 5}), Rect{});
  EXPECT_EQ(intersect(Rect{0, 0, 10, 10}, Rect{3, 3, 0, 4}), Rect{});
}

TEST(WallGeometry, PixelPlaneIncludesBezels) {
  EXPECT_EQ(paperWall().widthPx(), 3072);
  EXPECT_EQ(paperWall().heightPx(), 2304);
  EXPECT_EQ(bezelWall().widthPx(), 5 * 1920 + 4 * 12);
  EXPECT_EQ(bezelWall().heightPx(), 2 * 1080 + 14);
}

TEST(WallGeometry, TilesSkipTheBezels) {
  const WallGeometry g = bezelWall();
  EXPECT_EQ(g.tileRect(0, 0), (Rect{0, 0, 1920, 1080}));
  EXPECT_EQ(g.tileRect(1, 0), (Rect{1932, 0, 1920, 1080}));
  EXPECT_EQ(g.tileRect(4, 1), (Rect{4 * 1932, 1094, 1920, 1080}));
  EXPECT_EQ(g.tileRect(4, 1).right(), g.widthPx());
  EXPECT_EQ(g.tileRect(4, 1).bottom(), g.heightPx());
}

TEST(WallGeometry, PixelPitchIsPhysicalSizeOverPixels) {
  EXPECT_DOUBLE_EQ(paperWall().pixelPitchXm(), 2.6 / 3072);
  EXPECT_DOUBLE_EQ(paperWall().pixelPitchYm(), 1.95 / 2304);
}

TEST(ValidateGeometry, AcceptsTheTestWalls) {
  for (const WallGeometry& g : testing::allWalls()) EXPECT_TRUE(validateGeometry(g).ok());
}

TEST(ValidateGeometry, NamesTheBadField) {
  WallGeometry g = paperWall();
  g.tile_width_px = 0;
  auto s = validateGeometry(g);
  ASSERT_FALSE(s.ok());
  EXPECT_EQ(s.error().message(), "tile_width_px must be > 0, got 0");

  g = paperWall();
  g.viewer_distance_m = std::numeric_limits<double>::quiet_NaN();
  ASSERT_FALSE(validateGeometry(g).ok());
  EXPECT_NE(validateGeometry(g).error().message().find("viewer_distance_m"), std::string::npos);

  g = paperWall();
  g.bezel_y_px = -1;
  EXPECT_FALSE(validateGeometry(g).ok());
  g = paperWall();
  g.columns = 0;
  EXPECT_FALSE(validateGeometry(g).ok());
  g = paperWall();
  g.height_m = 0;
  EXPECT_FALSE(validateGeometry(g).ok());
}

TEST(ValidateGeometry, RejectsPlanesThatOverflowPixelArithmetic) {
  WallGeometry g = paperWall();
  g.columns = 100000;
  g.tile_width_px = 100000;
  EXPECT_FALSE(validateGeometry(g).ok());
}

}  // namespace
}  // namespace metawall::wall

#include "metawall/wall/head_frame.h"

#include <cmath>
#include <limits>

#include <gtest/gtest.h>

namespace metawall::wall {
namespace {

TEST(HeadFrame, AxesParseWithSignsAndSpaces) {
  auto a = parseHeadAxes("x,y,z");
  ASSERT_TRUE(a.ok());
  EXPECT_EQ(a->wall_axis, (std::array<int, 3>{0, 1, 2}));
  a = parseHeadAxes(" -x, z ,y");
  ASSERT_TRUE(a.ok()) << a.error().message();
  EXPECT_EQ(a->wall_axis, (std::array<int, 3>{0, 2, 1}));
  EXPECT_EQ(a->sign, (std::array<double, 3>{-1.0, 1.0, 1.0}));
}

TEST(HeadFrame, BadAxesSayWhatIsWrong) {
  EXPECT_EQ(parseHeadAxes("x,y").error().message(),
            "\"x,y\" is not three axes separated by commas");
  EXPECT_EQ(parseHeadAxes("x,y,z,x").error().message(),
            "\"x,y,z,x\" is not three axes separated by commas");
  EXPECT_EQ(parseHeadAxes("x,w,z").error().message(),
            "axis 2 is \"w\": each is x, y or z, with an optional -");
  EXPECT_EQ(parseHeadAxes("x,-x,z").error().message(), "wall axis x is named twice in \"x,-x,z\"");
  EXPECT_EQ(parseHeadAxes("").error().message(), "\"\" is not three axes separated by commas");
}

// A tracker 1.2 m below the wall's centre and 0.5 m in front of it, its y pointing away from the
// wall and its z up: a head it sees 1.5 m out and 1.3 m up is 2 m from the wall, 0.1 m above the
// centre.
TEST(HeadFrame, TrackerPointsLandInTheWallsFrame) {
  v1::HeadFrame f;
  f.set_origin_y_m(-1.2);
  f.set_origin_z_m(0.5);
  f.set_axes("x,z,y");
  auto t = headTransformOf(f);
  ASSERT_TRUE(t.ok()) << t.error().message();
  const glm::dvec3 w = toWallFrame(*t, {0.25, 1.5, 1.3});
  EXPECT_DOUBLE_EQ(w.x, 0.25);
  EXPECT_NEAR(w.y, 0.1, 1e-12);
  EXPECT_DOUBLE_EQ(w.z, 2.0);
  // Without axes: the tracker's axes are the wall's.
  auto same = headTransformOf(v1::HeadFrame{});
  ASSERT_TRUE(same.ok());
  EXPECT_EQ(toWallFrame(*same, {1, 2, 3}), glm::dvec3(1, 2, 3));
}

TEST(HeadFrame, BadFramesNameTheirField) {
  v1::HeadFrame f;
  f.set_origin_x_m(std::numeric_limits<double>::quiet_NaN());
  EXPECT_EQ(headTransformOf(f).error().message(),
            "head_frame.origin_x_m: nan is not a distance in metres (at most 1000)");
  f = {};
  f.set_axes("x,y,q");
  EXPECT_EQ(headTransformOf(f).error().message(),
            "head_frame.axes: axis 3 is \"q\": each is x, y or z, with an optional -");
}

}  // namespace
}  // namespace metawall::wall

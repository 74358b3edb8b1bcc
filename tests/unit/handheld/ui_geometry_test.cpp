#include "metawall/handheld/ui_geometry.h"

#include <gtest/gtest.h>

#include <cmath>

namespace metawall::handheld {
namespace {

// 5x2 panels with bezels, like deploy/walls/ccv-5x2.
wall::WallGeometry bezelWall() {
  return wall::WallGeometry{.columns = 5,
                            .rows = 2,
                            .tile_width_px = 1920,
                            .tile_height_px = 1080,
                            .bezel_x_px = 120,
                            .bezel_y_px = 140,
                            .width_m = 10080 * 0.0005,
                            .height_m = 2300 * 0.0005,
                            .viewer_distance_m = 3.0};
}

TEST(UiGeometry, MiniatureKeepsTheWallsAspectAndShowsBezels) {
  const wall::WallGeometry g = bezelWall();
  const RectF area{10, 20, 800, 400};
  const Miniature m = layoutMiniature(g, area);
  EXPECT_NEAR(m.plane.w / m.plane.h, g.width_m / g.height_m, 1e-3);
  EXPECT_NEAR(m.plane.w, 800, 1e-3);                       // wide wall: fills the width
  EXPECT_NEAR(m.plane.y + m.plane.h / 2, 20 + 200, 1e-3);  // centred vertically
  ASSERT_EQ(m.tiles.size(), 10u);
  // Tile (1, 0) starts one tile and one bezel from the left; between tiles is a gap.
  const float sx = m.plane.w / g.widthPx();
  EXPECT_NEAR(m.tiles[1].x - m.plane.x, (1920 + 120) * sx, 1e-3);
  EXPECT_GT(m.tiles[1].x, m.tiles[0].x + m.tiles[0].w + 1);
  EXPECT_GT(m.tiles[5].y, m.tiles[0].y + m.tiles[0].h + 1);  // row gap
  EXPECT_NEAR(m.tiles[9].x + m.tiles[9].w, m.plane.x + m.plane.w, 1e-3);
}

TEST(UiGeometry, TallWallFillsTheHeight) {
  wall::WallGeometry g = bezelWall();
  g.columns = 1;
  g.rows = 4;
  g.width_m = 1;
  g.height_m = 4;
  const Miniature m = layoutMiniature(g, {0, 0, 800, 400});
  EXPECT_NEAR(m.plane.h, 400, 1e-3);
  EXPECT_NEAR(m.plane.w, 100, 1e-3);
  EXPECT_NEAR(m.plane.x, 350, 1e-3);
}

TEST(UiGeometry, GazeMapsTouchesAndClampsToTheWall) {
  const Miniature m = layoutMiniature(bezelWall(), {0, 0, 1000, 400});
  const auto p = gazePoint(m, 0.25, 0.75);
  const auto g = gazeAt(m, p[0], p[1]);
  EXPECT_NEAR(g[0], 0.25, 1e-6);
  EXPECT_NEAR(g[1], 0.75, 1e-6);
  const auto outside = gazeAt(m, -50, 1e6);
  EXPECT_EQ(outside[0], 0.0);
  EXPECT_EQ(outside[1], 1.0);
  const auto top_left = gazeAt(m, m.plane.x, m.plane.y);
  EXPECT_EQ(top_left[0], 0.0);
  EXPECT_EQ(top_left[1], 0.0);
}

TEST(UiGeometry, AxisHandlesFollowTheTipWithYUpAndCappedLength) {
  const AxisPad pad{100, 200, 50, 2.0};
  const wall::Axis2 a = axisAt(pad, 150, 150);  // right and up one unit each
  EXPECT_NEAR(a.x, 1.0, 1e-9);
  EXPECT_NEAR(a.y, 1.0, 1e-9);
  const auto tip = axisPoint(pad, a);
  EXPECT_NEAR(tip[0], 150, 1e-4);
  EXPECT_NEAR(tip[1], 150, 1e-4);
  const wall::Axis2 far = axisAt(pad, 100 + 1000, 200);
  EXPECT_NEAR(far.x, 2.0, 1e-9);
  EXPECT_NEAR(far.y, 0.0, 1e-9);
}

TEST(UiGeometry, PicksTheNearestHandleWithinReach) {
  const AxisPad pad{0, 0, 100, 2.0};
  const std::array<wall::Axis2, 3> axes = kIdentityAxes;  // tips (100, 0), (0, -100), (0, 0)
  EXPECT_EQ(pickHandle(pad, axes, 95, 5, 30), 0);
  EXPECT_EQ(pickHandle(pad, axes, 3, -90, 30), 1);
  EXPECT_EQ(pickHandle(pad, axes, 2, 2, 30), 2);
  EXPECT_EQ(pickHandle(pad, axes, 60, 60, 30), -1);
}

TEST(UiGeometry, LayoutKeepsTouchTargetsApartAndInsideTheWindow) {
  for (const auto& [w, h] : {std::pair{960, 720}, std::pair{480, 800}, std::pair{200, 200}}) {
    const UiLayout l = layoutUi(bezelWall(), w, h);
    for (const RectF& r : {l.miniature_area, l.pad_area, l.zoom_slider, l.reset_button}) {
      EXPECT_GE(r.x, 0);
      EXPECT_GE(r.y, 0);
      EXPECT_GE(r.w, 48);
      EXPECT_GE(r.h, 48);
      if (w >= 480) {
        EXPECT_LE(r.x + r.w, w + 0.01);
        EXPECT_LE(r.y + r.h, h + 0.01);
      }
    }
    EXPECT_LE(l.miniature_area.y + l.miniature_area.h, l.pad_area.y);
    EXPECT_LE(l.pad_area.x + l.pad_area.w, l.zoom_slider.x);
  }
}

}  // namespace
}  // namespace metawall::handheld

#include "metawall/usb/boot_mouse.h"

#include <gtest/gtest.h>

#include <limits>
#include <vector>

namespace metawall::usb {
namespace {

// 2 x 2 tiles of 100 x 50 with 10 / 4 bezel pixels: a 210 x 104 plane.
wall::WallGeometry testWall() {
  wall::WallGeometry g;
  g.columns = 2;
  g.rows = 2;
  g.tile_width_px = 100;
  g.tile_height_px = 50;
  g.bezel_x_px = 10;
  g.bezel_y_px = 4;
  g.width_m = 2.1;
  g.height_m = 1.04;
  g.viewer_distance_m = 2;
  return g;
}

TEST(BootMouseReport, ParsesButtonsAndSignedDisplacements) {
  const std::vector<uint8_t> bytes{0x05, 0xFB, 0x7F};
  BootMouseReport r;
  ASSERT_TRUE(parseBootMouseReport(bytes, r));
  EXPECT_EQ(r.buttons, 0x05u);
  EXPECT_EQ(r.dx, -5);
  EXPECT_EQ(r.dy, 127);
  EXPECT_EQ(r.wheel, 0);
}

TEST(BootMouseReport, ReadsTheOptionalWheelAndIgnoresExtraBytes) {
  const std::vector<uint8_t> bytes{0x00, 0x80, 0x01, 0xFF, 0x42, 0x42};
  BootMouseReport r;
  ASSERT_TRUE(parseBootMouseReport(bytes, r));
  EXPECT_EQ(r.dx, -128);
  EXPECT_EQ(r.dy, 1);
  EXPECT_EQ(r.wheel, -1);
}

TEST(BootMouseReport, RejectsEveryReportShorterThanThreeBytes) {
  const std::vector<uint8_t> bytes{0x01, 0x02, 0x03};
  for (size_t n = 0; n < 3; ++n) {
    BootMouseReport r;
    r.dx = 99;
    EXPECT_FALSE(parseBootMouseReport(std::span(bytes.data(), n), r)) << n;
    EXPECT_EQ(r.dx, 99) << "untouched on failure";
  }
}

TEST(MouseIntegrator, StartsAtTheWallCentre) {
  MouseIntegrator m(testWall(), 1.0);
  EXPECT_DOUBLE_EQ(m.xPx(), 105.0);
  EXPECT_DOUBLE_EQ(m.yPx(), 52.0);
  EXPECT_DOUBLE_EQ(m.gazeX(), 0.5);
  EXPECT_DOUBLE_EQ(m.gazeY(), 0.5);
}

TEST(MouseIntegrator, MovesByPixelsPerCount) {
  MouseIntegrator m(testWall(), 2.5);
  m.apply({0, 10, -4, 0});
  EXPECT_DOUBLE_EQ(m.xPx(), 130.0);
  EXPECT_DOUBLE_EQ(m.yPx(), 42.0);
  EXPECT_DOUBLE_EQ(m.gazeX(), 130.0 / 210.0);
  EXPECT_DOUBLE_EQ(m.gazeY(), 42.0 / 104.0);
}

TEST(MouseIntegrator, ClampsToTheWallAndMovesBackAtOnce) {
  MouseIntegrator m(testWall(), 1.0);
  for (int i = 0; i < 10; ++i) m.apply({0, 127, 127, 0});
  EXPECT_DOUBLE_EQ(m.gazeX(), 1.0);
  EXPECT_DOUBLE_EQ(m.gazeY(), 1.0);
  m.apply({0, -10, -4, 0});
  EXPECT_DOUBLE_EQ(m.xPx(), 200.0);
  EXPECT_DOUBLE_EQ(m.yPx(), 100.0);
  for (int i = 0; i < 10; ++i) m.apply({0, -128, -128, 0});
  EXPECT_DOUBLE_EQ(m.gazeX(), 0.0);
  EXPECT_DOUBLE_EQ(m.gazeY(), 0.0);
}

TEST(MouseIntegrator, NonPositiveOrNonFinitePixelsPerCountReadsAsOne) {
  for (double ppc : {0.0, -3.0, std::numeric_limits<double>::quiet_NaN(),
                     std::numeric_limits<double>::infinity()}) {
    MouseIntegrator m(testWall(), ppc);
    EXPECT_DOUBLE_EQ(m.pixelsPerCount(), 1.0);
    m.apply({0, 3, 2, 0});
    EXPECT_DOUBLE_EQ(m.xPx(), 108.0);
    EXPECT_DOUBLE_EQ(m.yPx(), 54.0);
  }
}

TEST(MouseIntegrator, RecentreReturnsToTheMiddle) {
  MouseIntegrator m(testWall(), 1.0);
  m.apply({0, 50, 20, 0});
  m.recentre();
  EXPECT_DOUBLE_EQ(m.gazeX(), 0.5);
  EXPECT_DOUBLE_EQ(m.gazeY(), 0.5);
}

}  // namespace
}  // namespace metawall::usb

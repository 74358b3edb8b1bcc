#include "metawall/pixels/overlay.h"

#include <gtest/gtest.h>

#include <array>
#include <cmath>
#include <limits>
#include <vector>

namespace metawall::pixels {
namespace {

constexpr uint32_t kBackground = packRgba(10, 20, 30);

// A 3 x 2 wall of 40 x 30 tiles, no bezels: 120 x 60 wall pixels, drawn tile by tile and put
// together again, so that a test sees what every compositor's tiles show side by side.
struct Wall {
  static constexpr int kTileW = 40, kTileH = 30, kColumns = 3, kRows = 2;
  wall::Rect plane{0, 0, kColumns* kTileW, kRows* kTileH};
  std::vector<uint32_t> pixels =
      std::vector<uint32_t>(static_cast<size_t>(plane.width * plane.height), kBackground);

  void draw(const FrameOverlay& overlay, const OverlayStyle& style = {}) {
    for (int row = 0; row < kRows; ++row) {
      for (int column = 0; column < kColumns; ++column) {
        TileBuffer tile(kTileW, kTileH);
        tile.clear(kBackground);
        const wall::Rect r{column * kTileW, row * kTileH, kTileW, kTileH};
        drawOverlay(overlay, plane, r, tile, style);
        for (int y = 0; y < kTileH; ++y) {
          for (int x = 0; x < kTileW; ++x) at(r.x + x, r.y + y) = tile.rgbaAt(x, y);
        }
      }
    }
  }
  uint32_t& at(int x, int y) { return pixels[static_cast<size_t>(y * plane.width + x)]; }
  int count(uint32_t rgba) const {
    int n = 0;
    for (uint32_t p : pixels) n += p == rgba ? 1 : 0;
    return n;
  }
};

TEST(Overlay, LevelsHaveDistinctColours) {
  for (uint32_t a = 0; a < 5; ++a) {
    EXPECT_NE(overlayLevelRgba(a), kOverlayGazeRgba);
    for (uint32_t b = a + 1; b < 5; ++b) EXPECT_NE(overlayLevelRgba(a), overlayLevelRgba(b));
  }
  EXPECT_EQ(overlayLevelRgba(5), overlayLevelRgba(0));
}

TEST(Overlay, OutlinesAViewportAcrossTilesInsideItsEdge) {
  Wall w;
  const std::vector<OverlayViewport> vps = {{0, {30, 20, 40, 30}}};  // spans four tiles
  w.draw({false, 0, 0, vps}, {.line_px = 2});
  const uint32_t green = overlayLevelRgba(0);
  // The band of 2 pixels inside the edge, nothing outside it, the inside untouched.
  for (int y = 0; y < 60; ++y) {
    for (int x = 0; x < 120; ++x) {
      const bool inside = x >= 30 && x < 70 && y >= 20 && y < 50;
      const bool band = inside && (x < 32 || x >= 68 || y < 22 || y >= 48);
      ASSERT_EQ(w.at(x, y), band ? green : kBackground) << x << "," << y;
    }
  }
}

TEST(Overlay, AViewportPastTheWallIsOutlinedAtTheWallsEdge) {
  Wall w;
  const std::vector<OverlayViewport> vps = {{2, {-40, -30, 240, 180}}};
  w.draw({false, 0, 0, vps}, {.line_px = 1});
  const uint32_t c = overlayLevelRgba(2);
  EXPECT_EQ(w.at(0, 0), c);
  EXPECT_EQ(w.at(119, 59), c);
  EXPECT_EQ(w.at(60, 0), c);
  EXPECT_EQ(w.at(0, 30), c);
  EXPECT_EQ(w.at(60, 30), kBackground);
  EXPECT_EQ(w.count(c), 2 * 120 + 2 * 58);
}

TEST(Overlay, FinerLevelsLieOnTopOfCoarserOnes) {
  Wall w;
  // Listed fine first: the order of the list does not matter, the level does.
  const std::vector<OverlayViewport> vps = {{0, {0, 0, 20, 20}}, {1, {0, 0, 60, 40}}};
  w.draw({false, 0, 0, vps}, {.line_px = 1});
  EXPECT_EQ(w.at(0, 0), overlayLevelRgba(0));
  EXPECT_EQ(w.at(10, 0), overlayLevelRgba(0));
  EXPECT_EQ(w.at(30, 0), overlayLevelRgba(1));
  EXPECT_EQ(w.at(59, 39), overlayLevelRgba(1));
}

TEST(Overlay, GazeMarkerIsACrossCentredOnTheGazePixel) {
  Wall w;
  w.draw({true, 41.7, 29.2, {}}, {.marker_arm_px = 5, .marker_half_px = 1, .marker_outline_px = 1});
  // Centre pixel (41, 29), on the corner of four tiles: arms of 5, 3 thick.
  double sx = 0, sy = 0;
  int n = 0;
  for (int y = 0; y < 60; ++y) {
    for (int x = 0; x < 120; ++x) {
      if (w.at(x, y) != kOverlayGazeRgba) continue;
      sx += x;
      sy += y;
      ++n;
    }
  }
  EXPECT_EQ(n, 2 * 11 * 3 - 9);
  EXPECT_DOUBLE_EQ(sx / n, 41.0);
  EXPECT_DOUBLE_EQ(sy / n, 29.0);
  EXPECT_EQ(w.at(41, 29), kOverlayGazeRgba);
  EXPECT_EQ(w.at(46, 29), kOverlayGazeRgba);
  EXPECT_EQ(w.at(47, 29), kOverlayOutlineRgba);  // the rim
  EXPECT_EQ(w.at(48, 29), kBackground);
  EXPECT_EQ(w.at(44, 32), kBackground);  // between the arms
}

// Several viewers: every viewer's gaze gets the same marker; one off the wall, none.
TEST(Overlay, EveryViewersGazeIsMarked) {
  Wall w;
  const std::vector<std::array<double, 2>> more = {{{100.2, 10.5}}, {{5000.0, 10.0}}};
  FrameOverlay overlay{true, 20.5, 40.5, {}};
  overlay.more_gazes = more;
  w.draw(overlay, {.marker_arm_px = 5, .marker_half_px = 1, .marker_outline_px = 1});
  EXPECT_EQ(w.at(20, 40), kOverlayGazeRgba);
  EXPECT_EQ(w.at(100, 10), kOverlayGazeRgba);
  EXPECT_EQ(w.count(kOverlayGazeRgba), 2 * (2 * 11 * 3 - 9));
}

TEST(Overlay, ABadGazeOrViewportDrawsNothingAndNothingBreaks) {
  Wall w;
  const double nan = std::numeric_limits<double>::quiet_NaN();
  const double inf = std::numeric_limits<double>::infinity();
  for (const auto& [x, y] : {std::pair{nan, 3.0}, std::pair{3.0, inf}, std::pair{-1e30, 4.0},
                             std::pair{500.0, 10.0}, std::pair{-0.5, 10.0}}) {
    w.draw({true, x, y, {}});
    EXPECT_EQ(w.count(kBackground), 120 * 60) << x << "," << y;
  }
  const std::vector<OverlayViewport> vps = {
      {0, {500, 500, 40, 30}}, {1, {10, 10, 0, 30}}, {7, {10, 10, -5, -5}}};
  w.draw({false, 0, 0, vps});
  EXPECT_EQ(w.count(kBackground), 120 * 60);
}

TEST(Overlay, ATileOfTheWrongSizeIsLeftAlone) {
  TileBuffer tile(8, 8);
  tile.clear(kBackground);
  const std::vector<OverlayViewport> vps = {{0, {0, 0, 8, 8}}};
  drawOverlay({true, 4, 4, vps}, {0, 0, 16, 16}, {0, 0, 16, 8}, tile);
  for (uint32_t p : tile.rgba()) ASSERT_EQ(p, kBackground);
}

TEST(Overlay, DepthIsLeftAlone) {
  TileBuffer tile(8, 8);
  tile.clear(kBackground);
  const std::vector<OverlayViewport> vps = {{0, {0, 0, 8, 8}}};
  drawOverlay({true, 4, 4, vps}, {0, 0, 8, 8}, {0, 0, 8, 8}, tile);
  EXPECT_NE(tile.rgbaAt(0, 0), kBackground);
  for (uint32_t d : tile.depth()) ASSERT_EQ(d, kFarDepth);
}

// A picture (the pairing QR code) lands at its wall position across the tiles it meets, clipped
// to the wall, under the gaze marker; a picture whose pixels are not width · height draws nothing.
TEST(Overlay, AnImageIsDrawnAtItsPlaceAcrossTilesClippedToTheWall) {
  constexpr uint32_t kInk = packRgba(77, 88, 99);
  // 10 x 6 pixels at (35, 27): it straddles the four tiles around (40, 30).
  std::vector<uint32_t> rgba(60, kInk);
  rgba[0] = packRgba(1, 2, 3);  // its top-left pixel
  const OverlayImage image{35, 27, 10, 6, rgba};
  Wall w;
  FrameOverlay overlay;
  overlay.image = &image;
  w.draw(overlay);
  EXPECT_EQ(w.count(kInk), 59);
  EXPECT_EQ(w.at(35, 27), packRgba(1, 2, 3));
  EXPECT_EQ(w.at(44, 32), kInk);
  EXPECT_EQ(w.at(45, 32), kBackground);
  EXPECT_EQ(w.at(34, 27), kBackground);
  // Past the wall's right and bottom edges: only what lies on the wall.
  const OverlayImage corner{115, 57, 10, 6, rgba};
  Wall c;
  overlay.image = &corner;
  c.draw(overlay);
  EXPECT_EQ(c.count(kInk) + c.count(packRgba(1, 2, 3)), 5 * 3);
  // The marker lies on top of the picture.
  Wall m;
  overlay.image = &image;
  overlay.has_gaze = true;
  overlay.gaze_x_px = 40;
  overlay.gaze_y_px = 30;
  m.draw(overlay);
  EXPECT_EQ(m.at(40, 30), kOverlayGazeRgba);
  // Pixels that do not match the size: nothing.
  const OverlayImage bad{35, 27, 10, 7, rgba};
  Wall b;
  overlay = {};
  overlay.image = &bad;
  b.draw(overlay);
  EXPECT_EQ(b.count(kInk), 0);
}

}  // namespace
}  // namespace metawall::pixels

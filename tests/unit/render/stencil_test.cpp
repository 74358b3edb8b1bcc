// Stencil masks and seams (docs/ARCHITECTURE.md step 5): a coarser level leaves exactly the finer
// level's interior vacant and pushes its depth back in the finer level's band; the finer level
// draws only a checkerboard, in wall-coordinate phase, in its own outer band; composited, the seam
// shows the finer level where it drew and the coarser one in its holes.
#include <gtest/gtest.h>

#include "metawall/core/int_math.h"
#include "render_fixture.h"

namespace metawall::render {
namespace {

struct Levels {
  const mesh::TriangleMesh& lod = testing::syntheticMesh("engine", 30'000);
  metawall::testing::TempDir dir;
  std::string path = testing::writePartitions(dir, lod, 1, 64)[0];
  testing::TestWall wall{lod};
  // The fine level (scale 1) at an odd origin, the coarse one (scale 2) around it, so the fine
  // level's edges cut through coarse pixels.
  wall::Rect fine = wall.rect(291, 217, 1);
  wall::Rect coarse = wall.rect(192, 144, 2);
  static constexpr int kBand = 4;
};

TEST(Stencil, CoarserLevelLeavesExactlyTheFinerInteriorVacantAndPushesItsBandBack) {
  Levels t;
  ViewRequest plain = t.wall.request(t.coarse.x, t.coarse.y, 2);
  ViewRequest masked = plain;
  masked.higher_level_px = t.fine;
  masked.higher_scale = 1;
  masked.border_band_px = Levels::kBand;
  pixels::ViewportImage without, with;
  testing::renderFile(t.path, plain, without);
  testing::renderFile(t.path, masked, with);
  ASSERT_EQ(with.width(), plain.width);

  const wall::Rect interior{t.fine.x + Levels::kBand, t.fine.y + Levels::kBand,
                            t.fine.width - 2 * Levels::kBand, t.fine.height - 2 * Levels::kBand};
  size_t masked_drawn = 0, band_drawn = 0;
  for (int y = 0; y < with.height(); ++y) {
    for (int x = 0; x < with.width(); ++x) {
      const wall::Rect footprint{t.coarse.x + 2 * x, t.coarse.y + 2 * y, 2, 2};
      const size_t i = size_t(y) * with.width() + x;
      if (interior.contains(footprint)) {
        ASSERT_TRUE(with.vacant(x, y)) << "pixel " << x << "," << y << " inside the interior";
        masked_drawn += without.vacant(x, y) ? 0 : 1;
        continue;
      }
      ASSERT_EQ(with.vacant(x, y), without.vacant(x, y)) << "pixel " << x << "," << y;
      if (without.vacant(x, y)) continue;
      ASSERT_EQ(with.rgba()[i], without.rgba()[i]) << "pixel " << x << "," << y;
      if (!wall::intersect(footprint, t.fine).empty()) {
        ASSERT_GT(with.depth()[i], without.depth()[i]) << "band pixel " << x << "," << y;
        ASSERT_LT(with.depth()[i], pixels::kFarDepth);
        ++band_drawn;
      } else {
        ASSERT_EQ(with.depth()[i], without.depth()[i]) << "pixel " << x << "," << y;
      }
    }
  }
  // The model covers part of the interior and of the band, so both checks saw pixels.
  EXPECT_GT(masked_drawn, 500u);
  EXPECT_GT(band_drawn, 20u);
}

TEST(Stencil, FinerLevelDrawsACheckerboardInWallPhaseInItsOwnBand) {
  Levels t;
  // The fine level, and a scale-2 level overhanging the wall's top-left corner (negative origin).
  for (auto [x, y, s] : {std::tuple{t.fine.x, t.fine.y, 1}, std::tuple{-3, -5, 2}}) {
    SCOPED_TRACE(::testing::Message() << "origin " << x << "," << y << " scale " << s);
    ViewRequest plain = t.wall.request(x, y, s);
    ViewRequest banded = plain;
    banded.own_border_band_px = Levels::kBand;
    pixels::ViewportImage without, with;
    testing::renderFile(t.path, plain, without);
    testing::renderFile(t.path, banded, with);
    size_t holes = 0, kept = 0;
    for (int j = 0; j < with.height(); ++j) {
      for (int i = 0; i < with.width(); ++i) {
        const size_t k = size_t(j) * with.width() + i;
        const bool in_band = i < Levels::kBand || j < Levels::kBand ||
                             i >= with.width() - Levels::kBand ||
                             j >= with.height() - Levels::kBand;
        const int cell = core::floorDiv(x + s * i, s) + core::floorDiv(y + s * j, s);
        if (in_band && (cell & 1) != 0) {
          ASSERT_TRUE(with.vacant(i, j)) << "hole " << i << "," << j;
          holes += without.vacant(i, j) ? 0 : 1;
        } else {
          ASSERT_EQ(with.rgba()[k], without.rgba()[k]) << "pixel " << i << "," << j;
          ASSERT_EQ(with.depth()[k], without.depth()[k]) << "pixel " << i << "," << j;
          kept += (in_band && !without.vacant(i, j)) ? 1 : 0;
        }
      }
    }
    EXPECT_GT(holes, 0u);
    EXPECT_GT(kept, 0u);
  }
}

TEST(Stencil, CompositedSeamShowsTheFinerLevelWhereItDrewAndTheCoarserInItsHoles) {
  Levels t;
  ViewRequest fine = t.wall.request(t.fine.x, t.fine.y, 1);
  fine.own_border_band_px = Levels::kBand;
  ViewRequest coarse = t.wall.request(t.coarse.x, t.coarse.y, 2);
  coarse.higher_level_px = t.fine;
  coarse.border_band_px = Levels::kBand;
  std::vector<pixels::ViewportImage> images(2);
  testing::renderFile(t.path, coarse, images[0]);
  testing::renderFile(t.path, fine, images[1]);
  const std::vector<pixels::ViewportPlacement> placements = {coarse.placement, fine.placement};
  // The coarse level first, as compositors go in renderer-id order; depth decides anyway.
  const pixels::TileBuffer tile = testing::compositeImages(images, placements, t.fine);
  size_t fine_shown = 0, fine_drawn = 0, holes_checked = 0;
  for (int j = 0; j < tile.height(); ++j) {
    for (int i = 0; i < tile.width(); ++i) {
      const bool in_band = i < Levels::kBand || j < Levels::kBand ||
                           i >= tile.width() - Levels::kBand || j >= tile.height() - Levels::kBand;
      const int ci = (t.fine.x + i - t.coarse.x) / 2, cj = (t.fine.y + j - t.coarse.y) / 2;
      if (!images[1].vacant(i, j)) {
        ++fine_drawn;
        fine_shown += tile.rgbaAt(i, j) == images[1].rgba()[size_t(j) * tile.width() + i];
      } else {
        // A hole of the checkerboard, or the fine level drew nothing: the coarse level's pixel
        // shows, or the background where that one is vacant (stencilled: the interior).
        const uint32_t c =
            images[0].vacant(ci, cj) ? 0u : images[0].rgba()[size_t(cj) * images[0].width() + ci];
        ASSERT_EQ(tile.rgbaAt(i, j), c) << "pixel " << i << "," << j;
        holes_checked += in_band && !images[0].vacant(ci, cj);
      }
    }
  }
  EXPECT_GT(holes_checked, 0u);
  ASSERT_GT(fine_drawn, 1000u);
  // The coarse level's pushed-back depth loses against the fine level almost everywhere (it can
  // win only at silhouettes, where the coarse pixel covers a nearer surface).
  EXPECT_GE(double(fine_shown) / double(fine_drawn), 0.99);
}

// A fovea clamped to the wall's left edge (zoomed in, so the model reaches that edge), and the
// coarser level clamped with it, overhanging the edge by one wall pixel so its first column
// straddles it. Along the wall's edge there is nothing to blend with: no seam band there.
struct EdgeLevels {
  const mesh::TriangleMesh& lod = testing::syntheticMesh("engine", 30'000);
  metawall::testing::TempDir dir;
  std::string path = testing::writePartitions(dir, lod, 1, 64)[0];
  testing::TestWall wall{lod, 30.0, 2.5};
  wall::Rect plane{0, 0, wall.geometry.widthPx(), wall.geometry.heightPx()};
  wall::Rect fine = wall.rect(0, 151, 1);
  wall::Rect coarse = wall.rect(-1, 77, 2);
  static constexpr int kBand = 4;
};

TEST(Stencil, ViewportOnTheWallEdgeHasNoCheckerboardAlongThatEdgeButOnItsInnerSides) {
  EdgeLevels t;
  ViewRequest plain = t.wall.request(t.fine.x, t.fine.y, 1);
  plain.wall_px = t.plane;
  ViewRequest banded = plain;
  banded.own_border_band_px = EdgeLevels::kBand;
  pixels::ViewportImage without, with;
  testing::renderFile(t.path, plain, without);
  testing::renderFile(t.path, banded, with);
  size_t holes = 0, edge_drawn = 0;
  for (int j = 0; j < with.height(); ++j) {
    for (int i = 0; i < with.width(); ++i) {
      const size_t k = size_t(j) * with.width() + i;
      // The left side lies on the wall's edge; top, right and bottom are inner sides.
      const bool in_band = j < EdgeLevels::kBand || i >= with.width() - EdgeLevels::kBand ||
                           j >= with.height() - EdgeLevels::kBand;
      const int cell = t.fine.x + i + t.fine.y + j;
      if (in_band && (cell & 1) != 0) {
        ASSERT_TRUE(with.vacant(i, j)) << "hole " << i << "," << j;
        holes += without.vacant(i, j) ? 0 : 1;
      } else {
        ASSERT_EQ(with.rgba()[k], without.rgba()[k]) << "pixel " << i << "," << j;
        ASSERT_EQ(with.depth()[k], without.depth()[k]) << "pixel " << i << "," << j;
        edge_drawn += (i < EdgeLevels::kBand && !in_band && !without.vacant(i, j)) ? 1 : 0;
      }
    }
  }
  EXPECT_GT(holes, 0u);        // the inner sides still have their checkerboard
  EXPECT_GT(edge_drawn, 50u);  // the model reaches the wall's edge: the check saw pixels there
}

TEST(Stencil, AlongTheWallEdgeTheCoarserLevelLeavesNoBandAndTheSeamShowsOnlyTheFinerLevel) {
  EdgeLevels t;
  ViewRequest fine = t.wall.request(t.fine.x, t.fine.y, 1);
  fine.own_border_band_px = EdgeLevels::kBand;
  fine.wall_px = t.plane;
  ViewRequest coarse = t.wall.request(t.coarse.x, t.coarse.y, 2);
  coarse.higher_level_px = t.fine;
  coarse.border_band_px = EdgeLevels::kBand;
  coarse.wall_px = t.plane;
  ViewRequest coarse_plain = t.wall.request(t.coarse.x, t.coarse.y, 2);
  std::vector<pixels::ViewportImage> images(2);
  pixels::ViewportImage plain;
  testing::renderFile(t.path, coarse, images[0]);
  testing::renderFile(t.path, fine, images[1]);
  testing::renderFile(t.path, coarse_plain, plain);

  // The coarser level: the finer interior reaches past the wall's edge, so the pixels of the
  // straddling first column are vacant too; on the inner sides the pushed-back band remains.
  const int b = EdgeLevels::kBand;
  const wall::Rect interior{t.coarse.x - 2, t.fine.y + b, t.fine.right() - b - (t.coarse.x - 2),
                            t.fine.height - 2 * b};
  size_t straddling = 0, pushed = 0;
  for (int y = 0; y < plain.height(); ++y) {
    for (int x = 0; x < plain.width(); ++x) {
      const wall::Rect footprint{t.coarse.x + 2 * x, t.coarse.y + 2 * y, 2, 2};
      const size_t k = size_t(y) * plain.width() + x;
      if (interior.contains(footprint)) {
        ASSERT_TRUE(images[0].vacant(x, y)) << "coarse pixel " << x << "," << y;
        straddling += (x == 0 && !plain.vacant(x, y)) ? 1 : 0;
      } else if (!plain.vacant(x, y) && !wall::intersect(footprint, t.fine).empty()) {
        ASSERT_GT(images[0].depth()[k], plain.depth()[k]) << "band pixel " << x << "," << y;
        ++pushed;
      }
    }
  }
  EXPECT_GT(straddling, 10u);
  EXPECT_GT(pushed, 20u);

  // Composited: the fovea less its band (and one coarse pixel straddling the band's inside) on
  // the inner sides is the finer level alone, right up to the wall's edge (vacant where it drew
  // nothing: the coarser level is masked there).
  const std::vector<pixels::ViewportPlacement> placements = {coarse.placement, fine.placement};
  const pixels::TileBuffer tile = testing::compositeImages(images, placements, t.fine);
  size_t edge_checked = 0;
  for (int j = b + 2; j < tile.height() - b - 2; ++j) {
    for (int i = 0; i < tile.width() - b - 2; ++i) {
      const uint32_t want =
          images[1].vacant(i, j) ? 0u : images[1].rgba()[size_t(j) * tile.width() + i];
      ASSERT_EQ(tile.rgbaAt(i, j), want) << "pixel " << i << "," << j;
      edge_checked += (i < b && want != 0u) ? 1 : 0;
    }
  }
  EXPECT_GT(edge_checked, 50u);
}

}  // namespace
}  // namespace metawall::render

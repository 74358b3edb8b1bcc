#include "metawall/scanout/stitched_wall_sink.h"

#include <gtest/gtest.h>

#include "metawall/scanout/png_io.h"
#include "metawall/scanout/png_tile_sink.h"
#include "test_support.h"

namespace metawall::scanout {
namespace {

using test::patternColour;
using test::patternTile;

// A 3 × 2 wall of 16 × 12 tiles with 4-pixel bezels between columns and 3 between rows:
// 56 × 27 wall pixels.
constexpr int kTileW = 16, kTileH = 12, kBezelX = 4, kBezelY = 3;
constexpr uint32_t kBezelRgb = 0x10E020;

wall::WallGeometry wall3x2() {
  return test::makeWall(3, 2, kTileW, kTileH, kBezelX, kBezelY);
}

std::vector<pixels::TileBuffer> framesTiles(uint64_t frame) {
  std::vector<pixels::TileBuffer> tiles;
  for (int row = 0; row < 2; ++row) {
    for (int column = 0; column < 3; ++column) {
      tiles.push_back(patternTile(kTileW, kTileH, column, row, frame));
    }
  }
  return tiles;
}

std::vector<TileView> viewsOf(const std::vector<pixels::TileBuffer>& tiles) {
  std::vector<TileView> views;
  for (int i = 0; i < static_cast<int>(tiles.size()); ++i)
    views.push_back({i % 3, i / 3, &tiles[i]});
  return views;
}

// Every pixel of the stitched frame: tiles in place, bezels in their colour, all opaque.
void expectStitched(const Image& image, uint64_t frame) {
  ASSERT_EQ(image.width, 3 * kTileW + 2 * kBezelX);
  ASSERT_EQ(image.height, 2 * kTileH + kBezelY);
  const uint32_t bezel = opaqueFromRgb(kBezelRgb);
  for (int y = 0; y < image.height; ++y) {
    for (int x = 0; x < image.width; ++x) {
      const int column = x / (kTileW + kBezelX), tx = x % (kTileW + kBezelX);
      const int row = y / (kTileH + kBezelY), ty = y % (kTileH + kBezelY);
      const bool on_tile = tx < kTileW && ty < kTileH;
      const uint32_t expected =
          on_tile ? (patternColour(column, row, tx, ty, frame) | 0xFF000000u) : bezel;
      ASSERT_EQ(image.pixel(x, y), expected)
          << "frame " << frame << " at " << x << "," << y << (on_tile ? " (tile)" : " (bezel)");
    }
  }
}

TEST(StitchedWallSink, PathsFollowTheLaunchLayout) {
  EXPECT_EQ(wallFramePath("out", 42), std::filesystem::path("out/wall/frame_00042.png"));
}

TEST(StitchedWallSink, PutsTilesInPlaceAndBezelsInTheirColour) {
  test::ScratchDir dir;
  StitchedWallSink sink(dir.path(), wall3x2(), kBezelRgb);
  const auto tiles = framesTiles(1);
  const auto views = viewsOf(tiles);
  ASSERT_TRUE(sink.present(1, views));
  ASSERT_TRUE(sink.finish());
  auto image = readPng(wallFramePath(dir.path(), 1));
  ASSERT_TRUE(image) << image.error().message();
  expectStitched(*image, 1);
  std::filesystem::copy_file(wallFramePath(dir.path(), 1), test::artifactDir() / "stitched_3x2.png",
                             std::filesystem::copy_options::overwrite_existing);
}

TEST(StitchedWallSink, WritesAFrameOnlyWhenAllItsTilesArrived) {
  test::ScratchDir dir;
  StitchedWallSink sink(dir.path(), wall3x2(), kBezelRgb);
  const auto tiles = framesTiles(5);
  const auto views = viewsOf(tiles);
  const std::span<const TileView> all(views);
  // As a master compositor gathers them: its own tiles, then two other compositors' ones.
  ASSERT_TRUE(sink.present(5, all.subspan(0, 2)));
  EXPECT_FALSE(std::filesystem::exists(wallFramePath(dir.path(), 5)));
  ASSERT_TRUE(sink.present(5, all.subspan(4, 2)));
  ASSERT_TRUE(sink.present(5, all.subspan(2, 1)));  // a repeat of a tile counts once
  ASSERT_TRUE(sink.present(5, all.subspan(2, 1)));
  EXPECT_FALSE(std::filesystem::exists(wallFramePath(dir.path(), 5)));
  ASSERT_TRUE(sink.present(5, all.subspan(3, 1)));
  ASSERT_TRUE(std::filesystem::exists(wallFramePath(dir.path(), 5)));
  auto image = readPng(wallFramePath(dir.path(), 5));
  ASSERT_TRUE(image) << image.error().message();
  expectStitched(*image, 5);
  EXPECT_EQ(test::listDir(dir / "wall"), std::vector<std::string>{"frame_00005.png"});
}

TEST(StitchedWallSink, DropsAnIncompleteFrameWhenTheNextBegins) {
  test::ScratchDir dir;
  StitchedWallSink sink(dir.path(), wall3x2(), kBezelRgb);
  const auto tiles1 = framesTiles(1);
  const auto tiles2 = framesTiles(2);
  const auto views1 = viewsOf(tiles1);
  const auto views2 = viewsOf(tiles2);
  ASSERT_TRUE(sink.present(1, std::span(views1).first(5)));  // one tile never comes
  ASSERT_TRUE(sink.present(2, views2));
  ASSERT_TRUE(sink.present(1, std::span(views1).last(1)));  // too late: ignored
  ASSERT_TRUE(sink.finish());
  EXPECT_EQ(test::listDir(dir / "wall"), std::vector<std::string>{"frame_00002.png"});
  EXPECT_EQ(sink.stitcher().framesDropped(), 1u);
  EXPECT_EQ(sink.stitcher().tilesIgnored(), 1u);
  auto image = readPng(wallFramePath(dir.path(), 2));
  ASSERT_TRUE(image) << image.error().message();
  expectStitched(*image, 2);
}

TEST(StitchedWallSink, RejectsATileOfTheWrongSizeOrPlace) {
  test::ScratchDir dir;
  StitchedWallSink sink(dir.path(), wall3x2(), kBezelRgb);
  const pixels::TileBuffer small = patternTile(kTileW - 1, kTileH, 0, 0, 1);
  const TileView wrong_size[] = {{0, 0, &small}};
  core::Status presented = sink.present(1, wrong_size);
  ASSERT_FALSE(presented);
  EXPECT_NE(presented.error().message().find("tile c0_r0 is 15x12"), std::string::npos)
      << presented.error().message();
  const pixels::TileBuffer tile = patternTile(kTileW, kTileH, 0, 0, 1);
  const TileView outside[] = {{3, 0, &tile}};
  EXPECT_FALSE(sink.present(1, outside));
  EXPECT_EQ(sink.stitcher().pendingTiles(), 0);
}

TEST(StitchedWallSink, StitchesFromATileDirectoryLikeTheSinkDoes) {
  test::ScratchDir dir;
  // Three compositor processes, each writing its own two tiles.
  const auto tiles = framesTiles(9);
  const auto views = viewsOf(tiles);
  for (int compositor = 0; compositor < 3; ++compositor) {
    PngTileSink sink(dir.path());
    ASSERT_TRUE(sink.present(9, std::span(views).subspan(compositor * 2, 2)));
    ASSERT_TRUE(sink.finish());
  }
  ASSERT_TRUE(StitchedWallSink::stitchFromTileDir(dir.path(), wall3x2(), 9, kBezelRgb));
  auto image = readPng(wallFramePath(dir.path(), 9));
  ASSERT_TRUE(image) << image.error().message();
  expectStitched(*image, 9);
}

TEST(StitchedWallSink, StitchFromTileDirNamesAMissingTile) {
  test::ScratchDir dir;
  const auto tiles = framesTiles(3);
  const auto views = viewsOf(tiles);
  PngTileSink sink(dir.path());
  ASSERT_TRUE(sink.present(3, std::span(views).first(5)));
  core::Status stitched = StitchedWallSink::stitchFromTileDir(dir.path(), wall3x2(), 3);
  ASSERT_FALSE(stitched);
  EXPECT_NE(stitched.error().message().find(tileFramePath(dir.path(), 2, 1, 3).string()),
            std::string::npos)
      << stitched.error().message();
  EXPECT_FALSE(std::filesystem::exists(wallFramePath(dir.path(), 3)));
}

}  // namespace
}  // namespace metawall::scanout

#include "metawall/scanout/png_tile_sink.h"

#include <gtest/gtest.h>

#include <fstream>

#include "metawall/scanout/png_io.h"
#include "test_support.h"

namespace metawall::scanout {
namespace {

using test::patternColour;
using test::patternTile;

TEST(PngTileSink, PathsFollowTheLaunchLayout) {
  EXPECT_EQ(tileFramePath("out", 2, 1, 7),
            std::filesystem::path("out/tiles/c2_r1/frame_00007.png"));
  EXPECT_EQ(tileFramePath("out", 0, 0, 123456),
            std::filesystem::path("out/tiles/c0_r0/frame_123456.png"));
}

TEST(PngTileSink, WritesEveryTileOfEveryFrameWithItsPixelsOpaque) {
  test::ScratchDir dir;
  PngTileSink sink(dir.path());
  for (uint64_t frame = 1; frame <= 2; ++frame) {
    const pixels::TileBuffer a = patternTile(13, 7, 0, 0, frame);
    const pixels::TileBuffer b = patternTile(13, 7, 1, 0, frame);
    const TileView views[] = {{0, 0, &a}, {1, 0, &b}};
    ASSERT_TRUE(sink.present(frame, views));
  }
  ASSERT_TRUE(sink.finish());
  EXPECT_EQ(test::listDir(dir / "tiles"), (std::vector<std::string>{"c0_r0", "c1_r0"}));
  EXPECT_EQ(test::listDir(dir / "tiles/c1_r0"),
            (std::vector<std::string>{"frame_00001.png", "frame_00002.png"}));
  for (int column = 0; column <= 1; ++column) {
    for (uint64_t frame = 1; frame <= 2; ++frame) {
      auto image = readPng(tileFramePath(dir.path(), column, 0, frame));
      ASSERT_TRUE(image) << image.error().message();
      ASSERT_EQ(image->width, 13);
      ASSERT_EQ(image->height, 7);
      for (int y = 0; y < 7; ++y) {
        for (int x = 0; x < 13; ++x) {
          ASSERT_EQ(image->pixel(x, y), (patternColour(column, 0, x, y, frame) | 0xFF000000u))
              << "c" << column << " frame " << frame << " at " << x << "," << y;
        }
      }
    }
  }
  EXPECT_EQ(sink.name(), "png:" + dir.path().string());
}

TEST(PngTileSink, PresentAfterFinishIsAnError) {
  test::ScratchDir dir;
  PngTileSink sink(dir.path());
  ASSERT_TRUE(sink.finish());
  const pixels::TileBuffer a = patternTile(4, 4, 0, 0, 1);
  const TileView views[] = {{0, 0, &a}};
  EXPECT_FALSE(sink.present(1, views));
}

TEST(PngTileSink, UnwritableDirectoryIsAnErrorNamingIt) {
  test::ScratchDir dir;
  {
    std::ofstream blocker(dir / "tiles");  // a file where the directory should go
  }
  PngTileSink sink(dir.path());
  const pixels::TileBuffer a = patternTile(4, 4, 0, 0, 1);
  const TileView views[] = {{0, 0, &a}};
  core::Status presented = sink.present(1, views);
  ASSERT_FALSE(presented);
  EXPECT_NE(presented.error().message().find((dir / "tiles").string()), std::string::npos)
      << presented.error().message();
}

}  // namespace
}  // namespace metawall::scanout

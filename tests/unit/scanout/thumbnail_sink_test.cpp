#include "metawall/scanout/thumbnail_sink.h"

#include <gtest/gtest.h>

#include <cstdint>
#include <fstream>
#include <vector>

#include "metawall/scanout/image_scale.h"
#include "metawall/scanout/make_sink.h"
#include "metawall/scanout/png_io.h"
#include "test_support.h"

namespace metawall::scanout {
namespace {

using std::chrono::milliseconds;

TEST(ImageScale, FitsWithinTheBoxWithTheAspectKeptAndNeverScalesUp) {
  EXPECT_EQ(fitWithin(960, 720, 480, 270), (std::pair{360, 270}));
  EXPECT_EQ(fitWithin(3840, 1080, 480, 270), (std::pair{480, 135}));
  EXPECT_EQ(fitWithin(100, 50, 480, 270), (std::pair{100, 50}));
  EXPECT_EQ(fitWithin(10000, 1, 100, 100), (std::pair{100, 1}));
}

TEST(ImageScale, BoxFilterAveragesEachFootprint) {
  // 4 x 2 pixels to 2 x 1: each output pixel is the mean of a 2 x 2 block.
  std::vector<uint8_t> src(4 * 2 * 4, 0);
  auto set = [&](int x, int y, uint8_t r, uint8_t g, uint8_t b, uint8_t a) {
    uint8_t* p = &src[static_cast<size_t>((y * 4 + x) * 4)];
    p[0] = r;
    p[1] = g;
    p[2] = b;
    p[3] = a;
  };
  set(0, 0, 0, 0, 0, 255);
  set(1, 0, 100, 0, 0, 255);
  set(0, 1, 200, 0, 0, 255);
  set(1, 1, 100, 40, 0, 255);
  for (int y = 0; y < 2; ++y) {
    for (int x = 2; x < 4; ++x) set(x, y, 10, 20, 30, 255);
  }
  const auto out = downscaleBox(src, 4, 2, 16, 2, 1);
  ASSERT_EQ(out.size(), 8u);
  EXPECT_EQ((std::vector<uint8_t>(out.begin(), out.begin() + 4)),
            (std::vector<uint8_t>{100, 10, 0, 255}));
  EXPECT_EQ((std::vector<uint8_t>(out.begin() + 4, out.end())),
            (std::vector<uint8_t>{10, 20, 30, 255}));
}

TEST(ImageScale, EverySourcePixelCountsOnceAtOddRatios) {
  // 7 x 5 to 3 x 2 of a uniform picture stays uniform, and of one bright pixel somewhere keeps it
  // in the output pixel whose footprint holds it.
  std::vector<uint8_t> src(7 * 5 * 4, 50);
  EXPECT_EQ(downscaleBox(src, 7, 5, 28, 3, 2), std::vector<uint8_t>(3 * 2 * 4, 50));
  src[static_cast<size_t>((4 * 7 + 6) * 4)] = 250;  // (6, 4): the bottom-right output pixel
  const auto out = downscaleBox(src, 7, 5, 28, 3, 2);
  EXPECT_GT(out[static_cast<size_t>((1 * 3 + 2) * 4)], 50);
  for (int i = 0; i < 5; ++i) EXPECT_EQ(out[static_cast<size_t>(i * 4)], 50) << i;
}

TEST(ThumbnailSpec, ParsesFileAndSize) {
  auto a = parseThumbnailSpec("out/thumbnail.png");
  ASSERT_TRUE(a) << a.error().message();
  EXPECT_EQ(a->path, "out/thumbnail.png");
  EXPECT_EQ(a->width, 480);
  EXPECT_EQ(a->height, 270);
  auto b = parseThumbnailSpec("out/t.png@320x200");
  ASSERT_TRUE(b) << b.error().message();
  EXPECT_EQ(b->path, "out/t.png");
  EXPECT_EQ(b->width, 320);
  EXPECT_EQ(b->height, 200);
  auto c = parseThumbnailSpec("out/me@home.png");  // not a size: part of the name
  ASSERT_TRUE(c) << c.error().message();
  EXPECT_EQ(c->path, "out/me@home.png");
  for (const char* bad : {"t.png@320", "t.png@0x10", "t.png@320x200@60", "@320x200", ""}) {
    EXPECT_FALSE(parseThumbnailSpec(bad)) << bad;
  }
  EXPECT_NE(parseThumbnailSpec("t.png@32x").error().message().find("bad thumbnail size '32x'"),
            std::string::npos);
}

// A 2 x 2 wall of 40 x 30 tiles with 4-pixel bezels: 84 x 64, thumbnails of 42 x 32.
class ThumbnailSinkTest : public ::testing::Test {
 protected:
  wall::WallGeometry wall = test::makeWall(2, 2, 40, 30, 4, 4);
  test::ScratchDir dir;
  int64_t now_us = 1'000'000;

  ThumbnailOptions options() {
    ThumbnailOptions o;
    o.path = dir.path() / "sub" / "thumbnail.png";
    o.max_width = 42;
    o.max_height = 100;
    o.bezel_rgb = 0x102030;
    o.clock_us = [this] { return now_us; };
    return o;
  }
  // Every tile of frame `frame` in one colour whose red byte is the frame number.
  static std::vector<pixels::TileBuffer> tiles(uint64_t frame) {
    std::vector<pixels::TileBuffer> t;
    for (int i = 0; i < 4; ++i) {
      t.push_back(test::solidTile(40, 30, pixels::packRgba(static_cast<uint8_t>(frame), 100, 200)));
    }
    return t;
  }
  static std::vector<TileView> views(const std::vector<pixels::TileBuffer>& t) {
    return {{0, 0, &t[0]}, {1, 0, &t[1]}, {0, 1, &t[2]}, {1, 1, &t[3]}};
  }
  // The red byte of the thumbnail's top-left pixel (inside tile c0_r0): the frame it shows.
  int shownFrame() {
    auto png = readPng(dir.path() / "sub" / "thumbnail.png");
    if (!png) return -1;
    return static_cast<int>(png->pixel(2, 2) & 0xFF);
  }
};

TEST_F(ThumbnailSinkTest, WritesTheWholeWallScaledDownWithItsBezels) {
  auto sink = ThumbnailSink::open(wall, options());
  ASSERT_TRUE(sink) << sink.error().message();
  EXPECT_EQ((*sink)->width(), 42);
  EXPECT_EQ((*sink)->height(), 32);
  EXPECT_EQ((*sink)->name(), "thumb:" + (dir.path() / "sub" / "thumbnail.png").string());
  const auto t = tiles(7);
  const auto v = views(t);
  ASSERT_TRUE((*sink)->present(7, v));
  auto png = readPng(dir.path() / "sub" / "thumbnail.png");
  ASSERT_TRUE(png) << png.error().message();
  ASSERT_EQ(png->width, 42);
  ASSERT_EQ(png->height, 32);
  EXPECT_EQ(png->pixel(3, 3), pixels::packRgba(7, 100, 200));
  EXPECT_EQ(png->pixel(38, 28), pixels::packRgba(7, 100, 200));
  // The bezel column (wall x 40..43 is thumbnail x 20..21) in the bezel colour.
  EXPECT_EQ(png->pixel(20, 5), opaqueFromRgb(0x102030));
  EXPECT_EQ(png->pixel(5, 15), opaqueFromRgb(0x102030));
  EXPECT_EQ((*sink)->framesWritten(), 1u);
}

TEST_F(ThumbnailSinkTest, WritesAtMostEveryIntervalAndTheNewestFrameAtTheEnd) {
  auto sink = ThumbnailSink::open(wall, options());
  ASSERT_TRUE(sink) << sink.error().message();
  for (uint64_t frame = 1; frame <= 5; ++frame) {
    const auto t = tiles(frame);
    ASSERT_TRUE((*sink)->present(frame, views(t)));
    now_us += 50'000;  // 20 frames a second
  }
  // Frame 1 at once; frame 5 came 200 ms after it.
  EXPECT_EQ((*sink)->framesWritten(), 2u);
  EXPECT_EQ(shownFrame(), 5);
  for (uint64_t frame = 6; frame <= 7; ++frame) {
    const auto t = tiles(frame);
    ASSERT_TRUE((*sink)->present(frame, views(t)));
    now_us += 50'000;
  }
  EXPECT_EQ((*sink)->framesWritten(), 2u);
  EXPECT_EQ(shownFrame(), 5);
  ASSERT_TRUE((*sink)->finish());
  EXPECT_EQ((*sink)->framesWritten(), 3u);
  EXPECT_EQ((*sink)->lastWrittenFrame(), 7u);
  EXPECT_EQ(shownFrame(), 7);
  EXPECT_FALSE((*sink)->present(8, views(tiles(8))));
}

TEST_F(ThumbnailSinkTest, AFrameKeptBackIsWrittenOnceItsTimeComes) {
  auto sink = ThumbnailSink::open(wall, options());
  ASSERT_TRUE(sink) << sink.error().message();
  ASSERT_TRUE((*sink)->present(1, views(tiles(1))));
  now_us += 10'000;
  ASSERT_TRUE((*sink)->present(2, views(tiles(2))));
  EXPECT_EQ(shownFrame(), 1);
  now_us += 300'000;
  // Frame 3's first tile arrives: frame 2 is due and written before frame 3 is complete.
  const auto t3 = tiles(3);
  const TileView first[] = {{0, 0, &t3[0]}};
  ASSERT_TRUE((*sink)->present(3, first));
  EXPECT_EQ(shownFrame(), 2);
  EXPECT_EQ((*sink)->lastWrittenFrame(), 2u);
}

TEST_F(ThumbnailSinkTest, WaitsOnlyForTheTilesItIsGiven) {
  ThumbnailOptions o = options();
  o.tiles = {{1, 1}};
  auto sink = ThumbnailSink::open(wall, o);
  ASSERT_TRUE(sink) << sink.error().message();
  const auto t = tiles(9);
  const TileView mine[] = {{1, 1, &t[3]}};
  ASSERT_TRUE((*sink)->present(9, mine));
  auto png = readPng(dir.path() / "sub" / "thumbnail.png");
  ASSERT_TRUE(png) << png.error().message();
  EXPECT_EQ(png->pixel(40, 30), pixels::packRgba(9, 100, 200));
  EXPECT_EQ(png->pixel(3, 3), opaqueFromRgb(0x102030));  // a tile it does not get
}

TEST_F(ThumbnailSinkTest, NothingCompleteNothingWritten) {
  auto sink = ThumbnailSink::open(wall, options());
  ASSERT_TRUE(sink) << sink.error().message();
  const auto t = tiles(1);
  const TileView some[] = {{0, 0, &t[0]}};
  ASSERT_TRUE((*sink)->present(1, some));
  ASSERT_TRUE((*sink)->finish());
  EXPECT_FALSE(std::filesystem::exists(dir.path() / "sub" / "thumbnail.png"));
  EXPECT_EQ((*sink)->framesWritten(), 0u);
}

TEST_F(ThumbnailSinkTest, AFailedWriteIsAnErrorAndTheSinkGoesOn) {
  ThumbnailOptions o = options();
  o.path = dir.path() / "missing" / "x.png";
  auto sink = ThumbnailSink::open(wall, o);
  ASSERT_TRUE(sink) << sink.error().message();
  // A file where the directory should be: the directory cannot be made.
  { std::ofstream blocker(dir.path() / "missing"); }
  auto s = (*sink)->present(1, views(tiles(1)));
  ASSERT_FALSE(s);
  EXPECT_NE(s.error().message().find("missing"), std::string::npos) << s.error().message();
  std::filesystem::remove(dir.path() / "missing");
  now_us += 1'000'000;
  EXPECT_TRUE((*sink)->present(2, views(tiles(2))));
  EXPECT_TRUE(std::filesystem::exists(dir.path() / "missing" / "x.png"));
}

TEST_F(ThumbnailSinkTest, RefusesOptionsThatMakeNoThumbnail) {
  ThumbnailOptions o = options();
  o.max_width = 0;
  EXPECT_FALSE(ThumbnailSink::open(wall, o));
  o = options();
  o.path.clear();
  EXPECT_FALSE(ThumbnailSink::open(wall, o));
  o = options();
  o.tiles = {{2, 0}};
  auto s = ThumbnailSink::open(wall, o);
  ASSERT_FALSE(s);
  EXPECT_NE(s.error().message().find("c2_r0 is outside"), std::string::npos);
}

TEST(MakeSink, MakesAThumbnailOfTheWall) {
  test::ScratchDir dir;
  SinkContext ctx;
  ctx.geometry = test::makeWall(2, 1, 320, 240);
  auto sink = makeSink("thumb:" + (dir.path() / "t.png").string() + "@160x160", ctx);
  ASSERT_TRUE(sink) << sink.error().message();
  const pixels::TileBuffer a = test::solidTile(320, 240, pixels::packRgba(1, 2, 3));
  const TileView views[] = {{0, 0, &a}, {1, 0, &a}};
  ASSERT_TRUE((*sink)->present(1, views));
  auto png = readPng(dir.path() / "t.png");
  ASSERT_TRUE(png) << png.error().message();
  EXPECT_EQ(png->width, 160);
  EXPECT_EQ(png->height, 60);
  auto bad = makeSink("thumb:", ctx);
  ASSERT_FALSE(bad);
  EXPECT_NE(bad.error().message().find("thumb:FILE[@WxH]"), std::string::npos);
  EXPECT_FALSE(makeSink("thumb:t.png@1x", ctx));
  EXPECT_NE(sinkSpecHelp().find("thumb:FILE.png[@WxH]"), std::string::npos);
}

}  // namespace
}  // namespace metawall::scanout

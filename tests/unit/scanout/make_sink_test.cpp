#include "metawall/scanout/make_sink.h"

#include <gtest/gtest.h>

#include <cstdlib>

#include <fmt/format.h>

#include "metawall/scanout/png_tile_sink.h"
#include "metawall/scanout/stitched_wall_sink.h"
#include "test_support.h"

namespace metawall::scanout {
namespace {

SinkContext context() {
  SinkContext ctx;
  ctx.geometry = test::makeWall(2, 1, 32, 24, 4, 0);
  return ctx;
}

// The message as metawall-compositord reports it, with its flag in front.
std::string errorOf(std::string_view spec, const SinkContext& ctx) {
  auto sink = makeSink(spec, ctx);
  if (sink) return "(no error)";
  return sink.error().context(fmt::format("--out '{}'", spec)).message();
}

TEST(MakeSink, MakesPngAndWallSinksThatWriteTheirFiles) {
  test::ScratchDir dir;
  const SinkContext ctx = context();
  auto png = makeSink("png:" + dir.path().string(), ctx);
  ASSERT_TRUE(png) << png.error().message();
  EXPECT_EQ((*png)->name(), "png:" + dir.path().string());
  auto wall = makeSink("wall:" + dir.path().string(), ctx);
  ASSERT_TRUE(wall) << wall.error().message();
  EXPECT_EQ((*wall)->name(), "wall:" + dir.path().string());
  const pixels::TileBuffer a = test::patternTile(32, 24, 0, 0, 1);
  const pixels::TileBuffer b = test::patternTile(32, 24, 1, 0, 1);
  const TileView views[] = {{0, 0, &a}, {1, 0, &b}};
  ASSERT_TRUE((*png)->present(1, views));
  ASSERT_TRUE((*wall)->present(1, views));
  EXPECT_TRUE(std::filesystem::exists(tileFramePath(dir.path(), 1, 0, 1)));
  EXPECT_TRUE(std::filesystem::exists(wallFramePath(dir.path(), 1)));
}

TEST(MakeSink, MakesMoviesOfTheWallAndOfEachTile) {
  test::ScratchDir dir;
  const SinkContext ctx = context();
  auto wall = makeSink("movie:" + (dir / "wall.mp4").string(), ctx);
  ASSERT_TRUE(wall) << wall.error().message();
  EXPECT_EQ((*wall)->name(), "movie:" + (dir / "wall.mp4").string());
  auto tiles = makeSink("movie-tile:" + (dir / "c{col}_r{row}.mp4").string(), ctx);
  ASSERT_TRUE(tiles) << tiles.error().message();
  const pixels::TileBuffer a = test::patternTile(32, 24, 0, 0, 1);
  const pixels::TileBuffer b = test::patternTile(32, 24, 1, 0, 1);
  const TileView views[] = {{0, 0, &a}, {1, 0, &b}};
  for (uint64_t frame = 1; frame <= 3; ++frame) {
    ASSERT_TRUE((*wall)->present(frame, views));
    ASSERT_TRUE((*tiles)->present(frame, views));
  }
  ASSERT_TRUE((*wall)->finish());
  ASSERT_TRUE((*tiles)->finish());
  EXPECT_EQ(test::listDir(dir.path()),
            (std::vector<std::string>{"c0_r0.mp4", "c1_r0.mp4", "wall.mp4"}));
}

TEST(MakeSink, MovieTileOfOneTileNeedsNoPlaceholders) {
  test::ScratchDir dir;
  SinkContext ctx = context();
  ctx.tiles = {{1, 0}};
  auto sink = makeSink("movie-tile:" + (dir / "mine.mp4").string(), ctx);
  ASSERT_TRUE(sink) << sink.error().message();
  EXPECT_EQ((*sink)->name(), "movie-tile(c1_r0):" + (dir / "mine.mp4").string());
}

TEST(MakeSink, MovieTileOfSeveralTilesNeedsPlaceholders) {
  test::ScratchDir dir;
  const std::string spec = "movie-tile:" + (dir / "x.mp4").string();
  EXPECT_EQ(errorOf(spec, context()),
            "--out '" + spec +
                "': this compositor scans out 2 tiles; put {col} and {row} in the file name, "
                "e.g. movie-tile:out/c{col}_r{row}.mp4");
  EXPECT_TRUE(test::listDir(dir.path()).empty());
}

TEST(MakeSink, UnknownKindsListTheValidOnes) {
  const std::string error = errorOf("tape:/dev/st0", context());
  EXPECT_EQ(error,
            "--out 'tape:/dev/st0': unknown output kind 'tape'; valid outputs: " + sinkSpecHelp());
  for (const char* spec : {"png", "movie", "wall:", "movie-tile"}) {
    EXPECT_NE(errorOf(spec, context()).find("needs an argument"), std::string::npos) << spec;
  }
  EXPECT_NE(errorOf("png@1x1", context()).find("unknown output"), std::string::npos);
  EXPECT_NE(errorOf("", context()).find("unknown output kind ''"), std::string::npos);
  EXPECT_NE(sinkSpecHelp().find("png:DIR"), std::string::npos);
  EXPECT_NE(sinkSpecHelp().find("kms[:CONNECTOR][@WxH[@HZ]]"), std::string::npos);
}

TEST(MakeSink, ChecksTheWallAndTheTiles) {
  SinkContext bad = context();
  bad.geometry.tile_width_px = 0;
  EXPECT_NE(errorOf("wall:out", bad).find("tile_width_px must be > 0"), std::string::npos)
      << errorOf("wall:out", bad);
  SinkContext outside = context();
  outside.tiles = {{5, 0}};
  EXPECT_NE(errorOf("window", outside).find("tile c5_r0 is outside"), std::string::npos);
}

TEST(MakeSink, WindowSpecsAreParsedBeforeAnyDisplayIsNeeded) {
  EXPECT_NE(errorOf("window:tiles", context()).find("unknown window view 'tiles'"),
            std::string::npos);
  EXPECT_NE(errorOf("window@640x", context()).find("bad mode '640x'"), std::string::npos);
  EXPECT_NE(errorOf("window:wall@640x480@60", context()).find("not a refresh rate"),
            std::string::npos);
}

TEST(MakeSink, WindowWithoutDisplayReportsItWithTheSpec) {
  const char* old = std::getenv("DISPLAY");
  const std::string saved = old != nullptr ? old : "";
  ::unsetenv("DISPLAY");
  ::setenv("SDL_VIDEODRIVER", "x11", 1);
  const std::string error = errorOf("window@640x480", context());
  if (old != nullptr) ::setenv("DISPLAY", saved.c_str(), 1);
  ::unsetenv("SDL_VIDEODRIVER");
  EXPECT_EQ(error.rfind("--out 'window@640x480': window: no display (DISPLAY is not set)", 0), 0u)
      << error;
}

TEST(MakeSink, KmsSpecsAreParsedAndTheDeviceIsNamed) {
  SinkContext ctx = context();
  ctx.kms_device = "/dev/dri/card-metawall-none";
  EXPECT_NE(errorOf("kms:HDMI-A-1@19x", ctx).find("bad mode '19x'"), std::string::npos);
  EXPECT_NE(errorOf("kms:HDMI-A-1:c7_r0", ctx).find("not one of this compositor's tiles"),
            std::string::npos);
#ifdef METAWALL_HAVE_KMS
  EXPECT_EQ(errorOf("kms:HDMI-A-1@1920x1080:c1_r0", ctx),
            "--out 'kms:HDMI-A-1@1920x1080:c1_r0': no KMS device: /dev/dri/card-metawall-none: "
            "No such file or directory");
  EXPECT_EQ(errorOf("kms@1920x1080", ctx),
            "--out 'kms@1920x1080': no KMS device: /dev/dri/card-metawall-none: No such file or "
            "directory");
#else
  EXPECT_NE(errorOf("kms", ctx).find("no KMS output"), std::string::npos);
#endif
}

}  // namespace
}  // namespace metawall::scanout

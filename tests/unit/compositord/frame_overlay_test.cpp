// The overlay's viewports from a frame's stats, and the picture file it shows (daemons/compositord
// frame_overlay.h).
#include "frame_overlay.h"

#include <gtest/gtest.h>

#include <chrono>
#include <climits>
#include <filesystem>
#include <fstream>
#include <thread>
#include <vector>

#include "metawall/scanout/png_io.h"
#include "temp_dir.h"

namespace metawall::compositord {
namespace {

FrameStats::Renderer renderer(uint32_t id, uint32_t level, int32_t x, int32_t y, uint32_t scale) {
  FrameStats::Renderer r;
  r.id = id;
  r.level = level;
  r.viewport_x = x;
  r.viewport_y = y;
  r.scale = scale;
  return r;
}

TEST(FrameOverlay, EachLevelsViewportOnceAtItsScale) {
  FrameStats stats;
  // Four renderers of the fovea share one viewport; level 1 at scale 2, level 2 past the wall.
  for (uint32_t id = 0; id < 4; ++id) stats.renderers.push_back(renderer(id, 0, 100, 80, 1));
  stats.renderers.push_back(renderer(4, 1, -60, -40, 2));
  stats.renderers.push_back(renderer(5, 2, -320, -240, 4));
  const auto v = overlayViewports(stats, 320, 240);
  ASSERT_EQ(v.size(), 3u);
  EXPECT_EQ(v[0].level, 0u);
  EXPECT_EQ(v[0].rect, (wall::Rect{100, 80, 320, 240}));
  EXPECT_EQ(v[1].level, 1u);
  EXPECT_EQ(v[1].rect, (wall::Rect{-60, -40, 640, 480}));
  EXPECT_EQ(v[2].level, 2u);
  EXPECT_EQ(v[2].rect, (wall::Rect{-320, -240, 1280, 960}));
}

TEST(FrameOverlay, NoRenderersNoViewports) {
  EXPECT_TRUE(overlayViewports(FrameStats{}, 320, 240).empty());
}

TEST(FrameOverlay, HugeNumbersAreClampedSoThatARectangleStaysAnInt) {
  FrameStats stats;
  stats.renderers.push_back(renderer(0, 0, INT_MAX, INT_MIN, UINT32_MAX));
  const auto v = overlayViewports(stats, 320, 240);
  ASSERT_EQ(v.size(), 1u);
  const wall::Rect r = v[0].rect;
  EXPECT_GT(r.x, 0);
  EXPECT_LT(r.y, 0);
  EXPECT_GT(r.width, 0);
  // right() and bottom() do not overflow.
  EXPECT_GT(static_cast<int64_t>(r.x) + r.width, 0);
  EXPECT_LE(static_cast<int64_t>(r.x) + r.width, INT_MAX);
}

// --overlay-image: nothing until the file appears, the picture once it does, the same picture
// while the file stays as it is or turns into garbage (an error once), a new one when it changes.
TEST(OverlayImageFile, ReadsThePngWhenItAppearsAndAgainWhenItChanges) {
  metawall::testing::TempDir dir;
  const std::filesystem::path png = dir.file("pair.png");
  OverlayImageFile file(png);
  auto r = file.poll();
  ASSERT_TRUE(r.ok());
  EXPECT_FALSE(*r) << "no file yet";
  EXPECT_EQ(file.image(16, 16).width, 0);
  const auto write = [&](int w, int h, uint8_t grey) {
    std::vector<uint8_t> rgba(static_cast<size_t>(w * h * 4), grey);
    ASSERT_TRUE(scanout::writePngAtomic(png, w, h, rgba, static_cast<size_t>(w) * 4).ok());
  };
  write(8, 4, 200);
  r = file.poll();
  ASSERT_TRUE(r.ok()) << r.error().message();
  EXPECT_TRUE(*r);
  pixels::OverlayImage image = file.image(16, 16);
  EXPECT_EQ(image.x_px, 16);
  EXPECT_EQ(image.width, 8);
  EXPECT_EQ(image.height, 4);
  ASSERT_EQ(image.rgba.size(), 32u);
  EXPECT_EQ(image.rgba[0], pixels::packRgba(200, 200, 200, 200));
  r = file.poll();
  ASSERT_TRUE(r.ok());
  EXPECT_FALSE(*r) << "unchanged";
  // Garbage: an error naming the option, the picture kept.
  std::this_thread::sleep_for(std::chrono::milliseconds(10));
  { std::ofstream(png, std::ios::trunc) << "not a png"; }
  r = file.poll();
  ASSERT_FALSE(r.ok());
  EXPECT_NE(r.error().message().find("--overlay-image"), std::string::npos) << r.error().message();
  EXPECT_EQ(file.image(0, 0).width, 8);
  r = file.poll();
  ASSERT_TRUE(r.ok()) << "the same garbage is said once";
  std::this_thread::sleep_for(std::chrono::milliseconds(10));
  write(5, 5, 9);
  r = file.poll();
  ASSERT_TRUE(r.ok());
  EXPECT_TRUE(*r);
  EXPECT_EQ(file.image(0, 0).width, 5);
}

}  // namespace
}  // namespace metawall::compositord

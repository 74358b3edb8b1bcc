// The overlay's viewports from a frame's stats (daemons/compositord frame_overlay.h).
#include "frame_overlay.h"

#include <gtest/gtest.h>

#include <climits>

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

}  // namespace
}  // namespace metawall::compositord

#include "metawall/pixels/compositor.h"

#include <gtest/gtest.h>

#include <random>
#include <vector>

#include "metawall/pixels/composite.h"
#include "test_fragments.h"

namespace metawall::pixels {
namespace {

using testing::randomFragment;
using testing::sameTile;

constexpr uint32_t kBackground = packRgba(12, 34, 56);

// A row of three 21 × 13 tiles with 2-pixel bezels, and random fragments of 21 × 13 viewports
// at s = 1..3 all over it.
struct Scene {
  std::vector<wall::Rect> rects{{0, 0, 21, 13}, {23, 0, 21, 13}, {46, 0, 21, 13}};
  std::vector<v1::Fragment> fragments;
  std::vector<const v1::Fragment*> order;

  explicit Scene(uint32_t seed, int count = 8) {
    std::mt19937 rng(seed);
    for (int i = 0; i < count; ++i) {
      const int s = 1 + i % 3;
      const ViewportPlacement p{static_cast<int>(rng() % 70) - 20,
                                static_cast<int>(rng() % 20) - 10, s};
      fragments.push_back(randomFragment(rng, p, {0, 0, 21, 13}));
    }
    for (const auto& f : fragments) order.push_back(&f);
  }

  // Clear and compositeFragment on this thread, tile after tile.
  std::vector<TileBuffer> sequential() const {
    std::vector<TileBuffer> tiles;
    for (const wall::Rect& r : rects) {
      TileBuffer& tile = tiles.emplace_back(r.width, r.height);
      tile.clear(kBackground);
      for (const v1::Fragment* f : order) compositeFragment(*f, r, tile);
    }
    return tiles;
  }

  std::vector<TileBuffer> withCompositor(Compositor& compositor) const {
    std::vector<TileBuffer> tiles;
    for (const wall::Rect& r : rects) tiles.emplace_back(r.width, r.height);
    std::vector<CompositeTarget> targets;
    for (size_t i = 0; i < rects.size(); ++i) targets.push_back({rects[i], &tiles[i], order});
    compositor.compositeFrame(targets, kBackground);
    return tiles;
  }
};

TEST(Compositor, ThreadedFrameEqualsSingleThreaded) {
  const Scene scene(42);
  const std::vector<TileBuffer> expected = scene.sequential();
  for (int threads = 1; threads <= 3; ++threads) {
    for (int band_rows : {0, 1, 2, 3, 5}) {
      Compositor compositor({threads, band_rows});
      EXPECT_EQ(compositor.threads(), threads);
      const std::vector<TileBuffer> tiles = scene.withCompositor(compositor);
      for (size_t i = 0; i < tiles.size(); ++i) {
        ASSERT_TRUE(sameTile(tiles[i], expected[i]))
            << "tile " << i << ", " << threads << " threads, bands of " << band_rows << " rows";
      }
    }
  }
}

TEST(Compositor, ReusedAcrossFramesGivesEachFramesImage) {
  Compositor compositor({3, 2});
  for (uint32_t frame = 1; frame <= 20; ++frame) {
    const Scene scene(frame, static_cast<int>(frame % 5));
    const std::vector<TileBuffer> expected = scene.sequential();
    const std::vector<TileBuffer> tiles = scene.withCompositor(compositor);
    for (size_t i = 0; i < tiles.size(); ++i) {
      ASSERT_TRUE(sameTile(tiles[i], expected[i])) << "frame " << frame << " tile " << i;
    }
  }
}

TEST(Compositor, FrameWithoutFragmentsIsBackground) {
  Compositor compositor({2, 1});
  TileBuffer tile(5, 4);
  tile.clear(1);
  for (auto& d : tile.depth()) d = 3;
  const CompositeTarget target{{0, 0, 5, 4}, &tile, {}};
  compositor.compositeFrame({&target, 1}, kBackground);
  for (int y = 0; y < 4; ++y) {
    for (int x = 0; x < 5; ++x) {
      EXPECT_EQ(tile.rgbaAt(x, y), kBackground);
      EXPECT_EQ(tile.depthAt(x, y), kFarDepth);
    }
  }
}

// A frame with nothing to composite returns at once and leaves the workers ready: the next
// frames are whole (a job of no bands must not be left for them, nor wait for them).
TEST(Compositor, FrameWithoutTargetsLeavesTheNextFramesWhole) {
  Compositor compositor({3, 2});
  for (uint32_t frame = 1; frame <= 3; ++frame) {
    compositor.compositeFrame({}, kBackground);
    const Scene scene(frame);
    const std::vector<TileBuffer> expected = scene.sequential();
    const std::vector<TileBuffer> tiles = scene.withCompositor(compositor);
    ASSERT_EQ(tiles.size(), expected.size());
    for (size_t i = 0; i < tiles.size(); ++i) {
      ASSERT_TRUE(sameTile(tiles[i], expected[i])) << "frame " << frame << " tile " << i;
    }
  }
}

}  // namespace
}  // namespace metawall::pixels

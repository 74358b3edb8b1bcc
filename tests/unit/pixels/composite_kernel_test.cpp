#include "metawall/pixels/composite.h"

#include <gtest/gtest.h>

#include <ostream>
#include <random>

#include "test_fragments.h"

namespace metawall::pixels {

// Names the kernel in gtest's messages.
void PrintTo(Kernel kernel, std::ostream* os) {
  *os << kernelName(kernel);
}

namespace {

using testing::addClip;
using testing::addRun;
using testing::randomFragment;
using testing::randomTile;
using testing::referenceComposite;
using testing::sameTile;

// Every kernel is run against the scalar reference (and the scalar reference against the
// per-pixel definition); each test leaves the process on kAuto.
class CompositeKernel : public ::testing::TestWithParam<Kernel> {
 protected:
  void SetUp() override {
    if (!kernelSupported(GetParam())) GTEST_SKIP() << kernelName(GetParam()) << " unsupported";
  }
  void TearDown() override { setKernel(Kernel::kAuto); }
};

TEST_P(CompositeKernel, MatchesScalarReferenceOnRandomFragments) {
  std::mt19937 rng(1234);
  // Tile widths that are not multiples of 8 (and one that is), on a wall with bezels: the tile
  // under test is either the top-left one (origins may be negative: the wall's edge) or the
  // centre one (viewports cross its edges on every side).
  const int widths[] = {13, 29, 37, 64};
  int composited = 0;
  for (int s = 1; s <= 5; ++s) {
    for (int w : widths) {
      const int h = 11;
      for (int trial = 0; trial < 24; ++trial) {
        const bool corner = trial % 2 == 0;
        const wall::Rect tile_rect =
            corner ? wall::Rect{0, 0, w, h} : wall::Rect{w + 3, h + 2, w, h};
        // Any origin whose footprint (s·w × s·h) overlaps the tile or just misses it.
        const int span_x = s * w + w, span_y = s * h + h;
        const ViewportPlacement placement{
            tile_rect.x - s * w + static_cast<int>(rng() % static_cast<unsigned>(span_x + 2)),
            tile_rect.y - s * h + static_cast<int>(rng() % static_cast<unsigned>(span_y + 2)), s};
        // Half the fragments cover the whole viewport (runs outside the tile get clipped),
        // half only what fragmentRectFor gives.
        wall::Rect rect = fragmentRectFor(placement, w, h, tile_rect);
        if (trial % 4 < 2 || rect.empty()) rect = {0, 0, w, h};
        v1::Fragment f = randomFragment(rng, placement, rect);
        // Every fifth: up to three clips (several viewers' winners), overlapping at times.
        if (trial % 5 == 4) {
          for (unsigned c = 0, n = 1 + rng() % 3; c < n; ++c) {
            addClip(f, tile_rect.x - 2 + static_cast<int>(rng() % static_cast<unsigned>(w + 4)),
                    tile_rect.y - 2 + static_cast<int>(rng() % static_cast<unsigned>(h + 4)),
                    static_cast<int>(rng() % static_cast<unsigned>(w)),
                    static_cast<int>(rng() % static_cast<unsigned>(h)));
          }
        }
        const core::Status valid = validateFragment(f, {w, h});
        ASSERT_TRUE(valid.ok()) << valid.error().message();

        const TileBuffer before = randomTile(rng, w, h);
        int row_begin = 0, row_end = h;
        if (trial % 3 == 2) {  // a band of rows, as one compositor thread would get
          row_begin = static_cast<int>(rng() % static_cast<unsigned>(h));
          row_end = row_begin + static_cast<int>(rng() % static_cast<unsigned>(h - row_begin + 1));
        }
        TileBuffer reference = before;
        referenceComposite(f, tile_rect, reference, row_begin, row_end);
        TileBuffer scalar = before;
        ASSERT_TRUE(setKernel(Kernel::kScalar));
        compositeFragment(f, tile_rect, scalar, row_begin, row_end);
        TileBuffer actual = before;
        ASSERT_TRUE(setKernel(GetParam()));
        compositeFragment(f, tile_rect, actual, row_begin, row_end);

        ASSERT_TRUE(sameTile(scalar, reference))
            << "scalar vs definition, s=" << s << " w=" << w << " trial " << trial;
        ASSERT_TRUE(sameTile(actual, scalar))
            << kernelName(GetParam()) << " vs scalar, s=" << s << " w=" << w << " trial " << trial;
        composited += !sameTile(before, actual);
      }
    }
  }
  EXPECT_GT(composited, 100) << "most trials should change the tile";
}

TEST_P(CompositeKernel, LongRunsCoverEveryTailLength) {
  // Run lengths 1..40 at s = 1 and 2 exercise every remainder of the 4- and 8-pixel loops.
  std::mt19937 rng(99);
  for (int s = 1; s <= 2; ++s) {
    for (int n = 1; n <= 40; ++n) {
      v1::Fragment f;
      f.set_scale(static_cast<uint32_t>(s));
      f.set_width(64);
      f.set_height(1);
      std::vector<uint32_t> rgba, depth;
      for (int i = 0; i < n; ++i) {
        rgba.push_back(static_cast<uint32_t>(rng()));
        depth.push_back(testing::randomDepth(rng));
      }
      addRun(f, 0, 3, rgba, depth);
      const wall::Rect tile_rect{0, 0, 2 * 64 + 8, 2};
      const TileBuffer before = randomTile(rng, tile_rect.width, tile_rect.height);
      TileBuffer expected = before, actual = before;
      referenceComposite(f, tile_rect, expected, 0, 2);
      ASSERT_TRUE(setKernel(GetParam()));
      compositeFragment(f, tile_rect, actual);
      ASSERT_TRUE(sameTile(actual, expected)) << "s=" << s << " n=" << n;
    }
  }
}

TEST_P(CompositeKernel, NearerPixelReplacesAndTiesKeepTheEarlierPixel) {
  ASSERT_TRUE(setKernel(GetParam()));
  TileBuffer tile(16, 1);
  tile.clear(packRgba(0, 0, 0));
  for (int x = 0; x < 16; ++x) tile.depthRow(0)[x] = 500;
  v1::Fragment f;
  f.set_scale(1);
  f.set_width(16);
  f.set_height(1);
  std::vector<uint32_t> rgba(16, packRgba(255, 0, 0)), depth(16);
  for (int x = 0; x < 16; ++x)
    depth[static_cast<size_t>(x)] = x % 3 == 0 ? 499 : (x % 3 == 1 ? 500 : 501);
  addRun(f, 0, 0, rgba, depth);
  compositeFragment(f, {0, 0, 16, 1}, tile);
  for (int x = 0; x < 16; ++x) {
    if (x % 3 == 0) {
      EXPECT_EQ(tile.rgbaAt(x, 0), packRgba(255, 0, 0)) << x;
      EXPECT_EQ(tile.depthAt(x, 0), 499u) << x;
    } else {
      EXPECT_EQ(tile.rgbaAt(x, 0), packRgba(0, 0, 0)) << x << ": equal or farther keeps the tile";
      EXPECT_EQ(tile.depthAt(x, 0), 500u) << x;
    }
  }
}

TEST_P(CompositeKernel, ReplicatesEachPixelSByS) {
  ASSERT_TRUE(setKernel(GetParam()));
  // One pixel at s = 3 from origin (-1, 2) covers wall [−1, 2) × [2, 5): in the tile [0, 2) × [2,
  // 5).
  v1::Fragment f;
  f.set_scale(3);
  f.set_viewport_x(-1);
  f.set_viewport_y(2);
  f.set_width(1);
  f.set_height(1);
  addRun(f, 0, 0, {7}, {3});
  TileBuffer tile(6, 6);
  tile.clear(0);
  compositeFragment(f, {0, 0, 6, 6}, tile);
  for (int y = 0; y < 6; ++y) {
    for (int x = 0; x < 6; ++x) {
      const bool inside = x < 2 && y >= 2 && y < 5;
      EXPECT_EQ(tile.rgbaAt(x, y), inside ? 7u : 0u) << x << "," << y;
      EXPECT_EQ(tile.depthAt(x, y), inside ? 3u : kFarDepth) << x << "," << y;
    }
  }
}

TEST_P(CompositeKernel, LeavesRowsOutsideTheRangeUntouched) {
  ASSERT_TRUE(setKernel(GetParam()));
  v1::Fragment f;
  f.set_scale(2);
  f.set_width(4);
  f.set_height(4);
  for (uint32_t y = 0; y < 4; ++y) addRun(f, y, 0, {1, 2, 3, 4}, {5, 5, 5, 5});
  TileBuffer tile(8, 8);
  tile.clear(0);
  compositeFragment(f, {0, 0, 8, 8}, tile, 3, 6);
  for (int y = 0; y < 8; ++y) {
    EXPECT_EQ(tile.depthAt(0, y), (y >= 3 && y < 6) ? 5u : kFarDepth) << "row " << y;
  }
}

// A coarse pixel straddling a winner's interior is cut at its edge: inside, the tile keeps what
// it had; outside, the pixel lands as usual.
TEST_P(CompositeKernel, ClipsCutAStraddlingPixelAtTheirEdge) {
  ASSERT_TRUE(setKernel(GetParam()));
  v1::Fragment f;
  f.set_scale(3);
  f.set_viewport_x(0);
  f.set_viewport_y(0);
  f.set_width(4);
  f.set_height(1);
  addRun(f, 0, 0, {0xA, 0xB, 0xC, 0xD}, {5, 5, 5, 5});
  addClip(f, 4, 1, 5, 2);  // columns 4..8, rows 1..2
  ASSERT_TRUE(validateFragment(f, {4, 1}).ok());
  TileBuffer tile(12, 3);
  for (auto& c : tile.rgba()) c = 0;
  for (auto& d : tile.depth()) d = kFarDepth;
  compositeFragment(f, wall::Rect{0, 0, 12, 3}, tile);
  for (int y = 0; y < 3; ++y) {
    for (int x = 0; x < 12; ++x) {
      const bool inside = x >= 4 && x < 9 && y >= 1 && y < 3;
      EXPECT_EQ(tile.rgbaAt(x, y), inside ? 0u : 0xAu + static_cast<uint32_t>(x / 3))
          << x << "," << y;
    }
  }
}

TEST_P(CompositeKernel, FragmentWithoutRunsChangesNothing) {
  ASSERT_TRUE(setKernel(GetParam()));
  v1::Fragment f;
  f.set_scale(1);
  f.set_empty(true);
  TileBuffer tile(8, 2);
  tile.clear(9);
  compositeFragment(f, {0, 0, 8, 2}, tile);
  for (uint32_t c : tile.rgba()) EXPECT_EQ(c, 9u);
}

std::string kernelTestName(const ::testing::TestParamInfo<Kernel>& param) {
  switch (param.param) {
    case Kernel::kScalar:
      return "Scalar";
    case Kernel::kSse41:
      return "Sse41";
    case Kernel::kAvx2:
      return "Avx2";
    case Kernel::kAuto:
      break;
  }
  return "Auto";
}

INSTANTIATE_TEST_SUITE_P(AllKernels, CompositeKernel,
                         ::testing::Values(Kernel::kScalar, Kernel::kSse41, Kernel::kAvx2,
                                           Kernel::kAuto),
                         kernelTestName);

TEST(CompositeKernelChoice, AutoPicksTheBestSupportedKernel) {
  ASSERT_TRUE(setKernel(Kernel::kAuto));
  const Kernel k = activeKernel();
  EXPECT_NE(k, Kernel::kAuto);
  if (kernelSupported(Kernel::kAvx2)) {
    EXPECT_EQ(k, Kernel::kAvx2);
  }
  EXPECT_TRUE(setKernel(Kernel::kScalar));
  EXPECT_EQ(activeKernel(), Kernel::kScalar);
  setKernel(Kernel::kAuto);
}

}  // namespace
}  // namespace metawall::pixels

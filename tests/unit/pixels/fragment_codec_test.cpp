#include "metawall/pixels/fragment_codec.h"

#include <gtest/gtest.h>

#include <random>

#include "test_fragments.h"

namespace metawall::pixels {
namespace {

using testing::u32At;

// The renderer pixels whose footprint meets the tile, by testing every pixel.
wall::Rect bruteForceRect(const ViewportPlacement& p, int w, int h, const wall::Rect& tile) {
  int x0 = w, y0 = h, x1 = 0, y1 = 0;
  for (int j = 0; j < h; ++j) {
    for (int i = 0; i < w; ++i) {
      const wall::Rect footprint{p.x + p.scale * i, p.y + p.scale * j, p.scale, p.scale};
      if (wall::intersect(footprint, tile).empty()) continue;
      x0 = std::min(x0, i);
      y0 = std::min(y0, j);
      x1 = std::max(x1, i + 1);
      y1 = std::max(y1, j + 1);
    }
  }
  if (x1 <= x0) return {};
  return {x0, y0, x1 - x0, y1 - y0};
}

TEST(FragmentRect, MatchesEveryPixelsFootprint) {
  std::mt19937 rng(7);
  const wall::Rect tile{20, 12, 16, 9};
  for (int trial = 0; trial < 2000; ++trial) {
    const int s = 1 + static_cast<int>(rng() % 5);
    const int w = 1 + static_cast<int>(rng() % 16), h = 1 + static_cast<int>(rng() % 9);
    const ViewportPlacement p{static_cast<int>(rng() % 80) - 40, static_cast<int>(rng() % 50) - 25,
                              s};
    ASSERT_EQ(fragmentRectFor(p, w, h, tile), bruteForceRect(p, w, h, tile))
        << "origin (" << p.x << ", " << p.y << ") s=" << s << " " << w << "x" << h;
  }
}

TEST(FragmentRect, ViewportInsideTileGivesWholeViewport) {
  EXPECT_EQ(fragmentRectFor({110, 50, 1}, 40, 30, {100, 40, 64, 48}), (wall::Rect{0, 0, 40, 30}));
}

TEST(FragmentRect, PartlyCoveredPixelCounts) {
  // s = 3 from x = -2: pixel 0 covers wall columns [-2, 1), so it reaches the tile at 0.
  EXPECT_EQ(fragmentRectFor({-2, 0, 3}, 10, 1, {0, 0, 1, 1}), (wall::Rect{0, 0, 1, 1}));
  // Pixel 1 covers [1, 4): a tile starting at 3 sees pixels 1.. only.
  EXPECT_EQ(fragmentRectFor({-2, 0, 3}, 10, 1, {3, 0, 4, 1}), (wall::Rect{1, 0, 2, 1}));
}

TEST(FragmentRect, EmptyWhenViewportMissesTile) {
  EXPECT_TRUE(fragmentRectFor({0, 0, 2}, 8, 8, {16, 0, 8, 8}).empty());  // touches the edge only
  EXPECT_TRUE(fragmentRectFor({0, 0, 1}, 8, 8, {0, 0, 0, 8}).empty());   // empty tile
}

// A 6 × 4 image at s = 1 whose pixel (x, y) has colour x + 10·y and depth 100 + x, all drawn.
ViewportImage fullImage() {
  ViewportImage image(6, 4);
  for (int y = 0; y < 4; ++y) {
    for (int x = 0; x < 6; ++x) image.set(x, y, static_cast<uint32_t>(x + 10 * y), 100u + x);
  }
  return image;
}

TEST(FragmentEncoder, SendsOnlyRowsAndColumnsOnTheTiles) {
  const ViewportImage image = fullImage();
  const wall::Rect tiles[] = {{2, 1, 3, 2}};
  FragmentEncoder encoder;
  v1::Fragment f;
  EXPECT_EQ(encoder.encode(image, {0, 0, 1}, tiles, f), 6u);
  EXPECT_EQ(f.scale(), 1u);
  EXPECT_EQ(f.x(), 2u);
  EXPECT_EQ(f.y(), 1u);
  EXPECT_EQ(f.width(), 3u);
  EXPECT_EQ(f.height(), 2u);
  EXPECT_FALSE(f.empty());
  ASSERT_EQ(f.runs_size(), 2);
  EXPECT_EQ(f.runs(0).y(), 1u);
  EXPECT_EQ(f.runs(0).x(), 2u);
  ASSERT_EQ(f.runs(0).rgba().size(), 12u);
  EXPECT_EQ(u32At(f.runs(0).rgba(), 0), 12u);
  EXPECT_EQ(u32At(f.runs(0).depth(), 2), 104u);
  EXPECT_TRUE(validateFragment(f, {6, 4}).ok());
}

TEST(FragmentEncoder, SkipsVacantPixels) {
  ViewportImage image = fullImage();
  image.set(1, 0, 0, kFarDepth);  // never drawn
  image.set(3, 0, 7, kFarDepth);  // stencilled out: colour left, depth cleared
  image.set(4, 0, 7, kFarDepth);
  const wall::Rect tiles[] = {{0, 0, 6, 1}};
  FragmentEncoder encoder;
  v1::Fragment f;
  EXPECT_EQ(encoder.encode(image, {0, 0, 1}, tiles, f), 3u);
  ASSERT_EQ(f.runs_size(), 3);
  EXPECT_EQ(f.runs(0).x(), 0u);
  EXPECT_EQ(f.runs(0).rgba().size(), 4u);
  EXPECT_EQ(f.runs(1).x(), 2u);
  EXPECT_EQ(f.runs(1).rgba().size(), 4u);
  EXPECT_EQ(f.runs(2).x(), 5u);
}

TEST(FragmentEncoder, SkipsColumnsBetweenTheCompositorsTiles) {
  const ViewportImage image = fullImage();
  // Two tiles with a 2-column gap (a bezel, or a tile another compositor owns).
  const wall::Rect tiles[] = {{4, 0, 2, 4}, {0, 0, 2, 4}};
  FragmentEncoder encoder;
  v1::Fragment f;
  EXPECT_EQ(encoder.encode(image, {0, 0, 1}, tiles, f), 16u);
  EXPECT_EQ(f.x(), 0u);
  EXPECT_EQ(f.width(), 6u);
  ASSERT_EQ(f.runs_size(), 8);
  EXPECT_EQ(f.runs(0).x(), 0u);
  EXPECT_EQ(f.runs(1).x(), 4u);
  EXPECT_EQ(f.runs(1).y(), 0u);
  EXPECT_EQ(f.runs(2).y(), 1u);
  EXPECT_TRUE(validateFragment(f, {6, 4}).ok());
}

TEST(FragmentEncoder, MergesOverlappingTileSpans) {
  const ViewportImage image = fullImage();
  // At s = 2 both tiles reach renderer column 2; one run per row, not two.
  const wall::Rect tiles[] = {{0, 0, 5, 8}, {5, 0, 7, 8}};
  FragmentEncoder encoder;
  v1::Fragment f;
  EXPECT_EQ(encoder.encode(image, {0, 0, 2}, tiles, f), 24u);
  ASSERT_EQ(f.runs_size(), 4);
  EXPECT_EQ(f.runs(0).rgba().size(), 24u);
  EXPECT_TRUE(validateFragment(f, {6, 4}).ok());
}

TEST(FragmentEncoder, MarksEmptyWhenNothingLandsOnTheTiles) {
  const ViewportImage image = fullImage();
  const wall::Rect far_away[] = {{100, 100, 10, 10}};
  FragmentEncoder encoder;
  v1::Fragment f;
  EXPECT_EQ(encoder.encode(image, {0, 0, 1}, far_away, f), 0u);
  EXPECT_TRUE(f.empty());
  EXPECT_EQ(f.width(), 0u);
  EXPECT_TRUE(validateFragment(f, {6, 4}).ok());

  const ViewportImage vacant(6, 4);
  const wall::Rect tiles[] = {{0, 0, 6, 4}};
  EXPECT_EQ(encoder.encode(vacant, {0, 0, 1}, tiles, f), 0u);
  EXPECT_TRUE(f.empty());
  EXPECT_EQ(f.runs_size(), 0);
  EXPECT_EQ(f.width(), 6u);
}

TEST(FragmentEncoder, AnAllVacantImageNeedsNoScanAndGivesWhatTheScanGives) {
  const ViewportImage vacant(6, 4);
  const wall::Rect tiles[] = {{0, 0, 4, 4}, {4, 0, 4, 4}};
  FragmentEncoder encoder;
  v1::Fragment scanned, skipped;
  EXPECT_EQ(encoder.encode(vacant, {1, 0, 1}, tiles, scanned), 0u);
  EXPECT_EQ(encoder.encode(vacant, {1, 0, 1}, tiles, skipped, /*all_vacant=*/true), 0u);
  EXPECT_EQ(skipped.SerializeAsString(), scanned.SerializeAsString());
  EXPECT_TRUE(skipped.empty());
}

// The encoder scans the image's drawn box only: an image drawn in one corner gives the same
// fragment as when every pixel is scanned (the box made the whole image).
TEST(FragmentEncoder, ScansTheDrawnBoxOnlyAndGivesWhatTheWholeScanGives) {
  ViewportImage corner(6, 4);
  corner.set(4, 2, 7, 50);
  corner.set(5, 3, 8, 60);
  ASSERT_EQ(corner.drawnBox(), (PixelBox{4, 2, 6, 4}));
  ViewportImage whole = corner;
  whole.depth();  // the box becomes the whole image
  ASSERT_EQ(whole.drawnBox(), (PixelBox{0, 0, 6, 4}));
  const wall::Rect tiles[] = {{0, 0, 5, 4}, {5, 0, 4, 4}};
  FragmentEncoder encoder;
  v1::Fragment boxed, scanned;
  EXPECT_EQ(encoder.encode(corner, {0, 0, 1}, tiles, boxed), 2u);
  EXPECT_EQ(encoder.encode(whole, {0, 0, 1}, tiles, scanned), 2u);
  EXPECT_EQ(boxed.SerializeAsString(), scanned.SerializeAsString());
  // An empty box: nothing drawn, an empty fragment with the compositor's rectangle.
  const ViewportImage vacant(6, 4);
  v1::Fragment none;
  EXPECT_EQ(encoder.encode(vacant, {0, 0, 1}, tiles, none), 0u);
  EXPECT_TRUE(none.empty());
  EXPECT_EQ(none.width(), 6u);
}

TEST(FragmentEncoder, ReusesRunsAcrossFrames) {
  const ViewportImage image = fullImage();
  const wall::Rect tiles[] = {{0, 0, 6, 4}};
  FragmentEncoder encoder;
  v1::Fragment f;
  encoder.encode(image, {0, 0, 1}, tiles, f);
  const v1::Run* run = &f.runs(0);
  const char* bytes = f.runs(0).rgba().data();
  f.set_frame(1);
  encoder.encode(image, {0, 0, 1}, tiles, f);
  EXPECT_EQ(&f.runs(0), run);
  EXPECT_EQ(f.runs(0).rgba().data(), bytes);
  EXPECT_EQ(f.frame(), 0u) << "encode() starts from a cleared message";
}

TEST(FragmentEncoder, NegativeOriginAndScaleRoundTripThroughValidation) {
  ViewportImage image(7, 5);
  std::mt19937 rng(3);
  for (int y = 0; y < 5; ++y) {
    for (int x = 0; x < 7; ++x) {
      if (rng() % 3) image.set(x, y, static_cast<uint32_t>(rng()), rng() % kFarDepth);
    }
  }
  const wall::Rect tiles[] = {{0, 0, 6, 5}, {8, 0, 6, 5}};
  FragmentEncoder encoder;
  v1::Fragment f;
  encoder.encode(image, {-5, -4, 3}, tiles, f);
  EXPECT_EQ(f.viewport_x(), -5);
  EXPECT_EQ(f.viewport_y(), -4);
  const core::Status status = validateFragment(f, {7, 5});
  EXPECT_TRUE(status.ok()) << status.error().message();
}

}  // namespace
}  // namespace metawall::pixels

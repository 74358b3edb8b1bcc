#include "metawall/pixels/image_compare.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <vector>

namespace metawall::pixels {
namespace {

// A w x h RGBA image whose pixel (x, y) is a smooth gradient with some texture.
std::vector<uint8_t> pattern(int w, int h) {
  std::vector<uint8_t> px(4 * static_cast<size_t>(w) * h);
  for (int y = 0; y < h; ++y) {
    for (int x = 0; x < w; ++x) {
      uint8_t* p = &px[4 * (static_cast<size_t>(y) * w + x)];
      p[0] = static_cast<uint8_t>((x * 7 + y * 3) % 256);
      p[1] = static_cast<uint8_t>((x * y) % 256);
      p[2] = static_cast<uint8_t>(((x / 4 + y / 4) % 2) * 200);
      p[3] = 255;
    }
  }
  return px;
}

RgbaView view(int w, int h, const std::vector<uint8_t>& px) {
  return {w, h, px};
}

TEST(CompareImages, EqualImagesHaveInfinitePsnrAndSsimOne) {
  const auto a = pattern(40, 30);
  auto c = compareImages(view(40, 30, a), view(40, 30, a), {{0, 0, 40, 30}, {}});
  ASSERT_TRUE(c) << c.error().message();
  EXPECT_EQ(c->pixels, 1200u);
  EXPECT_EQ(c->differing, 0u);
  EXPECT_EQ(c->max_channel_difference, 0);
  EXPECT_TRUE(std::isinf(c->psnr_db));
  EXPECT_DOUBLE_EQ(c->ssim, 1.0);
  // Windows at x = 0, 4, ..., 32 (9) and y = 0, 4, ..., 20 (6).
  EXPECT_EQ(c->ssim_windows, 54u);
}

TEST(CompareImages, PsnrFollowsTheMeanSquaredError) {
  const auto a = pattern(16, 16);
  auto b = a;
  // One channel of one pixel off by 30: mse = 900 / (3 * 256).
  uint8_t& v = b[4 * (5 * 16 + 5)];
  v = static_cast<uint8_t>(v >= 128 ? v - 30 : v + 30);
  auto c = compareImages(view(16, 16, a), view(16, 16, b), {{0, 0, 16, 16}, {}});
  ASSERT_TRUE(c);
  EXPECT_EQ(c->differing, 1u);
  EXPECT_EQ(c->max_channel_difference, 30);
  EXPECT_NEAR(c->mse, 900.0 / 768.0, 1e-12);
  EXPECT_NEAR(c->psnr_db, 10 * std::log10(255.0 * 255.0 / (900.0 / 768.0)), 1e-9);
  EXPECT_LT(c->ssim, 1.0);
  EXPECT_GT(c->ssim, 0.9);
}

TEST(CompareImages, IgnoresAlphaAndPixelsOutsideTheRegion) {
  const auto a = pattern(20, 20);
  auto b = a;
  for (size_t i = 3; i < b.size(); i += 4) b[i] = 0;     // alpha everywhere
  b[4 * (0 * 20 + 0)] = static_cast<uint8_t>(b[0] + 1);  // (0, 0): outside
  b[4 * (10 * 20 + 10) + 1] ^= 0xff;                     // (10, 10): in the hole
  auto c = compareImages(view(20, 20, a), view(20, 20, b), {{2, 2, 16, 16}, {8, 8, 4, 4}});
  ASSERT_TRUE(c);
  EXPECT_EQ(c->pixels, 16u * 16u - 16u);
  EXPECT_EQ(c->differing, 0u);
  EXPECT_TRUE(std::isinf(c->psnr_db));
  EXPECT_DOUBLE_EQ(c->ssim, 1.0);
}

TEST(CompareImages, SsimWindowsSkipTheHole) {
  const auto a = pattern(32, 32);
  // A ring of 8 pixels around a 16 x 16 hole: windows at 0, 4, ..., 24 in each direction (7 x 7)
  // less those touching [8, 24): x or y in {4, 8, 12, 16, 20} for both -> 5 x 5 removed.
  auto c = compareImages(view(32, 32, a), view(32, 32, a), {{0, 0, 32, 32}, {8, 8, 16, 16}});
  ASSERT_TRUE(c);
  EXPECT_EQ(c->ssim_windows, 49u - 25u);
  EXPECT_EQ(c->pixels, 1024u - 256u);
}

TEST(CompareImages, SsimDropsForNoiseAndForInvertedStructure) {
  const auto a = pattern(64, 64);
  auto noisy = a, inverted = a;
  for (size_t i = 0; i < a.size(); ++i) {
    if (i % 4 == 3) continue;
    noisy[i] = static_cast<uint8_t>(
        std::clamp(int{a[i]} + static_cast<int>((i * 2654435761u) % 41) - 20, 0, 255));
    inverted[i] = static_cast<uint8_t>(255 - a[i]);
  }
  const CompareRegion all{{0, 0, 64, 64}, {}};
  auto n = compareImages(view(64, 64, a), view(64, 64, noisy), all);
  auto v = compareImages(view(64, 64, a), view(64, 64, inverted), all);
  ASSERT_TRUE(n && v);
  EXPECT_LT(n->ssim, 0.999);
  EXPECT_GT(n->ssim, v->ssim);
  EXPECT_LT(v->ssim, 0.2);
  EXPECT_GT(n->psnr_db, v->psnr_db);
}

TEST(CompareImages, ClipsTheRegionToTheImage) {
  const auto a = pattern(10, 10);
  auto c = compareImages(view(10, 10, a), view(10, 10, a), {{-5, -5, 100, 100}, {}});
  ASSERT_TRUE(c);
  EXPECT_EQ(c->pixels, 100u);
}

TEST(CompareImages, ThinRegionWithoutWindowsReportsEquality) {
  const auto a = pattern(10, 10);
  auto b = a;
  auto same = compareImages(view(10, 10, a), view(10, 10, b), {{0, 0, 10, 3}, {}});
  ASSERT_TRUE(same);
  EXPECT_EQ(same->ssim_windows, 0u);
  EXPECT_DOUBLE_EQ(same->ssim, 1.0);
  b[4 * 11] = static_cast<uint8_t>(b[4 * 11] + 1);
  auto diff = compareImages(view(10, 10, a), view(10, 10, b), {{0, 0, 10, 3}, {}});
  ASSERT_TRUE(diff);
  EXPECT_DOUBLE_EQ(diff->ssim, 0.0);
}

TEST(CompareImages, RejectsDifferentSizesAndShortBuffers) {
  const auto a = pattern(10, 10);
  const auto b = pattern(10, 9);
  auto sizes = compareImages(view(10, 10, a), view(10, 9, b), {{0, 0, 10, 10}, {}});
  ASSERT_FALSE(sizes);
  EXPECT_NE(sizes.error().message().find("10x10"), std::string::npos);
  EXPECT_NE(sizes.error().message().find("10x9"), std::string::npos);
  auto short_buffer = compareImages(view(10, 10, a), RgbaView{10, 10, b}, {{0, 0, 10, 10}, {}});
  ASSERT_FALSE(short_buffer);
  EXPECT_NE(short_buffer.error().message().find("400 bytes"), std::string::npos);
}

}  // namespace
}  // namespace metawall::pixels

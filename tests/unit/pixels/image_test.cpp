#include "metawall/pixels/image.h"

#include <gtest/gtest.h>

#include <cstring>

namespace metawall::pixels {
namespace {

TEST(PixelImage, PackRgbaPutsBytesInRgbaOrder) {
  const uint32_t c = packRgba(1, 2, 3, 4);
  unsigned char bytes[4];
  std::memcpy(bytes, &c, 4);
  EXPECT_EQ(bytes[0], 1);
  EXPECT_EQ(bytes[1], 2);
  EXPECT_EQ(bytes[2], 3);
  EXPECT_EQ(bytes[3], 4);
}

TEST(TileBuffer, ClearSetsBackgroundAndFarDepth) {
  TileBuffer tile(5, 3);
  for (auto& d : tile.depth()) d = 7;
  tile.clear(packRgba(10, 20, 30));
  for (int y = 0; y < 3; ++y) {
    for (int x = 0; x < 5; ++x) {
      EXPECT_EQ(tile.rgbaAt(x, y), packRgba(10, 20, 30));
      EXPECT_EQ(tile.depthAt(x, y), kFarDepth);
    }
  }
  EXPECT_EQ(tile.rgbaBytes().size(), 5u * 3u * 4u);
}

TEST(TileBuffer, ClearRowsTouchesOnlyThoseRows) {
  TileBuffer tile(4, 4);
  tile.clear(1);
  tile.clearRows(1, 3, 2);
  for (int y = 0; y < 4; ++y) {
    EXPECT_EQ(tile.rgbaAt(3, y), (y == 1 || y == 2) ? 2u : 1u) << "row " << y;
  }
}

TEST(TileBuffer, ShrinkingKeepsTheAllocation) {
  TileBuffer tile(64, 64);
  const uint32_t* before = tile.rgba().data();
  tile.resize(32, 16);
  tile.resize(64, 64);
  EXPECT_EQ(tile.rgba().data(), before);
  EXPECT_EQ(tile.rgba().size(), 64u * 64u);
}

TEST(ViewportImage, StartsVacantEverywhere) {
  ViewportImage image(3, 2);
  for (int y = 0; y < 2; ++y) {
    for (int x = 0; x < 3; ++x) EXPECT_TRUE(image.vacant(x, y));
  }
}

TEST(ViewportImage, PixelIsVacantByFarDepth) {
  ViewportImage image(4, 1);
  image.set(0, 0, 1, 10);
  image.set(1, 0, 1, kFarDepth);
  image.set(2, 0, 1, 0);
  image.set(3, 0, 1, kFarDepth - 1);
  EXPECT_FALSE(image.vacant(0, 0));
  EXPECT_TRUE(image.vacant(1, 0));
  EXPECT_FALSE(image.vacant(2, 0));
  EXPECT_FALSE(image.vacant(3, 0));
  image.clear();
  EXPECT_TRUE(image.vacant(0, 0));
}

}  // namespace
}  // namespace metawall::pixels

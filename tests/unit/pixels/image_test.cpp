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

TEST(ViewportImage, KeepsABoxOutsideWhichEveryPixelIsVacant) {
  ViewportImage image(8, 6);
  EXPECT_TRUE(image.drawnBox().empty());
  image.set(2, 1, 5, 10);
  image.set(4, 3, 5, 10);
  EXPECT_EQ(image.drawnBox(), (PixelBox{2, 1, 5, 4}));
  // drawInto grows it by the box given (clipped to the image).
  ViewportImage::Arrays a = image.drawInto({6, 4, 12, 9});
  a.rgba[5 * 8 + 7] = 9;
  a.depth[5 * 8 + 7] = 20;
  EXPECT_EQ(image.drawnBox(), (PixelBox{2, 1, 8, 6}));
  EXPECT_FALSE(image.vacant(7, 5));
  // clear() empties the box and leaves every pixel vacant.
  image.clear();
  EXPECT_TRUE(image.drawnBox().empty());
  for (int y = 0; y < 6; ++y)
    for (int x = 0; x < 8; ++x) EXPECT_TRUE(image.vacant(x, y)) << x << ", " << y;
  // The mutable arrays may write anywhere: the box is the whole image, and clear() clears it.
  image.depth()[0] = 3;
  EXPECT_EQ(image.drawnBox(), (PixelBox{0, 0, 8, 6}));
  image.clear();
  EXPECT_TRUE(image.vacant(0, 0));
  // The same size keeps the contents and the box; another size leaves them unspecified (the
  // box the whole image, so that clear() clears everything).
  image.set(1, 1, 1, 1);
  image.resize(8, 6);
  EXPECT_FALSE(image.vacant(1, 1));
  image.resize(4, 4);
  EXPECT_EQ(image.drawnBox(), (PixelBox{0, 0, 4, 4}));
  image.clear();
  for (int y = 0; y < 4; ++y)
    for (int x = 0; x < 4; ++x) EXPECT_TRUE(image.vacant(x, y));
}

}  // namespace
}  // namespace metawall::pixels

// Tests of image stacks (image_stack.h): greyscale PNG slices written by the test, named so that
// only natural order is slice order, read back; and the refusals.
#include "metawall/mesh/image_stack.h"

#include <filesystem>
#include <string>
#include <vector>

#include <fmt/format.h>
#include <gtest/gtest.h>

#include "temp_dir.h"

namespace metawall::mesh {
namespace {

namespace fs = std::filesystem;
using metawall::testing::TempDir;
using metawall::testing::writeFile;

constexpr glm::ivec3 kDims{20, 16, 12};
constexpr glm::ivec3 kCentre{10, 7, 6};

// A sphere of 2000 (8-bit: 200) in a background of 10 * z, as PNGs slice_0.png ... slice_11.png
// (or TIFFs slice_0.tif ...).
void writeStack(const fs::path& dir, bool sixteen_bit = true, bool tiff = false) {
  for (int z = 0; z < kDims.z; ++z) {
    std::vector<uint16_t> s(static_cast<size_t>(kDims.x * kDims.y));
    for (int y = 0; y < kDims.y; ++y) {
      for (int x = 0; x < kDims.x; ++x) {
        const glm::ivec3 d = glm::ivec3(x, y, z) - kCentre;
        const bool inside = d.x * d.x + d.y * d.y + d.z * d.z <= 16;
        s[static_cast<size_t>(x + kDims.x * y)] =
            static_cast<uint16_t>(inside ? (sixteen_bit ? 2000 : 200) : 10 * z);
      }
    }
    if (tiff) {
      ASSERT_TRUE(
          writeGreyTiff((dir / fmt::format("slice_{}.tif", z)).string(), kDims.x, kDims.y, s));
    } else {
      ASSERT_TRUE(writeGreyPng((dir / fmt::format("slice_{}.png", z)).string(), kDims.x, kDims.y, s,
                               sixteen_bit));
    }
  }
}

TEST(ImageStack, NaturalOrder) {
  EXPECT_TRUE(naturalLess("slice_2.png", "slice_10.png"));
  EXPECT_FALSE(naturalLess("slice_10.png", "slice_2.png"));
  EXPECT_TRUE(naturalLess("slice_002.png", "slice_10.png"));
  EXPECT_TRUE(naturalLess("a9b", "a10a"));
  EXPECT_TRUE(naturalLess("img", "img1"));
  EXPECT_FALSE(naturalLess("x1", "x1"));
  EXPECT_TRUE(naturalLess("s7.png", "s07.png"));
}

TEST(ImageStack, ReadsTheSphereInNaturalOrder) {
  for (bool sixteen : {true, false}) {
    TempDir dir;
    writeStack(dir.path(), sixteen);
    EXPECT_TRUE(isImageStackDir(dir.path().string()));
    auto v = readImageStack(dir.path().string(), {0.5f, 0.5f, 2.0f});
    ASSERT_TRUE(v) << v.error().message();
    EXPECT_EQ(v->dims(), kDims);
    EXPECT_EQ(v->spacing(), glm::vec3(0.5f, 0.5f, 2.0f));
    for (int z = 0; z < kDims.z; ++z) EXPECT_EQ(v->at(0, 0, z), 10.0f * static_cast<float>(z));
    EXPECT_EQ(v->at(kCentre.x, kCentre.y, kCentre.z), sixteen ? 2000.0f : 200.0f);
    EXPECT_EQ(v->at(kCentre.x + 4, kCentre.y, kCentre.z), sixteen ? 2000.0f : 200.0f);
    EXPECT_EQ(v->at(kCentre.x + 5, kCentre.y, kCentre.z), 10.0f * kCentre.z);
  }
}

TEST(ImageStack, ReadsTiffSlices) {
  TempDir dir;
  writeStack(dir.path(), true, true);
  EXPECT_TRUE(isImageStackDir(dir.path().string()));
  auto v = readImageStack(dir.path().string(), glm::vec3(1.0f));
  ASSERT_TRUE(v) << v.error().message();
  EXPECT_EQ(v->dims(), kDims);
  for (int z = 0; z < kDims.z; ++z) EXPECT_EQ(v->at(0, 0, z), 10.0f * static_cast<float>(z));
  EXPECT_EQ(v->at(kCentre.x, kCentre.y, kCentre.z), 2000.0f);
  // A TIFF cut short is refused with its name.
  const fs::path cut = dir.path() / "slice_3.tif";
  fs::resize_file(cut, fs::file_size(cut) / 2);
  auto bad = readImageStack(dir.path().string(), glm::vec3(1.0f));
  ASSERT_FALSE(bad);
  EXPECT_NE(bad.error().message().find(cut.string() + ": "), std::string::npos)
      << bad.error().message();
}

TEST(ImageStack, MixedSizesAreNamed) {
  TempDir dir;
  writeStack(dir.path());
  ASSERT_TRUE(writeGreyPng((dir.path() / "slice_12.png").string(), 8, 16,
                           std::vector<uint16_t>(8 * 16, 0), false));
  auto info = scanImageStack(dir.path().string(), glm::vec3(1.0f));
  ASSERT_FALSE(info);
  EXPECT_NE(
      info.error().message().find("mixed sizes: slice_0.png is 20 x 16 but slice_12.png is 8 x 16"),
      std::string::npos)
      << info.error().message();
}

TEST(ImageStack, StrayFileIsNamed) {
  TempDir dir;
  writeStack(dir.path());
  writeFile(dir.path() / "notes.txt", "stained with H&E\n");
  auto info = scanImageStack(dir.path().string(), glm::vec3(1.0f));
  ASSERT_FALSE(info);
  EXPECT_EQ(info.error().message(), (dir.path() / "notes.txt").string() +
                                        ": not a PNG or TIFF file; the slices of an image stack "
                                        "are greyscale PNGs or TIFFs");
}

TEST(ImageStack, BadSpacingAndSingleSliceAreRefused) {
  TempDir dir;
  writeStack(dir.path());
  EXPECT_FALSE(scanImageStack(dir.path().string(), {1.0f, 0.0f, 1.0f}));
  TempDir one;
  ASSERT_TRUE(
      writeGreyPng((one.path() / "a.png").string(), 4, 4, std::vector<uint16_t>(16, 1), false));
  auto single = scanImageStack(one.path().string(), glm::vec3(1.0f));
  ASSERT_FALSE(single);
  EXPECT_NE(single.error().message().find("a single slice (a.png)"), std::string::npos);
}

}  // namespace
}  // namespace metawall::mesh

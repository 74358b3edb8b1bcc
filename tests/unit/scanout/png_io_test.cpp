#include "metawall/scanout/png_io.h"

#include <gtest/gtest.h>

#include <fstream>

#include <fmt/format.h>

#include "test_support.h"

namespace metawall::scanout {
namespace {

using test::ScratchDir;

// width × height RGBA pixels, rows `stride` bytes apart, padding bytes 0xEE.
std::vector<uint8_t> patternBytes(int width, int height, size_t stride) {
  std::vector<uint8_t> bytes(stride * static_cast<size_t>(height), 0xEE);
  for (int y = 0; y < height; ++y) {
    for (int x = 0; x < width; ++x) {
      uint8_t* p = bytes.data() + static_cast<size_t>(y) * stride + static_cast<size_t>(x) * 4;
      p[0] = static_cast<uint8_t>(x * 13 + y);
      p[1] = static_cast<uint8_t>(y * 29);
      p[2] = static_cast<uint8_t>(x ^ y);
      p[3] = static_cast<uint8_t>(255 - x - y);
    }
  }
  return bytes;
}

void writeBytes(const std::filesystem::path& path, std::span<const char> bytes) {
  std::ofstream out(path, std::ios::binary | std::ios::trunc);
  out.write(bytes.data(), static_cast<std::streamsize>(bytes.size()));
}

std::vector<char> readBytes(const std::filesystem::path& path) {
  std::ifstream in(path, std::ios::binary);
  return {std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>()};
}

TEST(PngIo, RoundTripsRgbaOfOddSizesWithRowPadding) {
  ScratchDir dir;
  for (const auto& [w, h] :
       {std::pair{1, 1}, std::pair{7, 3}, std::pair{33, 17}, std::pair{2, 41}}) {
    const size_t stride = static_cast<size_t>(w) * 4 + 12;  // padding must not leak in
    const std::vector<uint8_t> bytes = patternBytes(w, h, stride);
    const auto path = dir / fmt::format("p{}x{}.png", w, h);
    ASSERT_TRUE(writePngAtomic(path, w, h, bytes, stride)) << w << "x" << h;
    auto image = readPng(path);
    ASSERT_TRUE(image) << image.error().message();
    ASSERT_EQ(image->width, w);
    ASSERT_EQ(image->height, h);
    for (int y = 0; y < h; ++y) {
      for (int x = 0; x < w; ++x) {
        for (int c = 0; c < 4; ++c) {
          ASSERT_EQ(image->rgba[(static_cast<size_t>(y) * w + x) * 4 + c],
                    bytes[static_cast<size_t>(y) * stride + static_cast<size_t>(x) * 4 + c])
              << w << "x" << h << " at " << x << "," << y << " channel " << c;
        }
      }
    }
  }
}

TEST(PngIo, DropAlphaWritesOpaqueRgb) {
  ScratchDir dir;
  const std::vector<uint8_t> bytes = patternBytes(5, 4, 20);
  ASSERT_TRUE(writePngAtomic(dir / "rgb.png", 5, 4, bytes, 20, {.drop_alpha = true}));
  auto image = readPng(dir / "rgb.png");
  ASSERT_TRUE(image) << image.error().message();
  for (int y = 0; y < 4; ++y) {
    for (int x = 0; x < 5; ++x) {
      const uint8_t* src = bytes.data() + y * 20 + x * 4;
      const uint32_t expected =
          uint32_t{src[0]} | uint32_t{src[1]} << 8 | uint32_t{src[2]} << 16 | 0xFF000000u;
      EXPECT_EQ(image->pixel(x, y), expected) << x << "," << y;
    }
  }
}

TEST(PngIo, AtomicWriteLeavesOnlyTheFinalFile) {
  ScratchDir dir;
  const std::vector<uint8_t> bytes = patternBytes(9, 9, 36);
  ASSERT_TRUE(writePngAtomic(dir / "a.png", 9, 9, bytes, 36));
  ASSERT_TRUE(writePngAtomic(dir / "a.png", 9, 9, bytes, 36));  // replaces
  EXPECT_EQ(test::listDir(dir.path()), std::vector<std::string>{"a.png"});
}

TEST(PngIo, WriteIntoMissingDirectoryFailsNamingTheFileAndLeavesNothing) {
  ScratchDir dir;
  const std::vector<uint8_t> bytes = patternBytes(3, 3, 12);
  const auto path = dir / "missing" / "a.png";
  core::Status written = writePngAtomic(path, 3, 3, bytes, 12);
  ASSERT_FALSE(written);
  EXPECT_NE(written.error().message().find(path.string() + ".tmp-"), std::string::npos)
      << written.error().message();
  EXPECT_NE(written.error().message().find("No such file or directory"), std::string::npos);
  EXPECT_TRUE(test::listDir(dir.path()).empty());
}

TEST(PngIo, RejectsBufferTooSmallForSize) {
  ScratchDir dir;
  std::vector<uint8_t> bytes(4 * 4 * 3 - 1);
  core::Status written = writePngAtomic(dir / "a.png", 4, 3, bytes, 16);
  ASSERT_FALSE(written);
  EXPECT_NE(written.error().message().find("too small"), std::string::npos);
  EXPECT_TRUE(test::listDir(dir.path()).empty());
}

TEST(PngIo, RejectsEveryTruncationWithThePathInTheError) {
  ScratchDir dir;
  const std::vector<uint8_t> bytes = patternBytes(6, 5, 24);
  ASSERT_TRUE(writePngAtomic(dir / "whole.png", 6, 5, bytes, 24, {.compression_level = 0}));
  const std::vector<char> whole = readBytes(dir / "whole.png");
  ASSERT_GT(whole.size(), 60u);
  const auto cut = dir / "cut.png";
  // Every prefix, down to one that lacks only the last byte of the IEND chunk.
  for (size_t size = 0; size < whole.size(); ++size) {
    writeBytes(cut, std::span(whole).first(size));
    auto image = readPng(cut);
    ASSERT_FALSE(image) << "a prefix of " << size << " of " << whole.size() << " bytes was read";
    EXPECT_EQ(image.error().message().rfind(cut.string() + ": ", 0), 0u) << image.error().message();
  }
}

TEST(PngIo, RejectsGarbageAsNotAPng) {
  ScratchDir dir;
  const std::string junk = "this is not a png at all, just text";
  writeBytes(dir / "junk.png", junk);
  auto image = readPng(dir / "junk.png");
  ASSERT_FALSE(image);
  EXPECT_EQ(image.error().message(),
            (dir / "junk.png").string() + ": not a PNG file (bad signature, 35 bytes)");
}

TEST(PngIo, RejectsCorruptPixelData) {
  ScratchDir dir;
  const std::vector<uint8_t> bytes = patternBytes(16, 16, 64);
  ASSERT_TRUE(writePngAtomic(dir / "a.png", 16, 16, bytes, 64));
  std::vector<char> file = readBytes(dir / "a.png");
  // Overwrite the middle of the compressed data (the CRC no longer matches either).
  for (size_t i = file.size() / 2; i < file.size() / 2 + 16; ++i) file[i] = 0x55;
  writeBytes(dir / "a.png", file);
  auto image = readPng(dir / "a.png");
  ASSERT_FALSE(image);
  EXPECT_NE(image.error().message().find("truncated or corrupt PNG"), std::string::npos)
      << image.error().message();
}

TEST(PngIo, MissingFileSaysSo) {
  ScratchDir dir;
  auto image = readPng(dir / "nope.png");
  ASSERT_FALSE(image);
  EXPECT_EQ(image.error().message(),
            (dir / "nope.png").string() + ": cannot open: No such file or directory");
}

}  // namespace
}  // namespace metawall::scanout

// Tests of volumes (volume.h): raw files, NRRD headers and encodings, and the errors for bad input.
#include "metawall/mesh/volume.h"

#include <stdlib.h>
#include <zlib.h>

#include <algorithm>
#include <array>
#include <chrono>
#include <cmath>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <limits>
#include <string>
#include <vector>

#include <fmt/format.h>
#include <gtest/gtest.h>

#include "metawall/mesh/memory_estimate.h"
#include "temp_dir.h"

namespace metawall::mesh {
namespace {

namespace fs = std::filesystem;

using metawall::testing::TempDir;
using metawall::testing::writeFile;

template <class T>
std::string bytesOf(const std::vector<T>& v, bool big = false) {
  std::string s;
  for (T x : v) {
    char b[sizeof(T)];
    std::memcpy(b, &x, sizeof(T));
    if (big) std::reverse(b, b + sizeof(T));
    s.append(b, sizeof(T));
  }
  return s;
}

std::string gzip(const std::string& data) {
  z_stream z{};
  EXPECT_EQ(deflateInit2(&z, 6, Z_DEFLATED, 15 + 16, 8, Z_DEFAULT_STRATEGY), Z_OK);
  std::string out(deflateBound(&z, static_cast<uLong>(data.size())) + 64, '\0');
  z.next_in = reinterpret_cast<Bytef*>(const_cast<char*>(data.data()));
  z.avail_in = static_cast<uInt>(data.size());
  z.next_out = reinterpret_cast<Bytef*>(out.data());
  z.avail_out = static_cast<uInt>(out.size());
  EXPECT_EQ(deflate(&z, Z_FINISH), Z_STREAM_END);
  out.resize(z.total_out);
  deflateEnd(&z);
  return out;
}

// A 4 × 3 × 2 ramp: value x + 10 y + 100 z.
std::vector<float> ramp() {
  std::vector<float> v;
  for (int z = 0; z < 2; ++z)
    for (int y = 0; y < 3; ++y)
      for (int x = 0; x < 4; ++x) v.push_back(static_cast<float>(x + 10 * y + 100 * z));
  return v;
}

template <class T>
std::vector<T> rampAs() {
  std::vector<T> out;
  for (float f : ramp()) out.push_back(static_cast<T>(f));
  return out;
}

void expectRamp(const core::Result<Volume>& v, glm::vec3 spacing = glm::vec3(1.0f)) {
  ASSERT_TRUE(v.ok()) << v.error().message();
  EXPECT_EQ(v->dims(), glm::ivec3(4, 3, 2));
  EXPECT_EQ(v->spacing(), spacing);
  const auto r = ramp();
  ASSERT_EQ(v->samples().size(), r.size());
  for (size_t i = 0; i < r.size(); ++i) EXPECT_EQ(v->samples()[i], r[i]) << i;
  EXPECT_EQ(v->at(3, 2, 1), 123.0f);
  std::vector<float> slice(12);
  v->sampleSlice(1, slice);
  EXPECT_EQ(slice[0], 100.0f);
  EXPECT_EQ(slice[11], 123.0f);
}

void expectError(const core::Result<Volume>& v, const std::string& part) {
  ASSERT_FALSE(v.ok());
  EXPECT_NE(v.error().message().find(part), std::string::npos) << v.error().message();
}

TEST(VoxelType, ParsesTheThreeNames) {
  EXPECT_EQ(*parseVoxelType("u8"), VoxelType::kU8);
  EXPECT_EQ(*parseVoxelType("u16"), VoxelType::kU16);
  EXPECT_EQ(*parseVoxelType("f32"), VoxelType::kF32);
  const auto bad = parseVoxelType("u32");
  ASSERT_FALSE(bad.ok());
  EXPECT_NE(bad.error().message().find("u8, u16, f32"), std::string::npos);
}

TEST(RawVolume, RoundTripsEveryVoxelType) {
  TempDir dir;
  expectRamp(readRawVolume(writeFile(dir.file("v.u8"), bytesOf(rampAs<uint8_t>())), {4, 3, 2},
                           VoxelType::kU8));
  expectRamp(readRawVolume(writeFile(dir.file("v.u16"), bytesOf(rampAs<uint16_t>())), {4, 3, 2},
                           VoxelType::kU16));
  expectRamp(
      readRawVolume(writeFile(dir.file("v.f32"), bytesOf(ramp())), {4, 3, 2}, VoxelType::kF32));
}

TEST(RawVolume, RefusesASizeThatDoesNotMatchTheDims) {
  TempDir dir;
  const std::string path = writeFile(dir.file("skull.raw"), std::string(1000, '\0'));
  const auto v = readRawVolume(path, {10, 10, 11}, VoxelType::kU8);
  ASSERT_FALSE(v.ok());
  EXPECT_EQ(v.error().message(), path + ": 1000 bytes but dims 10,10,11 of u8 need 1100");
  expectError(readRawVolume(path, {10, 10, 10}, VoxelType::kU16), "need 2000");
}

TEST(RawVolume, RefusesDimsBelowOneAndMissingFiles) {
  TempDir dir;
  const std::string path = writeFile(dir.file("v.raw"), std::string(8, '\0'));
  expectError(readRawVolume(path, {0, 2, 4}, VoxelType::kU8), "must all be >= 1");
  expectError(readRawVolume(path, {-2, -2, 2}, VoxelType::kU8), "must all be >= 1");
  expectError(readRawVolume(dir.file("absent.raw"), {2, 2, 2}, VoxelType::kU8),
              "absent.raw: cannot open");
}

TEST(RawVolume, RefusesNonFiniteFloats) {
  TempDir dir;
  auto v = ramp();
  v[0 + 4 * 2 + 12 * 1] = std::numeric_limits<float>::quiet_NaN();  // (0, 2, 1)
  const std::string path = writeFile(dir.file("nan.f32"), bytesOf(v));
  expectError(readRawVolume(path, {4, 3, 2}, VoxelType::kF32), "voxel (0,2,1) is NaN");
  v[0 + 4 * 2 + 12 * 1] = std::numeric_limits<float>::infinity();
  writeFile(path, bytesOf(v));
  expectError(readRawVolume(path, {4, 3, 2}, VoxelType::kF32), "is infinite");
}

std::string header(const std::string& fields) {
  return "NRRD0004\n# test\n" + fields;
}

TEST(Nrrd, ReadsInlineRaw) {
  TempDir dir;
  const std::string h =
      header("type: uchar\ndimension: 3\nsizes: 4 3 2\nencoding: raw\nspacings: 0.5 0.5 2\n\n");
  expectRamp(readNrrd(writeFile(dir.file("v.nrrd"), h + bytesOf(rampAs<uint8_t>()))),
             {0.5f, 0.5f, 2.0f});
}

TEST(Nrrd, ReadsInlineGzipOfBothByteOrders) {
  TempDir dir;
  for (bool big : {false, true}) {
    const std::string h = header(
        fmt::format("type: unsigned short\ndimension: 3\nsizes: 4 3 2\nendian: {}\nencoding: gzip\n"
                    "space directions: (0.25,0,0) (0,0.5,0) (0,0,3)\nspace: "
                    "left-posterior-superior\nkinds: domain domain domain\n"
                    "meta:=anything\n\n",
                    big ? "big" : "little"));
    expectRamp(readNrrd(writeFile(dir.file("v.nrrd"), h + gzip(bytesOf(rampAs<uint16_t>(), big)))),
               {0.25f, 0.5f, 3.0f});
  }
}

TEST(Nrrd, ReadsDetachedRawAndGzipData) {
  TempDir dir;
  writeFile(dir.file("v.raw"), bytesOf(ramp()));
  expectRamp(readNrrd(
      writeFile(dir.file("v.nhdr"), header("type: float\ndimension: 3\nsizes: 4 3 2\nendian: "
                                           "little\nencoding: raw\ndata file: v.raw\n"))));
  writeFile(dir.file("v.raw.gz"), gzip(bytesOf(rampAs<int16_t>())));
  expectRamp(readNrrd(
      writeFile(dir.file("g.nhdr"), header("type: short\ndimension: 3\nsizes: 4 3 2\nendian: "
                                           "little\nencoding: gz\ndatafile: v.raw.gz\n"))));
}

TEST(Nrrd, HonoursByteSkipAndLineSkip) {
  TempDir dir;
  writeFile(dir.file("skip.raw"), "line one\nline two\nXYZ" + bytesOf(rampAs<uint8_t>()));
  expectRamp(readNrrd(writeFile(dir.file("a.nhdr"),
                                header("type: uint8\ndimension: 3\nsizes: 4 3 2\nencoding: raw\n"
                                       "line skip: 2\nbyte skip: 3\ndata file: skip.raw\n"))));
  writeFile(dir.file("tail.raw"), "any header of any length" + bytesOf(rampAs<uint8_t>()));
  expectRamp(readNrrd(writeFile(dir.file("b.nhdr"),
                                header("type: uint8\ndimension: 3\nsizes: 4 3 2\nencoding: raw\n"
                                       "byte skip: -1\ndata file: tail.raw\n"))));
}

TEST(Nrrd, RefusesBadHeadersWithTheLine) {
  TempDir dir;
  const std::string data = bytesOf(rampAs<uint8_t>());
  struct Case {
    std::string text;
    std::string error;
  };
  const std::vector<Case> cases = {
      {"P5\n4 3\n255\n", "not a NRRD file"},
      {"NRRD0009\n", "not a NRRD file"},
      {header("type: double\ndimension: 3\nsizes: 4 3 2\n\n"),
       ":3: type 'double' is not supported"},
      {header("type: uchar\ndimension: 4\nsizes: 4 3 2 1\n\n"),
       ":4: dimension '4' is not supported"},
      {header("type: uchar\ndimension: 3\nsizes: 4 3\n\n"), ":5: sizes '4 3' must be 3 numbers"},
      {header("type: uchar\ndimension: 3\nsizes: 4 0 2\n\n"), "positive integers"},
      {header("type: uchar\ndimension: 3\nsizes: 4 3 2\nencoding: bzip2\n\n"),
       ":6: encoding 'bzip2' is not supported (raw, gzip)"},
      {header("type: uchar\ndimension: 3\nsizes: 4 3 2\nendian: middle\n\n"), "endian 'middle'"},
      {header("type: uchar\ndimension: 3\nsizes: 4 3 2\nspacings: 1 -1 1\n\n"), "positive number"},
      {header(
           "type: uchar\ndimension: 3\nsizes: 4 3 2\nspace directions: (1,0,0) none (0,0,1)\n\n"),
       "'none'"},
      {header("type: uchar\ndimension: 3\nsizes: 4 3 2\nfrobnicate: yes\n\n"),
       ":6: field 'frobnicate' is not supported"},
      {header("type: uchar\ndimension: 3\nsizes: 4 3 2\ndata file: LIST\n\n"), "no LIST"},
      {header("dimension: 3\nsizes: 4 3 2\n\n"), "no 'type' field"},
      {header("type: uchar\ndimension: 3\n\n"), "no 'sizes' field"},
      {header("type: ushort\ndimension: 3\nsizes: 4 3 2\n\n"), "no 'endian' field"},
      {header("type: uchar\ndimension: 3\nsizes: 4 3 2\nthis line has no colon\n\n"),
       "not a 'field: value' line"},
  };
  for (const auto& c : cases) {
    const std::string path = writeFile(dir.file("bad.nrrd"), c.text + data);
    const auto v = readNrrd(path);
    ASSERT_FALSE(v.ok()) << c.text;
    EXPECT_NE(v.error().message().find(c.error), std::string::npos) << v.error().message();
    EXPECT_NE(v.error().message().find(path), std::string::npos) << v.error().message();
  }
}

TEST(Nrrd, RefusesTruncatedAndOverlongData) {
  TempDir dir;
  const std::string h = header("type: uchar\ndimension: 3\nsizes: 4 3 2\nencoding: raw\n\n");
  const std::string data = bytesOf(rampAs<uint8_t>());
  for (size_t n = 0; n < data.size(); ++n) {
    const auto v = readNrrd(writeFile(dir.file("cut.nrrd"), h + data.substr(0, n)));
    ASSERT_FALSE(v.ok()) << n;
    EXPECT_NE(v.error().message().find("truncated"), std::string::npos) << v.error().message();
  }
  expectError(readNrrd(writeFile(dir.file("long.nrrd"), h + data + "x")), "more than the 24 bytes");
  const std::string gz = header("type: uchar\ndimension: 3\nsizes: 4 3 2\nencoding: gzip\n\n");
  const std::string packed = gzip(data);
  for (size_t n : {size_t{0}, size_t{5}, packed.size() / 2, packed.size() - 1}) {
    EXPECT_FALSE(readNrrd(writeFile(dir.file("cut.nrrd"), gz + packed.substr(0, n))).ok()) << n;
  }
  std::string corrupt = packed;
  corrupt[12] = static_cast<char>(corrupt[12] ^ 0x5a);
  EXPECT_FALSE(readNrrd(writeFile(dir.file("bad.nrrd"), gz + corrupt)).ok());
  expectError(readNrrd(writeFile(
                  dir.file("missing.nhdr"),
                  header("type: uchar\ndimension: 3\nsizes: 4 3 2\ndata file: nowhere.raw\n"))),
              "nowhere.raw: cannot open");
}

TEST(Nrrd, RefusesNonFiniteFloats) {
  TempDir dir;
  auto v = ramp();
  v[5] = -std::numeric_limits<float>::infinity();
  const std::string path =
      writeFile(dir.file("inf.nrrd"),
                header("type: float\ndimension: 3\nsizes: 4 3 2\nendian: little\n\n") + bytesOf(v));
  expectError(readNrrd(path), "voxel (1,1,0) is infinite");
}

TEST(Nrrd, InfoReadsTheHeaderAlone) {
  TempDir dir;
  // The data are missing altogether: readNrrdInfo does not look at them.
  const auto info = readNrrdInfo(
      writeFile(dir.file("v.nhdr"),
                header("type: ushort\ndimension: 3\nsizes: 40 30 20\nendian: big\nencoding: gzip\n"
                       "spacings: 1 2 3\ndata file: nowhere.raw.gz\n")));
  ASSERT_TRUE(info.ok()) << info.error().message();
  EXPECT_EQ(info->dims, glm::ivec3(40, 30, 20));
  EXPECT_EQ(info->spacing, glm::vec3(1, 2, 3));
  EXPECT_EQ(info->type, "uint16");
  EXPECT_EQ(info->sample_bytes, 2u);
  EXPECT_EQ(info->encoding, "gzip");
  // Its errors are readNrrd's.
  const std::string bad = writeFile(
      dir.file("bad.nrrd"), header("type: uchar\ndimension: 3\nsizes: 4 3 2\nencoding: bzip2\n\n"));
  const auto refused = readNrrdInfo(bad);
  ASSERT_FALSE(refused.ok());
  EXPECT_EQ(refused.error().message(), readNrrd(bad).error().message());
  EXPECT_NE(refused.error().message().find(bad + ":6: encoding 'bzip2'"), std::string::npos)
      << refused.error().message();
}

// A gzip header may declare far more than its data hold. Reading stops where the data end (and
// the samples are reserved, not filled in advance, so the attempt costs what the data hold).
TEST(Nrrd, RefusesGzipDataShortOfTheirSizes) {
  TempDir dir;
  const std::string path =
      writeFile(dir.file("liar.nrrd"),
                header("type: uchar\ndimension: 3\nsizes: 1024 1024 256\nencoding: gzip\n\n") +
                    gzip(std::string(size_t{1} << 20, '\x01')));
  expectError(readNrrd(path),
              "1048576 bytes of data but sizes 1024 1024 256 of uint8 need 268435456");
}

// What metawall-prep does before reading a volume: the header's sizes against memory. A gzip
// NRRD of a few kilobytes that declares 2048 x 2048 x 1024 voxels (16 GiB as floats) is refused
// from its header alone, at once, with the file, the sizes and the figures.
TEST(Nrrd, HugeDeclaredSizesAreRefusedFromTheHeader) {
  TempDir dir;
  const std::string path =
      writeFile(dir.file("huge.nrrd"),
                header("type: uchar\ndimension: 3\nsizes: 2048 2048 1024\nencoding: gzip\n\n") +
                    gzip(std::string(size_t{1} << 16, '\0')));
  const auto start = std::chrono::steady_clock::now();
  const auto info = readNrrdInfo(path);
  ASSERT_TRUE(info.ok()) << info.error().message();
  EXPECT_EQ(info->dims, glm::ivec3(2048, 2048, 1024));
  MemoryLimits limits;
  limits.cap_bytes = uint64_t{4} << 30;
  limits.cap_name = "--max-memory";
  limits.available_bytes = uint64_t{64} << 30;
  const auto estimate = estimateVolumeMemory(info->dims, 4);
  EXPECT_EQ(estimate.sample_bytes, uint64_t{16} << 30);
  const auto s = checkMemory(fmt::format("{}: sizes 2048 2048 1024", path), estimate, limits);
  ASSERT_FALSE(s.ok());
  const std::string& m = s.error().message();
  EXPECT_NE(m.find(path + ": sizes 2048 2048 1024: needs about "), std::string::npos) << m;
  EXPECT_NE(m.find("16.0 GiB of samples"), std::string::npos) << m;
  EXPECT_NE(m.find("more than the 4.0 GiB of --max-memory"), std::string::npos) << m;
  // A header, not a read: far below what even a slow machine takes to fill 16 GiB.
  EXPECT_LT(std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count(), 2.0);
}

}  // namespace
}  // namespace metawall::mesh

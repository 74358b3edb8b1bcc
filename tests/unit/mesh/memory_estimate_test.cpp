// Tests of the memory estimate (memory_estimate.h): the figures for volumes and meshes, the
// refusal against a cap and MemAvailable, /proc/meminfo's MemAvailable, and the sizes
// --max-memory accepts.
#include "metawall/mesh/memory_estimate.h"

#include <cstdint>
#include <limits>
#include <string>

#include <gtest/gtest.h>

namespace metawall::mesh {
namespace {

constexpr uint64_t kGiB = uint64_t{1} << 30;

void expectError(const core::Status& s, const std::string& part) {
  ASSERT_FALSE(s.ok()) << "no error; expected one with: " << part;
  EXPECT_NE(s.error().message().find(part), std::string::npos) << s.error().message();
}

TEST(MemoryEstimate, VolumeHoldsFloatSamplesThenTheSurface) {
  const auto e = estimateVolumeMemory({512, 512, 1878}, 2);
  EXPECT_EQ(e.sample_bytes, uint64_t{512} * 512 * 1878 * 4);
  const uint64_t faces = uint64_t{512} * 512 + 2 * uint64_t{512} * 1878;
  EXPECT_EQ(e.triangles, faces * kSurfaceTrianglesPerFaceSample);
  EXPECT_EQ(e.extraction_bytes, 2 * uint64_t{512} * 512 * kExtractionScratchBytesPerSliceSample +
                                    e.triangles * kExtractionBytesPerTriangle);
  EXPECT_EQ(e.lod_bytes, e.triangles * kLodBuildBytesPerTriangle);
  EXPECT_EQ(e.peakBytes(), std::max(e.sample_bytes + e.extraction_bytes, e.lod_bytes));
  // The Visible Human's CT fits the default 4 GiB of metawall-prep.
  EXPECT_LT(e.peakBytes(), 4 * kGiB);
  // More threads, more scratch.
  EXPECT_EQ(estimateVolumeMemory({512, 512, 1878}, 16).extraction_bytes - e.extraction_bytes,
            14 * uint64_t{512} * 512 * kExtractionScratchBytesPerSliceSample);
}

TEST(MemoryEstimate, SmallVolumesAreBoundedByMarchingCubesMost) {
  const auto e = estimateVolumeMemory({2, 2, 2}, 1);
  EXPECT_EQ(e.triangles, kMaxTrianglesPerCell);  // one cell
  EXPECT_EQ(estimateVolumeMemory({1, 1, 1}, 0).triangles, 0u);
}

TEST(MemoryEstimate, AbsurdDimsSaturateInsteadOfWrapping) {
  const auto e = estimateVolumeMemory({1 << 30, 1 << 30, 1 << 30}, 64);
  EXPECT_EQ(e.sample_bytes, std::numeric_limits<uint64_t>::max());
  EXPECT_EQ(e.peakBytes(), std::numeric_limits<uint64_t>::max());
  MemoryLimits limits;
  limits.cap_bytes = std::numeric_limits<uint64_t>::max() - 1;
  EXPECT_FALSE(checkMemory("x", e, limits).ok());
}

TEST(MemoryEstimate, MeshIsItsTrianglesTimesTheMeasuredCost) {
  const auto e = estimateMeshMemory(9'124'090);
  EXPECT_EQ(e.sample_bytes, 0u);
  EXPECT_EQ(e.peakBytes(), uint64_t{9'124'090} * kLodBuildBytesPerTriangle);
}

TEST(MemoryCheck, AcceptsWhatFitsAndNoLimitsAtAll) {
  const auto e = estimateVolumeMemory({256, 256, 256}, 4);
  MemoryLimits limits;
  EXPECT_TRUE(checkMemory("v.raw", e, limits).ok());
  limits.cap_bytes = e.peakBytes();
  limits.available_bytes = e.peakBytes();
  EXPECT_TRUE(checkMemory("v.raw", e, limits).ok());
}

TEST(MemoryCheck, RefusesOverTheCapWithTheFigures) {
  const auto e = estimateVolumeMemory({2048, 2048, 1024}, 1);
  MemoryLimits limits;
  limits.cap_bytes = 4 * kGiB;
  limits.cap_name = "--max-memory";
  limits.cap_hint = "; raise it";
  limits.available_bytes = 100 * kGiB;
  const auto s = checkMemory("big.nrrd: sizes 2048 2048 1024", e, limits);
  expectError(s, "big.nrrd: sizes 2048 2048 1024: needs about ");
  expectError(s, "16.0 GiB of samples as 32-bit floats");
  expectError(s, "triangles");
  expectError(s, "more than the 4.0 GiB of --max-memory (100.0 GiB available); raise it");
}

TEST(MemoryCheck, NamesMemAvailableFirst) {
  const auto e = estimateMeshMemory(100'000'000);  // 17.9 GiB
  MemoryLimits limits;
  limits.cap_bytes = 4 * kGiB;
  limits.available_bytes = 8 * kGiB;
  const auto s = checkMemory("--synthetic engine --triangles 100,000,000", e, limits);
  expectError(s,
              "needs about 17.9 GiB (the LOD build of 100,000,000 triangles), more than the "
              "8.0 GiB available (MemAvailable)");
  limits.cap_bytes = 0;  // no cap: MemAvailable alone
  expectError(checkMemory("m", e, limits), "MemAvailable");
  limits.available_bytes = 18 * kGiB;
  EXPECT_TRUE(checkMemory("m", e, limits).ok());
}

TEST(MemAvailable, ReadsTheLineOfProcMeminfo) {
  const std::string meminfo =
      "MemTotal:       24683680 kB\nMemFree:         1234567 kB\n"
      "MemAvailable:   23639240 kB\nBuffers:          100000 kB\n";
  EXPECT_EQ(parseMemAvailable(meminfo), uint64_t{23639240} * 1024);
  EXPECT_EQ(parseMemAvailable("MemAvailable: 1 kB"), 1024u);  // the last line, no newline
  EXPECT_FALSE(parseMemAvailable("MemTotal: 100 kB\nMemFree: 50 kB\n").has_value());
  EXPECT_FALSE(parseMemAvailable("MemAvailable: lots kB\n").has_value());
  EXPECT_FALSE(parseMemAvailable("MemAvailable: 100 MB\n").has_value());
  EXPECT_FALSE(parseMemAvailable("MemAvailable: 99999999999999999999 kB\n").has_value());
  EXPECT_FALSE(parseMemAvailable("").has_value());
}

TEST(FormatBytes, PicksTheUnit) {
  EXPECT_EQ(formatBytes(0), "0 B");
  EXPECT_EQ(formatBytes(1000), "1000 B");
  EXPECT_EQ(formatBytes(1536), "1.5 KiB");
  EXPECT_EQ(formatBytes(3 << 20), "3.0 MiB");
  EXPECT_EQ(formatBytes(16 * kGiB), "16.0 GiB");
  EXPECT_EQ(formatBytes(2048 * kGiB), "2.0 TiB");
}

TEST(ParseByteSize, TakesBinaryUnits) {
  EXPECT_EQ(*parseByteSize("4G"), 4 * kGiB);
  EXPECT_EQ(*parseByteSize("4g"), 4 * kGiB);
  EXPECT_EQ(*parseByteSize("4GiB"), 4 * kGiB);
  EXPECT_EQ(*parseByteSize("4GB"), 4 * kGiB);
  EXPECT_EQ(*parseByteSize("1.5G"), 3 * kGiB / 2);
  EXPECT_EQ(*parseByteSize("512M"), uint64_t{512} << 20);
  EXPECT_EQ(*parseByteSize("64K"), uint64_t{64} << 10);
  EXPECT_EQ(*parseByteSize("2T"), 2048 * kGiB);
  EXPECT_EQ(*parseByteSize("100"), 100u);
  EXPECT_EQ(*parseByteSize("0"), 0u);
}

TEST(ParseByteSize, RefusesWhatIsNotASize) {
  for (const char* bad : {"", "G", "abc", "4X", "4GG", "4Gi", "-1", "-1G", "1e3", "1..5G", "4 G",
                          "nanG", "99999999999T"}) {
    EXPECT_FALSE(parseByteSize(bad).ok()) << bad;
  }
  EXPECT_NE(parseByteSize("4X").error().message().find("'4X' is not a size"), std::string::npos);
}

}  // namespace
}  // namespace metawall::mesh

// Tests of DICOM series (dicom_series.h): a CT phantom written by the test with GDCM's writer, its
// slices named so that name order is not position order, read back; and the refusals.
#include "metawall/mesh/dicom_series.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <string>
#include <vector>

#include <fmt/format.h>
#include <gtest/gtest.h>
#include <glm/common.hpp>
#include <glm/geometric.hpp>

#include "metawall/mesh/marching_cubes.h"
#include "temp_dir.h"

namespace metawall::mesh {
namespace {

namespace fs = std::filesystem;
using metawall::testing::TempDir;
using metawall::testing::writeFile;

constexpr glm::ivec3 kDims{24, 20, 16};
constexpr glm::vec3 kSpacing{0.8f, 0.6f, 1.5f};
constexpr glm::ivec3 kCentre{12, 9, 7};  // the sphere's centre, in voxels
constexpr float kRadiusMm = 4.0f;

// +1000 HU of bone in a sphere; outside it air, -1000 HU plus the slice index, so that a test sees
// the slice order in any voxel.
DicomWriteSpec phantom() {
  DicomWriteSpec spec;
  spec.dims = kDims;
  spec.spacing = kSpacing;
  spec.origin = {-10.0f, 20.0f, -50.0f};
  spec.slope = 1.0;
  spec.intercept = -1024.0;
  // img0.dcm, img7.dcm, img14.dcm, img5.dcm, ...: name order is not position order.
  spec.file_name = [](int z) { return fmt::format("img{}.dcm", (z * 7) % kDims.z); };
  spec.slice = [](int z, std::vector<float>& hu) {
    for (int y = 0; y < kDims.y; ++y) {
      for (int x = 0; x < kDims.x; ++x) {
        const glm::vec3 d = glm::vec3(glm::ivec3(x, y, z) - kCentre) * kSpacing;
        const bool bone = d.x * d.x + d.y * d.y + d.z * d.z <= kRadiusMm * kRadiusMm;
        hu[static_cast<size_t>(x + kDims.x * y)] =
            bone ? 1000.0f : -1000.0f + static_cast<float>(z);
      }
    }
  };
  return spec;
}

TEST(DicomSeries, ReadsThePhantomInPositionOrderWithHounsfieldUnits) {
  TempDir dir;
  ASSERT_TRUE(writeDicomSeries(dir.path().string(), phantom()));
  auto info = scanDicomSeries(dir.path().string());
  ASSERT_TRUE(info) << info.error().message();
  EXPECT_EQ(info->dims, kDims);
  EXPECT_NEAR(info->spacing.x, kSpacing.x, 1e-4);
  EXPECT_NEAR(info->spacing.y, kSpacing.y, 1e-4);
  EXPECT_NEAR(info->spacing.z, kSpacing.z, 1e-4);
  EXPECT_EQ(info->series.modality, "CT");
  EXPECT_EQ(info->series.description, "metawall phantom");
  EXPECT_EQ(fs::path(info->files[1]).filename(), "img7.dcm");

  auto v = readDicomSeries(*info);
  ASSERT_TRUE(v) << v.error().message();
  EXPECT_EQ(v->dims(), kDims);
  for (int z = 0; z < kDims.z; ++z) {
    EXPECT_EQ(v->at(0, 0, z), -1000.0f + static_cast<float>(z)) << "slice " << z;
    EXPECT_EQ(v->at(kDims.x - 1, kDims.y - 1, z), -1000.0f + static_cast<float>(z));
  }
  EXPECT_EQ(v->at(kCentre.x, kCentre.y, kCentre.z), 1000.0f);
  // The sphere's centroid is where it was written.
  glm::dvec3 sum{0};
  int n = 0;
  for (int z = 0; z < kDims.z; ++z) {
    for (int y = 0; y < kDims.y; ++y) {
      for (int x = 0; x < kDims.x; ++x) {
        if (v->at(x, y, z) > 300.0f) {
          sum += glm::dvec3(x, y, z);
          ++n;
        }
      }
    }
  }
  ASSERT_GT(n, 0);
  EXPECT_NEAR(sum.x / n, kCentre.x, 0.01);
  EXPECT_NEAR(sum.y / n, kCentre.y, 0.01);
  EXPECT_NEAR(sum.z / n, kCentre.z, 0.01);
}

// The surface prep extracts from a CT series is the phantom's: a sphere of 15 mm radius whose HU
// fall linearly through 0 at its surface, in slices of 0.8 x 0.6 x 1.5 mm written in shuffled
// order; at --iso 0 the mesh's bounding box and enclosed volume are the sphere's within 1%.
TEST(DicomSeries, TheExtractedSurfaceIsThePhantomsWithinOnePercent) {
  constexpr glm::ivec3 dims{48, 64, 28};
  constexpr glm::vec3 spacing{0.8f, 0.6f, 1.5f};
  constexpr double radius = 15.0;
  const glm::dvec3 centre = glm::dvec3(dims - 1) * glm::dvec3(spacing) * 0.5;
  DicomWriteSpec spec;
  spec.dims = dims;
  spec.spacing = spacing;
  spec.file_name = [&](int z) { return fmt::format("ct{}.dcm", (z * 11) % dims.z); };
  spec.slice = [&](int z, std::vector<float>& hu) {
    for (int y = 0; y < dims.y; ++y) {
      for (int x = 0; x < dims.x; ++x) {
        const glm::dvec3 p = glm::dvec3(x, y, z) * glm::dvec3(spacing);
        const double r = glm::length(p - centre);
        hu[static_cast<size_t>(x + dims.x * y)] =
            static_cast<float>(std::clamp(100.0 * (radius - r), -1000.0, 1000.0));
      }
    }
  };
  TempDir dir;
  ASSERT_TRUE(writeDicomSeries(dir.path().string(), spec));
  auto volume = readDicomSeries(dir.path().string());
  ASSERT_TRUE(volume) << volume.error().message();
  auto mesh = extractIsosurface(*volume, 0.0f, 2);
  ASSERT_TRUE(mesh) << mesh.error().message();
  ASSERT_GT(mesh->triangleCount(), 1000u);
  glm::dvec3 lo(1e30), hi(-1e30);
  for (const glm::vec3& p : mesh->positions) {
    lo = glm::min(lo, glm::dvec3(p));
    hi = glm::max(hi, glm::dvec3(p));
  }
  for (int axis = 0; axis < 3; ++axis) {
    EXPECT_NEAR(hi[axis] - lo[axis], 2 * radius, 0.01 * 2 * radius) << "axis " << axis;
  }
  // The enclosed volume by the divergence theorem: the sum of the signed tetrahedra each triangle
  // spans with the origin.
  double six_volume = 0;
  for (size_t t = 0; t < mesh->triangleCount(); ++t) {
    const glm::dvec3 a(mesh->positions[mesh->indices[3 * t]]);
    const glm::dvec3 b(mesh->positions[mesh->indices[3 * t + 1]]);
    const glm::dvec3 c(mesh->positions[mesh->indices[3 * t + 2]]);
    six_volume += glm::dot(a, glm::cross(b, c));
  }
  const double sphere = 4.0 / 3.0 * M_PI * radius * radius * radius;
  EXPECT_NEAR(std::abs(six_volume) / 6.0, sphere, 0.01 * sphere);
}

TEST(DicomSeries, AppliesSlopeAndIntercept) {
  TempDir dir;
  DicomWriteSpec spec = phantom();
  spec.slope = 2.0;
  spec.intercept = -2048.0;
  ASSERT_TRUE(writeDicomSeries(dir.path().string(), spec));
  auto v = readDicomSeries(dir.path().string());
  ASSERT_TRUE(v) << v.error().message();
  EXPECT_EQ(v->at(kCentre.x, kCentre.y, kCentre.z), 1000.0f);
  EXPECT_EQ(v->at(0, 0, 4), -996.0f);
}

TEST(DicomSeries, TwoSeriesAreListedAndSeriesChoosesOne) {
  TempDir dir;
  ASSERT_TRUE(writeDicomSeries(dir.path().string(), phantom()));
  DicomWriteSpec scout = phantom();
  scout.dims = {8, 8, 3};
  scout.series_uid = "1.2.826.0.1.3680043.2.1125.1.2";
  scout.description = "scout";
  scout.file_name = [](int z) { return fmt::format("scout{}.dcm", z); };
  scout.slice = nullptr;
  ASSERT_TRUE(writeDicomSeries(dir.path().string(), scout));

  auto both = scanDicomSeries(dir.path().string());
  ASSERT_FALSE(both);
  const std::string& m = both.error().message();
  EXPECT_NE(m.find("2 series; choose one with --series UID"), std::string::npos) << m;
  EXPECT_NE(m.find("1.2.826.0.1.3680043.2.1125.1.1 (CT, \"metawall phantom\", 16 slices)"),
            std::string::npos)
      << m;
  EXPECT_NE(m.find("1.2.826.0.1.3680043.2.1125.1.2 (CT, \"scout\", 3 slices)"), std::string::npos)
      << m;

  auto chosen = readDicomSeries(dir.path().string(), "1.2.826.0.1.3680043.2.1125.1.1");
  ASSERT_TRUE(chosen) << chosen.error().message();
  EXPECT_EQ(chosen->dims(), kDims);
  auto scout_only = scanDicomSeries(dir.path().string(), scout.series_uid);
  ASSERT_TRUE(scout_only) << scout_only.error().message();
  EXPECT_EQ(scout_only->dims, glm::ivec3(8, 8, 3));

  auto unknown = scanDicomSeries(dir.path().string(), "1.2.3");
  ASSERT_FALSE(unknown);
  EXPECT_NE(unknown.error().message().find("no series 1.2.3 (--series)"), std::string::npos)
      << unknown.error().message();
}

TEST(DicomSeries, MissingSliceIsNamed) {
  TempDir dir;
  ASSERT_TRUE(writeDicomSeries(dir.path().string(), phantom()));
  // Slice 5 is img3.dcm (5 * 7 % 16); its neighbours are img12.dcm (4) and img10.dcm (6).
  fs::remove(dir.path() / "img3.dcm");
  auto info = scanDicomSeries(dir.path().string());
  ASSERT_FALSE(info);
  const std::string& m = info.error().message();
  EXPECT_NE(m.find("a slice is missing between img12.dcm (position -44.00 mm) and img10.dcm "
                   "(-41.00 mm): their step is 3.00 mm, twice the series' 1.50 mm"),
            std::string::npos)
      << m;
  EXPECT_EQ(m.rfind(dir.path().string(), 0), 0u) << m;
}

TEST(DicomSeries, MixedSizesAreRefused) {
  TempDir dir;
  ASSERT_TRUE(writeDicomSeries(dir.path().string(), phantom()));
  DicomWriteSpec extra = phantom();
  extra.dims = {12, 20, 1};
  extra.origin.z += static_cast<float>(kDims.z) * kSpacing.z;
  extra.file_name = [](int) { return std::string("extra.dcm"); };
  extra.slice = nullptr;
  ASSERT_TRUE(writeDicomSeries(dir.path().string(), extra));
  auto info = scanDicomSeries(dir.path().string());
  ASSERT_FALSE(info);
  const std::string& m = info.error().message();
  EXPECT_NE(m.find("mixed sizes"), std::string::npos) << m;
  EXPECT_NE(m.find("extra.dcm is 12 x 20"), std::string::npos) << m;
}

TEST(DicomSeries, StrayFileIsNamed) {
  TempDir dir;
  ASSERT_TRUE(writeDicomSeries(dir.path().string(), phantom()));
  writeFile(dir.path() / "notes.txt", "scanned on Tuesday\n");
  auto info = scanDicomSeries(dir.path().string());
  ASSERT_FALSE(info);
  EXPECT_EQ(info.error().message(), (dir.path() / "notes.txt").string() +
                                        ": not a DICOM file (no DICM at byte 128; files without "
                                        "the DICOM Part 10 preamble are not read)");
}

TEST(DicomSeries, TruncatedSliceIsNamed) {
  TempDir dir;
  ASSERT_TRUE(writeDicomSeries(dir.path().string(), phantom()));
  const fs::path cut = dir.path() / "img7.dcm";
  fs::resize_file(cut, fs::file_size(cut) - 100);
  auto info = scanDicomSeries(dir.path().string());
  ASSERT_FALSE(info);
  EXPECT_NE(info.error().message().find(cut.string() + ": not a DICOM file (element (7FE0,0010)"),
            std::string::npos)
      << info.error().message();
}

TEST(DicomSeries, EmptyAndMissingFoldersAreRefused) {
  TempDir dir;
  auto empty = scanDicomSeries(dir.path().string());
  ASSERT_FALSE(empty);
  EXPECT_NE(empty.error().message().find("no files"), std::string::npos);
  auto missing = scanDicomSeries((dir.path() / "nope").string());
  ASSERT_FALSE(missing);
  EXPECT_NE(missing.error().message().find("not a folder"), std::string::npos);
}

// The figure of docs/man/metawall-prep.1 and tests/bench/dicom_prep.sh: writes a 512 x 512 x 400
// CT series (bone: a skull-like shell, a spine of cylinders, noise-free) into
// $METAWALL_DICOM_BENCH_DIR. Disabled: run it with --gtest_also_run_disabled_tests.
TEST(DicomSeriesBench, DISABLED_Write512x512x400) {
  const char* out = std::getenv("METAWALL_DICOM_BENCH_DIR");
  ASSERT_NE(out, nullptr) << "set METAWALL_DICOM_BENCH_DIR";
  fs::create_directories(out);
  DicomWriteSpec spec;
  spec.dims = {512, 512, 400};
  spec.spacing = {0.5f, 0.5f, 0.625f};
  spec.origin = {-128.0f, -128.0f, -125.0f};
  spec.description = "metawall bench phantom";
  spec.slice = [&](int z, std::vector<float>& hu) {
    const float zm = spec.origin.z + static_cast<float>(z) * spec.spacing.z;
    for (int y = 0; y < 512; ++y) {
      for (int x = 0; x < 512; ++x) {
        const float xm = spec.origin.x + static_cast<float>(x) * spec.spacing.x;
        const float ym = spec.origin.y + static_cast<float>(y) * spec.spacing.y;
        const float r = std::sqrt(xm * xm + ym * ym + zm * zm);
        float v = -1000.0f;                         // air
        if (r < 110.0f) v = 40.0f;                  // soft tissue
        if (r > 100.0f && r < 108.0f) v = 1200.0f;  // skull
        const float sx = xm - 20.0f * std::sin(zm / 30.0f), sy = ym + 40.0f;
        if (std::fmod(zm + 200.0f, 25.0f) < 20.0f && sx * sx + sy * sy < 225.0f) v = 700.0f;
        hu[static_cast<size_t>(x + 512 * y)] = v;
      }
    }
  };
  const auto start = std::chrono::steady_clock::now();
  ASSERT_TRUE(writeDicomSeries(out, spec));
  fmt::print("wrote {} slices in {:.1f} s\n", spec.dims.z,
             std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count());
}

}  // namespace
}  // namespace metawall::mesh

// Tests of the partition file: round trip, and refusal of every damaged input
// (docs/ARCHITECTURE.md, "Style": truncation loops over every byte of an input catch over-reads).
#include "metawall/mesh/partition_file.h"

#include <sys/stat.h>
#include <unistd.h>
#include <zlib.h>

#include <cmath>
#include <cstddef>
#include <cstdint>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <string>
#include <vector>

#include <gtest/gtest.h>
#include <glm/vec3.hpp>

#include "metawall/mesh/partitioner.h"

namespace metawall::mesh {
namespace {

namespace fs = std::filesystem;

// File bytes in a buffer aligned like an mmap (parsePartition requires 16-byte alignment).
class AlignedBytes {
 public:
  explicit AlignedBytes(const std::vector<std::byte>& bytes)
      : blocks_((bytes.size() + 15) / 16), size_(bytes.size()) {
    if (size_ > 0) std::memcpy(blocks_.data(), bytes.data(), size_);
  }
  std::span<const std::byte> span(size_t n) const { return {data(), n}; }
  std::span<const std::byte> span() const { return span(size_); }
  std::byte* data() { return reinterpret_cast<std::byte*>(blocks_.data()); }
  const std::byte* data() const { return reinterpret_cast<const std::byte*>(blocks_.data()); }
  size_t size() const { return size_; }

 private:
  struct alignas(16) Block {
    std::byte b[16];
  };
  std::vector<Block> blocks_;
  size_t size_;
};

TriangleMesh makeGrid(uint32_t nx, uint32_t ny) {
  TriangleMesh mesh;
  for (uint32_t y = 0; y <= ny; ++y) {
    for (uint32_t x = 0; x <= nx; ++x) {
      mesh.positions.emplace_back(static_cast<float>(x), static_cast<float>(y),
                                  0.1f * static_cast<float>(x * y));
      mesh.normals.emplace_back(0.0f, 0.0f, 1.0f);
    }
  }
  for (uint32_t y = 0; y < ny; ++y) {
    for (uint32_t x = 0; x < nx; ++x) {
      const uint32_t v = y * (nx + 1) + x;
      mesh.indices.insert(mesh.indices.end(),
                          {v, v + 1, v + nx + 1, v + 1, v + nx + 2, v + nx + 1});
    }
  }
  return mesh;
}

class PartitionFileTest : public testing::Test {
 protected:
  void SetUp() override {
    std::string templ = (fs::temp_directory_path() / "mwpart_test_XXXXXX").string();
    ASSERT_NE(::mkdtemp(templ.data()), nullptr);
    dir_ = templ;
    auto partitions = dealPartitions(makeGrid(5, 4), 2, 7);  // 40 triangles: 21 + 19
    ASSERT_TRUE(partitions.ok()) << partitions.error().message();
    partition_ = std::move(partitions.value()[1]);
    info_ = {.wall_fingerprint = 0x0123456789abcdefull,
             .layout = kLayoutFullres,
             .level = 2,
             .renderer_id = 1,
             .renderers_in_level = 2,
             .level_triangles = 40};
  }
  void TearDown() override { fs::remove_all(dir_); }

  std::string path(const std::string& name) const { return (dir_ / name).string(); }

  static std::vector<std::byte> readBytes(const std::string& file) {
    std::ifstream in(file, std::ios::binary);
    std::vector<char> chars((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
    std::vector<std::byte> bytes(chars.size());
    std::memcpy(bytes.data(), chars.data(), chars.size());
    return bytes;
  }

  // Writes the fixture's partition, with a level sample of two records, and returns the file's
  // bytes (so the truncation and flipped-byte tests cover the sample too).
  AlignedBytes writeAndRead() {
    const std::string file = path("p.mwpart");
    const auto status = writePartitionFile(file, partition_, info_, sample());
    EXPECT_TRUE(status.ok()) << status.error().message();
    return AlignedBytes(readBytes(file));
  }

  static PartitionFileHeader headerOf(const AlignedBytes& bytes) {
    PartitionFileHeader h;
    std::memcpy(&h, bytes.data(), sizeof(h));
    return h;
  }

  // Recomputes both checksums, as a deliberate forger (or a buggy writer) would, so that the
  // checks behind the checksums are reached.
  static void resign(AlignedBytes& bytes) {
    PartitionFileHeader h = headerOf(bytes);
    h.payload_crc32 = static_cast<uint32_t>(crc32_z(
        0, reinterpret_cast<const Bytef*>(bytes.data() + sizeof(h)), bytes.size() - sizeof(h)));
    h.header_crc32 = static_cast<uint32_t>(crc32_z(0, reinterpret_cast<const Bytef*>(&h),
                                                   offsetof(PartitionFileHeader, header_crc32)));
    std::memcpy(bytes.data(), &h, sizeof(h));
  }

  static void expectRefused(std::span<const std::byte> bytes, const std::string& what) {
    const auto view = parsePartition(bytes);
    ASSERT_FALSE(view.ok()) << "accepted; expected: " << what;
    EXPECT_NE(view.error().message().find(what), std::string::npos) << view.error().message();
  }

  LevelSample sample() const { return sampleLevel(partition_.clusters, 2, 2); }

  fs::path dir_;
  Partition partition_;
  PartitionInfo info_;
};

TEST_F(PartitionFileTest, RoundTripsEveryArrayAndTheInfo) {
  const std::string file = path("p.mwpart");
  ASSERT_TRUE(writePartitionFile(file, partition_, info_).ok());
  auto opened = PartitionFile::open(file);
  ASSERT_TRUE(opened.ok()) << opened.error().message();
  const PartitionView& v = opened->view();
  EXPECT_EQ(opened->sizeBytes(), fs::file_size(file));
  EXPECT_EQ(opened->payloadCrc32(), headerOf(AlignedBytes(readBytes(file))).payload_crc32);
  EXPECT_EQ(v.info, info_);
  const TriangleMesh& m = partition_.mesh;
  ASSERT_GT(m.triangleCount(), 0u);
  EXPECT_EQ(std::vector<glm::vec3>(v.positions.begin(), v.positions.end()), m.positions);
  EXPECT_EQ(std::vector<glm::vec3>(v.normals.begin(), v.normals.end()), m.normals);
  EXPECT_EQ(std::vector<uint32_t>(v.indices.begin(), v.indices.end()), m.indices);
  EXPECT_EQ(v.triangleCount(), m.triangleCount());
  ASSERT_EQ(v.clusters.size(), partition_.clusters.size());
  for (size_t i = 0; i < v.clusters.size(); ++i) {
    const ClusterRecord& r = v.clusters[i];
    const Cluster& c = partition_.clusters[i];
    EXPECT_EQ(r.first_triangle, c.first_triangle);
    EXPECT_EQ(r.triangle_count, c.triangle_count);
    EXPECT_EQ(r.bounds_min, c.bounds.min);
    EXPECT_EQ(r.bounds_max, c.bounds.max);
    EXPECT_EQ(r.sphere_center, c.sphere_center);
    EXPECT_EQ(r.sphere_radius, c.sphere_radius);
    EXPECT_EQ(r.cone_apex, c.cone_apex);
    EXPECT_EQ(r.cone_axis, c.cone_axis);
    EXPECT_EQ(r.cone_cutoff, c.cone_cutoff);
    EXPECT_EQ(r.depth, c.depth);
    EXPECT_EQ(r.self_center, c.self.center);
    EXPECT_EQ(r.self_radius, c.self.radius);
    EXPECT_EQ(r.self_error, c.self.error);
    EXPECT_EQ(r.parent_center, c.parent.center);
    EXPECT_EQ(r.parent_radius, c.parent.radius);
    EXPECT_EQ(r.parent_error, c.parent.error);
  }
}

TEST_F(PartitionFileTest, RoundTripsTheClusterLodFields) {
  partition_.clusters[0].depth = 3;
  partition_.clusters[0].self = {glm::vec3(1, 2, 3), 0.5f, 0.01f};
  partition_.clusters[0].parent = {glm::vec3(1, 2, 4), 1.5f, 0.02f};
  const AlignedBytes bytes = writeAndRead();
  const auto view = parsePartition(bytes.span());
  ASSERT_TRUE(view.ok()) << view.error().message();
  const ClusterRecord& r = view->clusters[0];
  EXPECT_EQ(r.depth, 3u);
  EXPECT_EQ(r.self_center, glm::vec3(1, 2, 3));
  EXPECT_EQ(r.self_error, 0.01f);
  EXPECT_EQ(r.parent_radius, 1.5f);
  EXPECT_EQ(r.parent_error, 0.02f);
}

TEST_F(PartitionFileTest, RefusesAnErrorAboveItsParentsBehindValidChecksums) {
  AlignedBytes bytes = writeAndRead();
  const PartitionFileHeader h = headerOf(bytes);
  ClusterRecord r;
  std::memcpy(&r, bytes.data() + h.clusters.offset, sizeof(r));
  r.self_error = 2.0f;
  r.parent_error = 1.0f;
  std::memcpy(bytes.data() + h.clusters.offset, &r, sizeof(r));
  resign(bytes);
  expectRefused(bytes.span(), "errors must be >= 0 and grow towards the root");
}

TEST_F(PartitionFileTest, MovedFileKeepsItsMapping) {
  const std::string file = path("p.mwpart");
  ASSERT_TRUE(writePartitionFile(file, partition_, info_).ok());
  auto opened = PartitionFile::open(file);
  ASSERT_TRUE(opened.ok()) << opened.error().message();
  PartitionFile moved = std::move(opened.value());
  PartitionFile assigned = std::move(moved);
  EXPECT_EQ(moved.sizeBytes(), 0u);  // NOLINT(bugprone-use-after-move): moved-from is empty
  EXPECT_EQ(std::vector<uint32_t>(assigned.view().indices.begin(), assigned.view().indices.end()),
            partition_.mesh.indices);
}

TEST_F(PartitionFileTest, LaysOutAlignedSectionsAfterAFixedHeader) {
  const AlignedBytes bytes = writeAndRead();
  const PartitionFileHeader h = headerOf(bytes);
  EXPECT_EQ(std::memcmp(h.magic, "MWPART\r\n", 8), 0);
  EXPECT_EQ(h.version, 4u);
  EXPECT_EQ(h.header_size, 192u);
  EXPECT_EQ(h.file_size, bytes.size());
  EXPECT_EQ(h.triangle_count, partition_.mesh.triangleCount());
  EXPECT_EQ(h.vertex_count, partition_.mesh.vertexCount());
  EXPECT_EQ(h.cluster_count, partition_.clusters.size());
  for (const PartitionSection& s :
       {h.positions, h.normals, h.indices, h.clusters, h.level_sample}) {
    EXPECT_EQ(s.offset % 16, 0u);
    EXPECT_GE(s.offset, 192u);
  }
  EXPECT_EQ(h.clusters.size, h.cluster_count * sizeof(ClusterRecord));
  EXPECT_EQ(h.level_sample.size, 2 * sizeof(ClusterRecord));
  EXPECT_GE(h.level_sample.offset, h.clusters.offset + h.clusters.size);
}

TEST_F(PartitionFileTest, RefusesEveryTruncation) {
  const AlignedBytes bytes = writeAndRead();
  ASSERT_TRUE(parsePartition(bytes.span()).ok());
  for (size_t n = 0; n < bytes.size(); ++n) {
    SCOPED_TRACE(testing::Message() << "prefix of " << n << " bytes");
    const auto view = parsePartition(bytes.span(n));
    ASSERT_FALSE(view.ok());
    const std::string& message = view.error().message();
    if (n < sizeof(PartitionFileHeader)) {
      EXPECT_EQ(message, "truncated: file has " + std::to_string(n) +
                             " bytes, less than the 192-byte header");
    } else {
      EXPECT_EQ(message, "truncated: header says " + std::to_string(bytes.size()) +
                             " bytes, file has " + std::to_string(n));
    }
  }
}

TEST_F(PartitionFileTest, RefusesAnySingleFlippedByte) {
  const AlignedBytes original = writeAndRead();
  for (size_t i = 0; i < original.size(); ++i) {
    for (uint8_t mask : {uint8_t{0x01}, uint8_t{0x80}, uint8_t{0xff}}) {
      AlignedBytes bytes = original;
      bytes.data()[i] ^= std::byte{mask};
      const auto view = parsePartition(bytes.span());
      ASSERT_FALSE(view.ok()) << "byte " << i << " ^ " << int{mask} << " accepted";
    }
  }
}

TEST_F(PartitionFileTest, RefusesTrailingBytes) {
  const AlignedBytes bytes = writeAndRead();
  std::vector<std::byte> longer(bytes.data(), bytes.data() + bytes.size());
  longer.push_back(std::byte{0});
  expectRefused(AlignedBytes(longer).span(), "trailing bytes: header says");
}

TEST_F(PartitionFileTest, RefusesWrongMagic) {
  AlignedBytes bytes = writeAndRead();
  std::memcpy(bytes.data(), "MWPART\n\n", 8);
  expectRefused(bytes.span(), "not a metawall partition file (bad magic)");
  expectRefused(bytes.span(8), "bad magic");
}

TEST_F(PartitionFileTest, NamesAnUnsupportedVersion) {
  AlignedBytes bytes = writeAndRead();
  const uint32_t version = 5;
  std::memcpy(bytes.data() + offsetof(PartitionFileHeader, version), &version, sizeof(version));
  expectRefused(bytes.span(), "version 5, this build reads 4");
  expectRefused(bytes.span(12), "version 5, this build reads 4");
}

TEST_F(PartitionFileTest, RefusesTheOldFormatSayingToRunPrepAgain) {
  AlignedBytes bytes = writeAndRead();
  const uint32_t version = 1;
  std::memcpy(bytes.data() + offsetof(PartitionFileHeader, version), &version, sizeof(version));
  expectRefused(bytes.span(), "run metawall-prep again");
  expectRefused(bytes.span(12), "partition format version 1");
  const uint32_t version2 = 2;  // before vertex colours
  std::memcpy(bytes.data() + offsetof(PartitionFileHeader, version), &version2, sizeof(version2));
  expectRefused(bytes.span(),
                "partition format version 2 (before vertex colours), this build "
                "reads 4: run metawall-prep again");
  const uint32_t version3 = 3;  // before the level sample
  std::memcpy(bytes.data() + offsetof(PartitionFileHeader, version), &version3, sizeof(version3));
  expectRefused(bytes.span(),
                "partition format version 3 (before the level sample), this build "
                "reads 4: run metawall-prep again");
}

TEST_F(PartitionFileTest, RoundTripsTheLevelSample) {
  const AlignedBytes bytes = writeAndRead();
  const auto view = parsePartition(bytes.span());
  ASSERT_TRUE(view.ok()) << view.error().message();
  const LevelSample want = sample();
  ASSERT_EQ(view->level_sample.size(), want.clusters.size());
  EXPECT_EQ(view->sample_weight, want.weight);
  for (size_t i = 0; i < want.clusters.size(); ++i)
    EXPECT_EQ(std::memcmp(&view->level_sample[i], &want.clusters[i], sizeof(ClusterRecord)), 0);
  // Without a sample the section is {0, 0} and the weight 0.
  const std::string file = path("bare.mwpart");
  ASSERT_TRUE(writePartitionFile(file, partition_, info_).ok());
  auto bare = PartitionFile::open(file);
  ASSERT_TRUE(bare.ok()) << bare.error().message();
  EXPECT_TRUE(bare->view().level_sample.empty());
  EXPECT_EQ(bare->view().sample_weight, 0u);
}

TEST(LevelSampleTest, TakesEveryMthRecordOfTheFirstShareWeightedByTheDeal) {
  std::vector<Cluster> share(10);
  for (uint32_t i = 0; i < share.size(); ++i) share[i].triangle_count = i + 1;
  const LevelSample all = sampleLevel(share, 3, 16);
  ASSERT_EQ(all.clusters.size(), 10u);
  EXPECT_EQ(all.weight, 3u);  // every cluster of renderer 0: every 3rd of the level
  const LevelSample some = sampleLevel(share, 3, 4);  // m = 3: clusters 0, 3, 6, 9
  ASSERT_EQ(some.clusters.size(), 4u);
  EXPECT_EQ(some.weight, 9u);
  EXPECT_EQ(some.clusters[1].triangle_count, 4u);
  EXPECT_EQ(some.clusters[3].triangle_count, 10u);
  EXPECT_TRUE(sampleLevel({}, 3).clusters.empty());
  EXPECT_EQ(sampleLevel({}, 3).weight, 0u);
}

TEST_F(PartitionFileTest, RefusesABrokenLevelSampleBehindValidChecksums) {
  AlignedBytes bytes = writeAndRead();
  PartitionFileHeader h = headerOf(bytes);
  h.sample_weight = 0;
  std::memcpy(bytes.data(), &h, sizeof(h));
  resign(bytes);
  expectRefused(bytes.span(), "level sample section");

  bytes = writeAndRead();
  h = headerOf(bytes);
  h.level_sample.size -= 4;  // not whole records
  std::memcpy(bytes.data(), &h, sizeof(h));
  resign(bytes);
  expectRefused(bytes.span(), "not whole 120-byte records");

  bytes = writeAndRead();
  h = headerOf(bytes);
  ClusterRecord r;
  std::memcpy(&r, bytes.data() + h.level_sample.offset, sizeof(r));
  r.parent_error = -1.0f;
  std::memcpy(bytes.data() + h.level_sample.offset, &r, sizeof(r));
  resign(bytes);
  expectRefused(bytes.span(), "level sample record 0: LOD error");

  // The writer refuses what the reader would.
  LevelSample bad = sample();
  bad.weight = 0;
  EXPECT_FALSE(writePartitionFile(path("bad.mwpart"), partition_, info_, bad).ok());
}

TEST_F(PartitionFileTest, RefusesAMisalignedBuffer) {
  const AlignedBytes bytes = writeAndRead();
  std::vector<std::byte> shifted(bytes.size() + 4);
  AlignedBytes holder(shifted);
  std::memcpy(holder.data() + 4, bytes.data(), bytes.size());
  expectRefused({holder.data() + 4, bytes.size()}, "not 16-byte aligned");
}

TEST_F(PartitionFileTest, RefusesOutOfRangeIndexBehindValidChecksums) {
  AlignedBytes bytes = writeAndRead();
  const PartitionFileHeader h = headerOf(bytes);
  const auto bad = static_cast<uint32_t>(h.vertex_count);
  std::memcpy(bytes.data() + h.indices.offset + 4 * sizeof(uint32_t), &bad, sizeof(bad));
  resign(bytes);
  expectRefused(bytes.span(), "triangle 1 has vertex index " + std::to_string(bad));
}

TEST_F(PartitionFileTest, RefusesClusterOutsideTheTrianglesBehindValidChecksums) {
  AlignedBytes bytes = writeAndRead();
  const PartitionFileHeader h = headerOf(bytes);
  ClusterRecord r;
  std::memcpy(&r, bytes.data() + h.clusters.offset, sizeof(r));
  r.triangle_count = static_cast<uint32_t>(h.triangle_count) + 1;
  std::memcpy(bytes.data() + h.clusters.offset, &r, sizeof(r));
  resign(bytes);
  expectRefused(bytes.span(), "cluster 0 covers triangles");
}

TEST_F(PartitionFileTest, RefusesNonFiniteFloatsBehindValidChecksums) {
  AlignedBytes bytes = writeAndRead();
  const PartitionFileHeader h = headerOf(bytes);
  const float nan = NAN;
  std::memcpy(bytes.data() + h.normals.offset + 3 * sizeof(glm::vec3) + 4, &nan, sizeof(nan));
  resign(bytes);
  expectRefused(bytes.span(), "vertex 3: normal is not finite");
}

TEST_F(PartitionFileTest, RefusesSectionsInconsistentWithCountsBehindValidChecksums) {
  AlignedBytes bytes = writeAndRead();
  PartitionFileHeader h = headerOf(bytes);
  h.vertex_count += 1;
  std::memcpy(bytes.data(), &h, sizeof(h));
  resign(bytes);
  expectRefused(bytes.span(), "positions section");

  bytes = writeAndRead();
  h = headerOf(bytes);
  h.clusters.offset = h.indices.offset;  // overlaps the indices
  std::memcpy(bytes.data(), &h, sizeof(h));
  resign(bytes);
  expectRefused(bytes.span(), "clusters section: offset");

  bytes = writeAndRead();
  h = headerOf(bytes);
  h.indices.offset = ~uint64_t{0} - 15;  // aligned, and offset + size overflows
  std::memcpy(bytes.data(), &h, sizeof(h));
  resign(bytes);
  expectRefused(bytes.span(), "indices section");
}

TEST_F(PartitionFileTest, RefusesInconsistentInfoBehindValidChecksums) {
  AlignedBytes bytes = writeAndRead();
  PartitionFileHeader h = headerOf(bytes);
  h.renderers_in_level = 0;
  std::memcpy(bytes.data(), &h, sizeof(h));
  resign(bytes);
  expectRefused(bytes.span(), "renderers_in_level is 0");

  bytes = writeAndRead();
  h = headerOf(bytes);
  h.level_triangles = h.triangle_count - 1;
  std::memcpy(bytes.data(), &h, sizeof(h));
  resign(bytes);
  expectRefused(bytes.span(), "level_triangles 18 is below the partition's 19 triangles");

  bytes = writeAndRead();
  h = headerOf(bytes);
  h.layout = 7;
  std::memcpy(bytes.data(), &h, sizeof(h));
  resign(bytes);
  expectRefused(bytes.span(), "unknown layout 7");
}

TEST_F(PartitionFileTest, RoundTripsAnEmptyPartition) {
  const std::string file = path("empty.mwpart");
  ASSERT_TRUE(writePartitionFile(file, Partition{}, PartitionInfo{}).ok());
  auto opened = PartitionFile::open(file);
  ASSERT_TRUE(opened.ok()) << opened.error().message();
  EXPECT_TRUE(opened->view().positions.empty());
  EXPECT_TRUE(opened->view().clusters.empty());
}

TEST_F(PartitionFileTest, OpenOfAMissingFileNamesThePath) {
  const std::string file = path("missing.mwpart");
  const auto opened = PartitionFile::open(file);
  ASSERT_FALSE(opened.ok());
  EXPECT_EQ(opened.error().message(), file + ": cannot open: No such file or directory");
}

TEST_F(PartitionFileTest, OpenPrefixesParseErrorsWithThePath) {
  const std::string file = path("short.mwpart");
  std::ofstream(file, std::ios::binary) << "MWPART\r\n";
  const auto opened = PartitionFile::open(file);
  ASSERT_FALSE(opened.ok());
  EXPECT_EQ(opened.error().message(),
            file + ": truncated: file has 8 bytes, less than the 192-byte header");

  std::ofstream(path("empty"), std::ios::binary).flush();
  const auto empty = PartitionFile::open(path("empty"));
  ASSERT_FALSE(empty.ok());
  EXPECT_NE(empty.error().message().find("truncated"), std::string::npos);

  const auto directory = PartitionFile::open(dir_.string());
  ASSERT_FALSE(directory.ok());
  EXPECT_EQ(directory.error().message(), dir_.string() + ": not a regular file");
}

TEST_F(PartitionFileTest, WriterReportsIoErrorsWithThePath) {
  const std::string file = path("no/such/dir/p.mwpart");
  const auto status = writePartitionFile(file, partition_, info_);
  ASSERT_FALSE(status.ok());
  EXPECT_EQ(status.error().message(), file + ": cannot create: No such file or directory");
}

TEST_F(PartitionFileTest, WriterRefusesWhatTheReaderWouldRefuse) {
  const std::string file = path("bad.mwpart");
  Partition bad = partition_;
  bad.mesh.indices[0] = static_cast<uint32_t>(bad.mesh.positions.size());
  EXPECT_FALSE(writePartitionFile(file, bad, info_).ok());

  bad = partition_;
  bad.mesh.positions[0].x = INFINITY;
  EXPECT_FALSE(writePartitionFile(file, bad, info_).ok());

  bad = partition_;
  bad.clusters.back().triangle_count += 1;
  EXPECT_FALSE(writePartitionFile(file, bad, info_).ok());

  bad = partition_;
  bad.mesh.normals.pop_back();
  EXPECT_FALSE(writePartitionFile(file, bad, info_).ok());

  PartitionInfo info = info_;
  info.renderers_in_level = 0;
  EXPECT_FALSE(writePartitionFile(file, partition_, info).ok());
  info = info_;
  info.layout = 2;
  EXPECT_FALSE(writePartitionFile(file, partition_, info).ok());
  info = info_;
  info.level_triangles = 1;
  EXPECT_FALSE(writePartitionFile(file, partition_, info).ok());
  EXPECT_FALSE(fs::exists(file));
}

}  // namespace
}  // namespace metawall::mesh

// Vertex colours through prep's stages: every stage that makes a mesh from a mesh (simplification
// on both paths, the cluster LOD hierarchy and its deal, the flat partitioner, the partition file)
// keeps each colour with its vertex. The colour of a vertex here is a hash of its position, so a
// colour that lands on another vertex is caught wherever positions are kept as they are.
#include <zlib.h>

#include <cmath>
#include <cstdint>
#include <cstdlib>
#include <cstring>
#include <fstream>
#include <iterator>
#include <string>
#include <vector>

#include <fmt/format.h>
#include <gtest/gtest.h>
#include <glm/geometric.hpp>

#include "metawall/mesh/cluster_lod.h"
#include "metawall/mesh/mesh_io.h"
#include "metawall/mesh/partition_file.h"
#include "metawall/mesh/partitioner.h"
#include "metawall/mesh/simplify.h"
#include "metawall/mesh/synthetic.h"
#include "temp_dir.h"

namespace metawall::mesh {
namespace {

using metawall::testing::TempDir;
using metawall::testing::writeFile;

uint32_t positionHash(const glm::vec3& p) {
  uint32_t bits[3];
  std::memcpy(bits, &p, sizeof(bits));
  uint32_t h = 2166136261u;
  for (uint32_t b : bits) {
    for (int k = 0; k < 4; ++k) h = (h ^ ((b >> (8 * k)) & 0xff)) * 16777619u;
  }
  return h;
}

void colourByPosition(TriangleMesh& m) {
  m.colors.resize(m.positions.size());
  for (size_t v = 0; v < m.positions.size(); ++v) m.colors[v] = positionHash(m.positions[v]);
}

void expectColoursMatchPositions(const TriangleMesh& m) {
  ASSERT_EQ(m.colors.size(), m.positions.size());
  size_t wrong = 0;
  for (size_t v = 0; v < m.positions.size(); ++v)
    wrong += m.colors[v] != positionHash(m.positions[v]);
  EXPECT_EQ(wrong, 0u) << "of " << m.positions.size() << " vertices";
}

TriangleMesh engine(uint64_t triangles) {
  auto made = makeSynthetic("engine", triangles, 2);
  EXPECT_TRUE(made.ok()) << made.error().message();
  TriangleMesh m = made ? std::move(*made) : TriangleMesh{};
  computeVertexNormals(m);
  colourByPosition(m);
  return m;
}

// Two copies of `m` side by side, the first all `a`, the second all `b`: separate components.
TriangleMesh twoSurfaces(const TriangleMesh& m, uint32_t a, uint32_t b) {
  TriangleMesh out;
  const Bounds bounds = computeBounds(m);
  const float shift = 1.5f * (bounds.max.x - bounds.min.x) + 1.0f;
  for (int copy = 0; copy < 2; ++copy) {
    const auto base = static_cast<uint32_t>(out.positions.size());
    for (const glm::vec3& p : m.positions)
      out.positions.push_back(p + glm::vec3(copy * shift, 0, 0));
    out.colors.insert(out.colors.end(), m.positions.size(), copy == 0 ? a : b);
    for (uint32_t i : m.indices) out.indices.push_back(base + i);
  }
  computeVertexNormals(out);
  return out;
}

// Every triangle's corners have one colour: no triangle joins the two surfaces.
void expectSurfacesApart(const TriangleMesh& m) {
  ASSERT_EQ(m.colors.size(), m.positions.size());
  size_t mixed = 0;
  for (size_t t = 0; t < m.indices.size(); t += 3) {
    const uint32_t c = m.colors[m.indices[t]];
    mixed += m.colors[m.indices[t + 1]] != c || m.colors[m.indices[t + 2]] != c;
  }
  EXPECT_EQ(mixed, 0u) << "of " << m.triangleCount() << " triangles";
}

TEST(VertexColours, SimplificationKeepsEachColourWithItsVertexOnBothPaths) {
  const TriangleMesh m = engine(20'000);
  for (Simplifier s : {Simplifier::kMeshoptimizer, Simplifier::kOpenMesh}) {
    SCOPED_TRACE(std::string(simplifierName(s)));
    auto lod = simplifyTo(m, 5'000, s);
    ASSERT_TRUE(lod.ok()) << lod.error().message();
    EXPECT_LT(lod->vertexCount(), m.vertexCount());
    expectColoursMatchPositions(*lod);
  }
}

TEST(VertexColours, SimplificationWithoutColoursMakesNone) {
  TriangleMesh m = engine(8'000);
  m.colors.clear();
  for (Simplifier s : {Simplifier::kMeshoptimizer, Simplifier::kOpenMesh}) {
    auto lod = simplifyTo(m, 2'000, s);
    ASSERT_TRUE(lod.ok()) << lod.error().message();
    EXPECT_TRUE(lod->colors.empty());
  }
  m.colors.assign(3, 0u);  // not one per vertex
  auto bad = simplifyTo(m, 2'000, Simplifier::kMeshoptimizer);
  ASSERT_FALSE(bad.ok());
  EXPECT_NE(bad.error().message().find("colours for"), std::string::npos);
}

TEST(VertexColours, SimplificationKeepsTwoSurfacesOfDifferentColoursApart) {
  const TriangleMesh two = twoSurfaces(engine(6'000), 0xff0000ffu, 0xffff0000u);
  for (Simplifier s : {Simplifier::kMeshoptimizer, Simplifier::kOpenMesh}) {
    SCOPED_TRACE(std::string(simplifierName(s)));
    auto lod = simplifyTo(two, two.triangleCount() / 3, s);
    ASSERT_TRUE(lod.ok()) << lod.error().message();
    expectSurfacesApart(*lod);
  }
}

TEST(VertexColours, ClusterHierarchyPartitionsKeepColoursWithTheirVertices) {
  const TriangleMesh m = engine(12'000);
  auto h = buildClusterHierarchy(m, {});
  ASSERT_TRUE(h.ok()) << h.error().message();
  auto parts = dealHierarchy(m, *h, 3);
  ASSERT_TRUE(parts.ok()) << parts.error().message();
  for (const Partition& p : *parts) expectColoursMatchPositions(p.mesh);

  const TriangleMesh two = twoSurfaces(engine(6'000), 0xff0000ffu, 0xffff0000u);
  auto h2 = buildClusterHierarchy(two, {});
  ASSERT_TRUE(h2.ok()) << h2.error().message();
  auto parts2 = dealHierarchy(two, *h2, 2);
  ASSERT_TRUE(parts2.ok()) << parts2.error().message();
  for (const Partition& p : *parts2) expectSurfacesApart(p.mesh);
}

TEST(VertexColours, FlatPartitionsKeepColoursWithTheirVertices) {
  const TriangleMesh m = engine(12'000);
  auto parts = dealPartitions(m, 4, 64);
  ASSERT_TRUE(parts.ok()) << parts.error().message();
  for (const Partition& p : *parts) expectColoursMatchPositions(p.mesh);

  TriangleMesh bad = m;
  bad.colors.pop_back();
  auto refused = dealPartitions(bad, 4, 64);
  ASSERT_FALSE(refused.ok());
  EXPECT_NE(refused.error().message().find("colours for"), std::string::npos);
}

// Reads a whole file into a 16-byte aligned buffer.
struct Aligned {
  explicit Aligned(const std::string& path) {
    std::ifstream in(path, std::ios::binary);
    const std::string s((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
    blocks.resize((s.size() + 15) / 16);
    std::memcpy(blocks.data(), s.data(), s.size());
    size = s.size();
  }
  struct alignas(16) Block {
    std::byte b[16];
  };
  std::vector<Block> blocks;
  size_t size = 0;
  std::byte* data() { return reinterpret_cast<std::byte*>(blocks.data()); }
  std::span<const std::byte> span() const {
    return {reinterpret_cast<const std::byte*>(blocks.data()), size};
  }
  PartitionFileHeader header() const {
    PartitionFileHeader h;
    std::memcpy(&h, blocks.data(), sizeof(h));
    return h;
  }
  void put(const PartitionFileHeader& h0) {
    PartitionFileHeader h = h0;
    h.payload_crc32 = static_cast<uint32_t>(
        crc32_z(0, reinterpret_cast<const Bytef*>(data() + sizeof(h)), size - sizeof(h)));
    h.header_crc32 = static_cast<uint32_t>(crc32_z(0, reinterpret_cast<const Bytef*>(&h),
                                                   offsetof(PartitionFileHeader, header_crc32)));
    std::memcpy(data(), &h, sizeof(h));
  }
};

class PartitionColours : public ::testing::Test {
 protected:
  void SetUp() override {
    auto parts = dealPartitions(engine(2'000), 2, 32);
    ASSERT_TRUE(parts.ok()) << parts.error().message();
    part_ = (*parts)[1];
    info_.renderer_id = 1;
    info_.renderers_in_level = 2;
    info_.level_triangles = 2'000'000;
  }
  std::string write(const Partition& p) {
    const std::string path = dir_.file("p.mwpart");
    auto s = writePartitionFile(path, p, info_);
    EXPECT_TRUE(s.ok()) << s.error().message();
    return path;
  }
  static void expectRefused(std::span<const std::byte> bytes, const std::string& what) {
    auto view = parsePartition(bytes);
    ASSERT_FALSE(view.ok()) << "accepted; expected " << what;
    EXPECT_NE(view.error().message().find(what), std::string::npos) << view.error().message();
  }
  TempDir dir_;
  Partition part_;
  PartitionInfo info_;
};

TEST_F(PartitionColours, RoundTripsColours) {
  auto file = PartitionFile::open(write(part_));
  ASSERT_TRUE(file.ok()) << file.error().message();
  const PartitionView& v = file->view();
  ASSERT_EQ(v.colors.size(), part_.mesh.colors.size());
  EXPECT_TRUE(std::equal(v.colors.begin(), v.colors.end(), part_.mesh.colors.begin()));
  for (size_t i = 0; i < v.positions.size(); ++i) {
    ASSERT_EQ(v.colors[i], positionHash(v.positions[i])) << "vertex " << i;
  }
  Aligned bytes(write(part_));
  const PartitionFileHeader h = bytes.header();
  EXPECT_EQ(h.version, kPartitionFormatVersion);
  EXPECT_EQ(h.flags, kPartitionHasColors);
  EXPECT_EQ(h.colors.size, 4 * h.vertex_count);
  EXPECT_EQ(h.colors.offset % 16, 0u);
  EXPECT_GE(h.colors.offset, h.clusters.offset + h.clusters.size);
}

TEST_F(PartitionColours, WithoutColoursTheFlagIsClearAndTheViewHasNone) {
  part_.mesh.colors.clear();
  Aligned bytes(write(part_));
  const PartitionFileHeader h = bytes.header();
  EXPECT_EQ(h.flags, 0u);
  EXPECT_EQ(h.colors.offset, 0u);
  EXPECT_EQ(h.colors.size, 0u);
  auto view = parsePartition(bytes.span());
  ASSERT_TRUE(view.ok()) << view.error().message();
  EXPECT_TRUE(view->colors.empty());
}

TEST_F(PartitionColours, TheWriterRefusesColoursNotOnePerVertex) {
  part_.mesh.colors.pop_back();
  auto s = writePartitionFile(dir_.file("bad.mwpart"), part_, info_);
  ASSERT_FALSE(s.ok());
  EXPECT_NE(s.error().message().find("colours for"), std::string::npos) << s.error().message();
}

TEST_F(PartitionColours, TheReaderRefusesABadColoursSectionBehindValidChecksums) {
  Aligned bytes(write(part_));
  const PartitionFileHeader good = bytes.header();
  {
    PartitionFileHeader h = good;  // a section the flag does not announce
    h.flags = 0;
    bytes.put(h);
    expectRefused(bytes.span(), "colors section");
  }
  {
    PartitionFileHeader h = good;  // one colour short
    h.colors.size -= 4;
    bytes.put(h);
    expectRefused(bytes.span(), "colors section");
  }
  {
    PartitionFileHeader h = good;  // overlapping the clusters
    h.colors.offset = h.clusters.offset;
    bytes.put(h);
    expectRefused(bytes.span(), "colors section");
  }
  {
    PartitionFileHeader h = good;  // an unknown flag
    h.flags |= 2;
    bytes.put(h);
    expectRefused(bytes.span(), "unknown flags 0x2");
  }
  bytes.put(good);
  EXPECT_TRUE(parsePartition(bytes.span()).ok());
}

// The partition fuzz target's format-4 seeds (tests/fuzz/corpus/partition_file/*_v4.mwpart, with
// a level sample): METAWALL_WRITE_FUZZ_SEEDS=DIR writes them into DIR; otherwise skipped.
TEST(VertexColours, WritesTheFormat4FuzzSeedsWhenAsked) {
  const char* dir = std::getenv("METAWALL_WRITE_FUZZ_SEEDS");
  if (dir == nullptr || *dir == '\0') GTEST_SKIP() << "METAWALL_WRITE_FUZZ_SEEDS is not set";
  TriangleMesh grid;
  const uint32_t n = 6;
  for (uint32_t y = 0; y <= n; ++y) {
    for (uint32_t x = 0; x <= n; ++x) {
      grid.positions.emplace_back(float(x), float(y), 0.05f * float(x * y));
    }
  }
  for (uint32_t y = 0; y < n; ++y) {
    for (uint32_t x = 0; x < n; ++x) {
      const uint32_t v = y * (n + 1) + x;
      grid.indices.insert(grid.indices.end(), {v, v + 1, v + n + 1, v + 1, v + n + 2, v + n + 1});
    }
  }
  computeVertexNormals(grid);
  colourByPosition(grid);
  HierarchyOptions options;
  options.cluster_triangles = 8;
  options.threads = 1;
  auto h = buildClusterHierarchy(grid, options);
  ASSERT_TRUE(h.ok()) << h.error().message();
  auto parts = dealHierarchy(grid, *h, 1);
  ASSERT_TRUE(parts.ok()) << parts.error().message();
  PartitionInfo info;
  info.level_triangles = (*parts)[0].mesh.triangleCount();
  const LevelSample sample = sampleLevel((*parts)[0].clusters, 1, 4);
  ASSERT_TRUE(
      writePartitionFile(std::string(dir) + "/small_v4.mwpart", (*parts)[0], info, sample).ok());
  Partition plain = (*parts)[0];
  plain.mesh.colors.clear();
  ASSERT_TRUE(
      writePartitionFile(std::string(dir) + "/small_v4_no_colours.mwpart", plain, info).ok());
  info.level_triangles = 0;
  ASSERT_TRUE(writePartitionFile(std::string(dir) + "/empty_v4.mwpart", Partition{}, info).ok());
}

TEST(VertexColours, ReadsPlyVertexColoursAsBytesAndFloats) {
  TempDir dir;
  const std::string bytes_ply =
      writeFile(dir.file("c.ply"),
                "ply\nformat ascii 1.0\nelement vertex 3\n"
                "property float x\nproperty float y\nproperty float z\n"
                "property uchar red\nproperty uchar green\n"
                "property uchar blue\nproperty uchar alpha\n"
                "element face 1\nproperty list uchar int vertex_indices\n"
                "end_header\n"
                "0 0 0 255 0 0 255\n1 0 0 0 255 0 128\n0 1 0 16 32 48 255\n"
                "3 0 1 2\n");
  auto m = readMeshFile(bytes_ply);
  ASSERT_TRUE(m.ok()) << m.error().message();
  EXPECT_EQ(m->colors, (std::vector<uint32_t>{0xff0000ffu, 0x8000ff00u, 0xff302010u}));

  const std::string rgb_ply = writeFile(dir.file("rgb.ply"),
                                        "ply\nformat ascii 1.0\nelement vertex 3\n"
                                        "property float x\nproperty float y\nproperty float z\n"
                                        "property uchar red\nproperty uchar green\n"
                                        "property uchar blue\n"
                                        "element face 1\nproperty list uchar int vertex_indices\n"
                                        "end_header\n"
                                        "0 0 0 255 0 0\n1 0 0 0 255 0\n0 1 0 0 0 255\n3 0 1 2\n");
  auto rgb = readMeshFile(rgb_ply);
  ASSERT_TRUE(rgb.ok()) << rgb.error().message();
  EXPECT_EQ(rgb->colors, (std::vector<uint32_t>{0xff0000ffu, 0xff00ff00u, 0xffff0000u}));

  const std::string plain = writeFile(dir.file("plain.ply"),
                                      "ply\nformat ascii 1.0\nelement vertex 3\n"
                                      "property float x\nproperty float y\nproperty float z\n"
                                      "element face 1\nproperty list uchar int vertex_indices\n"
                                      "end_header\n0 0 0\n1 0 0\n0 1 0\n3 0 1 2\n");
  auto none = readMeshFile(plain);
  ASSERT_TRUE(none.ok()) << none.error().message();
  EXPECT_TRUE(none->colors.empty());
}

}  // namespace
}  // namespace metawall::mesh

// Tests of mergeDealtPartitions (partition_merge.h): a level's hierarchy dealt over n renderers
// and merged back is the level dealt to one renderer, cluster for cluster and triangle for
// triangle; and every malformed set of parts is refused with a message naming the values.
#include "metawall/mesh/partition_merge.h"

#include <sys/mman.h>

#include <cstring>
#include <string>
#include <vector>

#include <gtest/gtest.h>

#include "metawall/mesh/cluster_lod.h"
#include "metawall/mesh/synthetic.h"

namespace metawall::mesh {
namespace {

// A small closed surface with normals, and its hierarchy in clusters of 32 (so that even a
// small mesh has clusters enough for 7 renderers at several depths).
const TriangleMesh& engine() {
  static const TriangleMesh mesh = [] {
    auto m = makeSynthetic("engine", 6000, 2);
    EXPECT_TRUE(m.ok()) << m.error().message();
    TriangleMesh out = m ? std::move(*m) : TriangleMesh{};
    computeVertexNormals(out);
    return out;
  }();
  return mesh;
}

const ClusterHierarchy& hierarchy() {
  static const ClusterHierarchy h = [] {
    HierarchyOptions options;
    options.cluster_triangles = 32;
    auto r = buildClusterHierarchy(engine(), options);
    EXPECT_TRUE(r.ok()) << r.error().message();
    return r ? std::move(*r) : ClusterHierarchy{};
  }();
  return h;
}

// A Partition as a renderer sees it (records and spans into it), with the info prep writes.
struct PartView {
  std::vector<ClusterRecord> records;
  PartitionView view;
};

std::vector<PartView> viewsOf(const std::vector<Partition>& parts) {
  std::vector<PartView> out(parts.size());
  for (size_t j = 0; j < parts.size(); ++j) {
    const Partition& p = parts[j];
    for (const Cluster& c : p.clusters) out[j].records.push_back(toClusterRecord(c));
    PartitionView& v = out[j].view;
    v.info.wall_fingerprint = 0x1234;
    v.info.layout = kLayoutFoveated;
    v.info.level = 2;
    v.info.renderer_id = 5 + static_cast<uint32_t>(j);
    v.info.renderers_in_level = static_cast<uint32_t>(parts.size());
    v.info.level_triangles = engine().triangleCount();
    v.positions = p.mesh.positions;
    v.normals = p.mesh.normals;
    v.indices = p.mesh.indices;
    v.clusters = out[j].records;
    v.colors = p.mesh.colors;
  }
  return out;
}

std::vector<PartitionView> plain(const std::vector<PartView>& parts) {
  std::vector<PartitionView> v;
  for (const PartView& p : parts) v.push_back(p.view);
  return v;
}

// The record without its first_triangle (which follows the partition's own triangles).
ClusterRecord placeless(ClusterRecord c) {
  c.first_triangle = 0;
  return c;
}

// `whole` (a deal to one renderer) dealt again to n renderers by the rule partition_merge.h
// assumes: cluster g to renderer g mod n, each partition's vertices compacted in order of first
// use. Independent of dealHierarchy, so that the merge's own bookkeeping is tested whatever rule
// prep deals by.
std::vector<Partition> roundRobin(const Partition& whole, uint32_t n) {
  std::vector<Partition> parts(n);
  std::vector<std::vector<uint32_t>> local(n,
                                           std::vector<uint32_t>(whole.mesh.positions.size(), ~0u));
  for (size_t g = 0; g < whole.clusters.size(); ++g) {
    Partition& p = parts[g % n];
    Cluster c = whole.clusters[g];
    const uint32_t first = c.first_triangle;
    c.first_triangle = static_cast<uint32_t>(p.mesh.indices.size() / 3);
    for (size_t i = size_t{3} * first; i < size_t{3} * (first + c.triangle_count); ++i) {
      const uint32_t v = whole.mesh.indices[i];
      uint32_t& l = local[g % n][v];
      if (l == ~0u) {
        l = static_cast<uint32_t>(p.mesh.positions.size());
        p.mesh.positions.push_back(whole.mesh.positions[v]);
        p.mesh.normals.push_back(whole.mesh.normals[v]);
      }
      p.mesh.indices.push_back(l);
    }
    p.clusters.push_back(c);
  }
  return parts;
}

// The merge of `parts` holds `whole`'s clusters in the same order, with the same triangles
// (corner positions and normals) and the same records but for first_triangle.
void expectMergeIsWhole(const std::vector<Partition>& parts, const Partition& whole) {
  const std::vector<Partition> whole_parts{whole};  // the views point into it
  const std::vector<PartView> reference = viewsOf(whole_parts);
  const std::vector<PartView> dealt = viewsOf(parts);
  const std::vector<PartitionView> views = plain(dealt);
  auto merged = mergeDealtPartitions(views);
  ASSERT_TRUE(merged.ok()) << merged.error().message();

  const PartitionView& want = reference[0].view;
  const PartitionView got = merged->view();
  EXPECT_EQ(got.info.renderer_id, 0u);
  EXPECT_EQ(got.info.renderers_in_level, 1u);
  EXPECT_EQ(got.info.level, 2u);
  EXPECT_EQ(got.info.wall_fingerprint, 0x1234u);
  EXPECT_EQ(got.info.level_triangles, engine().triangleCount());
  EXPECT_EQ(got.payload_crc32, 0u);
  EXPECT_TRUE(got.colors.empty());
  size_t vertices = 0;
  for (const PartitionView& v : views) vertices += v.positions.size();
  EXPECT_EQ(got.positions.size(), vertices);
  EXPECT_EQ(got.normals.size(), vertices);
  ASSERT_EQ(got.triangleCount(), want.triangleCount());
  ASSERT_EQ(got.clusters.size(), want.clusters.size());
  ASSERT_GT(got.clusters.size(), 7u * 3);  // several rounds of the deal at 7
  uint32_t next_triangle = 0;
  for (size_t g = 0; g < got.clusters.size(); ++g) {
    const ClusterRecord& a = got.clusters[g];
    const ClusterRecord& b = want.clusters[g];
    ASSERT_EQ(a.first_triangle, next_triangle) << "cluster " << g;
    next_triangle += a.triangle_count;
    // Every field but first_triangle: depth, LOD bounds and culling bounds, bit for bit.
    const ClusterRecord pa = placeless(a), pb = placeless(b);
    ASSERT_EQ(std::memcmp(&pa, &pb, sizeof(ClusterRecord)), 0) << "cluster " << g;
    for (uint32_t t = 0; t < a.triangle_count; ++t) {
      for (uint32_t k = 0; k < 3; ++k) {
        const glm::vec3 pg = got.positions[got.indices[3 * (a.first_triangle + t) + k]];
        const glm::vec3 pw = want.positions[want.indices[3 * (b.first_triangle + t) + k]];
        ASSERT_EQ(pg, pw) << "cluster " << g << " triangle " << t << " corner " << k;
        const glm::vec3 ng = got.normals[got.indices[3 * (a.first_triangle + t) + k]];
        const glm::vec3 nw = want.normals[want.indices[3 * (b.first_triangle + t) + k]];
        ASSERT_EQ(ng, nw) << "cluster " << g << " triangle " << t << " corner " << k;
      }
    }
  }
  EXPECT_EQ(next_triangle, got.triangleCount());
}

class MergeDealt : public ::testing::TestWithParam<uint32_t> {};

// What metawall-prep writes: dealHierarchy's partitions for n renderers, merged, are its
// partition for one renderer.
TEST_P(MergeDealt, TheMergedDealIsTheDealToOneRenderer) {
  const uint32_t n = GetParam();
  auto one = dealHierarchy(engine(), hierarchy(), 1);
  auto many = dealHierarchy(engine(), hierarchy(), n);
  ASSERT_TRUE(one.ok()) << one.error().message();
  ASSERT_TRUE(many.ok()) << many.error().message();
  // The rule the merge relies on, checked first for a clear message: renderer j holds clusters
  // j, j + n, j + 2n, ... of the deal order (the order of the deal to one renderer).
  const std::vector<Partition> rule = roundRobin((*one)[0], n);
  for (uint32_t j = 0; j < n; ++j) {
    std::vector<uint32_t> got, want;
    for (const Cluster& c : (*many)[j].clusters) got.push_back(c.triangle_count);
    for (const Cluster& c : rule[j].clusters) want.push_back(c.triangle_count);
    ASSERT_EQ(got, want) << "dealHierarchy did not deal cluster g of the deal order to renderer "
                            "g mod "
                         << n << ": renderer " << j << "'s clusters differ";
  }
  expectMergeIsWhole(*many, (*one)[0]);
}

// The merge's bookkeeping (rebased indices, round-robin order, first_triangle) on parts dealt
// g mod n by the test itself.
TEST_P(MergeDealt, TheMergedRoundRobinDealIsTheWhole) {
  const uint32_t n = GetParam();
  auto one = dealHierarchy(engine(), hierarchy(), 1);
  ASSERT_TRUE(one.ok()) << one.error().message();
  expectMergeIsWhole(roundRobin((*one)[0], n), (*one)[0]);
}

INSTANTIATE_TEST_SUITE_P(Renderers, MergeDealt, ::testing::Values(1u, 3u, 7u),
                         [](const auto& param_info) {
                           return "n" + std::to_string(param_info.param);
                         });

TEST(MergeDealt, ColoursFollowTheirVertices) {
  TriangleMesh coloured = engine();
  coloured.colors.resize(coloured.positions.size());
  for (size_t v = 0; v < coloured.colors.size(); ++v)
    coloured.colors[v] = static_cast<uint32_t>(v * 2654435761u) | 0xFF000000u;
  auto many = dealHierarchy(coloured, hierarchy(), 3);
  ASSERT_TRUE(many.ok()) << many.error().message();
  const std::vector<PartView> parts = viewsOf(*many);
  const std::vector<PartitionView> views = plain(parts);
  auto merged = mergeDealtPartitions(views);
  ASSERT_TRUE(merged.ok()) << merged.error().message();
  ASSERT_EQ(merged->colors.size(), merged->positions.size());
  size_t offset = 0;
  for (const PartitionView& v : views) {
    for (size_t i = 0; i < v.positions.size(); ++i) {
      ASSERT_EQ(merged->positions[offset + i], v.positions[i]);
      ASSERT_EQ(merged->colors[offset + i], v.colors[i]);
    }
    offset += v.positions.size();
  }
}

// The error of merging `views`, or "" when it succeeds.
std::string mergeError(const std::vector<PartitionView>& views) {
  auto merged = mergeDealtPartitions(views);
  return merged ? std::string() : merged.error().message();
}

TEST(MergeDealt, RefusesPartsThatAreNotOneLevelsDeal) {
  auto many = dealHierarchy(engine(), hierarchy(), 3);
  ASSERT_TRUE(many.ok()) << many.error().message();
  const std::vector<PartView> parts = viewsOf(*many);
  const std::vector<PartitionView> good = plain(parts);
  ASSERT_EQ(mergeError(good), "");

  EXPECT_NE(mergeError({}).find("no partitions"), std::string::npos);
  auto with = [&](auto change) {
    std::vector<PartitionView> v = good;
    change(v[2]);
    return mergeError(v);
  };
  EXPECT_EQ(with([](PartitionView& v) { v.info.layout = kLayoutFullres; }),
            "mergeDealtPartitions: part 2 has layout 1, part 0 layout 0");
  EXPECT_EQ(with([](PartitionView& v) { v.info.level = 3; }),
            "mergeDealtPartitions: part 2 is of level 3, part 0 of level 2");
  EXPECT_EQ(with([](PartitionView& v) { v.info.wall_fingerprint = 0xabcd; }),
            "mergeDealtPartitions: part 2 was made for wall 0x000000000000abcd, part 0 for wall "
            "0x0000000000001234");
  EXPECT_EQ(with([](PartitionView& v) { v.info.level_triangles += 1; }),
            "mergeDealtPartitions: part 2 has level_triangles " +
                std::to_string(engine().triangleCount() + 1) + ", part 0 level_triangles " +
                std::to_string(engine().triangleCount()));
  EXPECT_EQ(with([](PartitionView& v) { v.info.renderers_in_level = 4; }),
            "mergeDealtPartitions: part 2 is one of 4 renderers of its level, but 3 parts were "
            "given");
  // Two of three parts given: each says it is one of 3.
  EXPECT_EQ(mergeError({good[0], good[1]}),
            "mergeDealtPartitions: part 0 is one of 3 renderers of its level, but 2 parts were "
            "given");
  const std::vector<uint32_t> colours(good[2].positions.size(), 0xFFFFFFFFu);
  EXPECT_EQ(with([&](PartitionView& v) { v.colors = colours; }),
            "mergeDealtPartitions: part 0 has no colours but part 2 has");
  {
    std::vector<PartitionView> v = good;
    const std::vector<uint32_t> c0(v[0].positions.size(), 0xFFFFFFFFu);
    v[0].colors = c0;
    EXPECT_EQ(mergeError(v), "mergeDealtPartitions: part 0 has colours but part 1 has none");
  }
  std::vector<ClusterRecord> outside(parts[2].records);
  outside.back().triangle_count += 1;
  const ClusterRecord& last = outside.back();
  EXPECT_EQ(with([&](PartitionView& v) { v.clusters = outside; }),
            "mergeDealtPartitions: part 2 cluster " + std::to_string(outside.size() - 1) +
                " (triangles " + std::to_string(last.first_triangle) + ".." +
                std::to_string(last.first_triangle + last.triangle_count) + ") lies outside its " +
                std::to_string(good[2].triangleCount()) + " triangles");
}

// 2^32 or more vertices or triangles in all: 17 parts of 2^28 each, their spans over one
// reserved, never touched (PROT_NONE) region, since the sizes are refused before anything is
// read.
TEST(MergeDealt, RefusesMoreThan32BitsOfVerticesOrTriangles) {
  constexpr size_t kEach = size_t{1} << 28;
  constexpr size_t kParts = 17;
  const size_t bytes = kEach * sizeof(glm::vec3);  // 3 GiB, also 3 u32 per triangle
  void* region =
      mmap(nullptr, bytes, PROT_NONE, MAP_PRIVATE | MAP_ANONYMOUS | MAP_NORESERVE, -1, 0);
  ASSERT_NE(region, MAP_FAILED) << "cannot reserve " << bytes << " bytes of address space";
  const std::span<const glm::vec3> huge_vertices(static_cast<const glm::vec3*>(region), kEach);
  const std::span<const uint32_t> huge_indices(static_cast<const uint32_t*>(region), 3 * kEach);
  const ClusterRecord all_triangles = [&] {
    ClusterRecord c{};
    c.triangle_count = static_cast<uint32_t>(kEach);
    return c;
  }();
  std::vector<PartitionView> views(kParts);
  for (PartitionView& v : views) {
    v.info.renderers_in_level = kParts;
    v.positions = huge_vertices;
    v.normals = huge_vertices;
  }
  EXPECT_EQ(mergeError(views), "mergeDealtPartitions: " + std::to_string(kParts * kEach) +
                                   " vertices in all, 2^32 or more do not fit 32-bit indices");
  for (PartitionView& v : views) {
    v.positions = {};
    v.normals = {};
    v.indices = huge_indices;
    v.clusters = std::span(&all_triangles, 1);
  }
  EXPECT_EQ(mergeError(views), "mergeDealtPartitions: " + std::to_string(kParts * kEach) +
                                   " triangles in all, 2^32 or more do not fit 32-bit ranges");
  munmap(region, bytes);
}

}  // namespace
}  // namespace metawall::mesh

#include "metawall/mesh/partition_merge.h"

#include <algorithm>
#include <cstddef>
#include <iterator>
#include <limits>

#include <fmt/format.h>

namespace metawall::mesh {

PartitionView MergedPartition::view() const {
  PartitionView v;
  v.info = info;
  v.positions = positions;
  v.normals = normals;
  v.indices = indices;
  v.clusters = clusters;
  v.colors = colors;
  v.level_sample = level_sample;
  v.sample_weight = sample_weight;
  v.payload_crc32 = 0;
  return v;
}

core::Result<MergedPartition> mergeDealtPartitions(std::span<const PartitionView> parts) {
  using core::Error;
  if (parts.empty()) return Error("mergeDealtPartitions: no partitions to merge");
  const size_t n = parts.size();
  const PartitionInfo& first = parts[0].info;
  const bool colours = !parts[0].colors.empty();
  constexpr uint64_t kMax32 = std::numeric_limits<uint32_t>::max();
  uint64_t vertices = 0, triangles = 0;
  size_t cluster_count = 0, most_clusters = 0;
  for (size_t j = 0; j < n; ++j) {
    const PartitionInfo& info = parts[j].info;
    if (info.layout != first.layout)
      return Error(fmt::format("mergeDealtPartitions: part {} has layout {}, part 0 layout {}", j,
                               info.layout, first.layout));
    if (info.level != first.level)
      return Error(fmt::format("mergeDealtPartitions: part {} is of level {}, part 0 of level {}",
                               j, info.level, first.level));
    if (info.wall_fingerprint != first.wall_fingerprint)
      return Error(fmt::format(
          "mergeDealtPartitions: part {} was made for wall {:#018x}, part 0 for wall {:#018x}", j,
          info.wall_fingerprint, first.wall_fingerprint));
    if (info.level_triangles != first.level_triangles)
      return Error(fmt::format(
          "mergeDealtPartitions: part {} has level_triangles {}, part 0 level_triangles {}", j,
          info.level_triangles, first.level_triangles));
    if (info.renderers_in_level != n)
      return Error(
          fmt::format("mergeDealtPartitions: part {} is one of {} renderers of its level, but {} "
                      "parts were given",
                      j, info.renderers_in_level, n));
    if (parts[j].colors.empty() == colours)
      return Error(fmt::format("mergeDealtPartitions: part 0 {} colours but part {} {}",
                               colours ? "has" : "has no", j, colours ? "has none" : "has"));
    const uint64_t part_triangles = parts[j].triangleCount();
    for (size_t m = 0; m < parts[j].clusters.size(); ++m) {
      const ClusterRecord& c = parts[j].clusters[m];
      if (uint64_t{c.first_triangle} + c.triangle_count > part_triangles)
        return Error(fmt::format(
            "mergeDealtPartitions: part {} cluster {} (triangles {}..{}) lies outside its {} "
            "triangles",
            j, m, c.first_triangle, uint64_t{c.first_triangle} + c.triangle_count, part_triangles));
      triangles += c.triangle_count;
    }
    vertices += parts[j].positions.size();
    cluster_count += parts[j].clusters.size();
    most_clusters = std::max(most_clusters, parts[j].clusters.size());
  }
  if (vertices > kMax32)
    return Error(fmt::format(
        "mergeDealtPartitions: {} vertices in all, 2^32 or more do not fit 32-bit indices",
        vertices));
  if (triangles > kMax32)
    return Error(fmt::format(
        "mergeDealtPartitions: {} triangles in all, 2^32 or more do not fit 32-bit ranges",
        triangles));

  MergedPartition out;
  out.info = first;
  out.info.renderer_id = 0;
  out.info.renderers_in_level = 1;
  out.positions.reserve(vertices);
  out.normals.reserve(vertices);
  if (colours) out.colors.reserve(vertices);
  std::vector<uint32_t> offsets(n);
  for (size_t j = 0; j < n; ++j) {
    offsets[j] = static_cast<uint32_t>(out.positions.size());
    out.positions.insert(out.positions.end(), parts[j].positions.begin(), parts[j].positions.end());
    out.normals.insert(out.normals.end(), parts[j].normals.begin(), parts[j].normals.end());
    out.colors.insert(out.colors.end(), parts[j].colors.begin(), parts[j].colors.end());
  }
  // Round robin over the parts: partition j's m-th cluster is the level's cluster m·n + j; a
  // part with fewer clusters (the last round of the deal) is passed over once it runs out.
  out.indices.reserve(3 * triangles);
  out.clusters.reserve(cluster_count);
  for (size_t m = 0; m < most_clusters; ++m) {
    for (size_t j = 0; j < n; ++j) {
      if (m >= parts[j].clusters.size()) continue;
      ClusterRecord c = parts[j].clusters[m];
      const auto first_triangle = static_cast<uint32_t>(out.indices.size() / 3);
      const auto from = parts[j].indices.begin() + 3 * static_cast<ptrdiff_t>(c.first_triangle);
      const uint32_t offset = offsets[j];
      std::transform(from, from + 3 * static_cast<ptrdiff_t>(c.triangle_count),
                     std::back_inserter(out.indices), [offset](uint32_t v) { return v + offset; });
      c.first_triangle = first_triangle;
      out.clusters.push_back(c);
    }
  }
  // The level sample is the level's, the same in every part (and its weight does not depend on
  // how the level is dealt).
  out.level_sample.assign(parts[0].level_sample.begin(), parts[0].level_sample.end());
  out.sample_weight = parts[0].sample_weight;
  return out;
}

}  // namespace metawall::mesh

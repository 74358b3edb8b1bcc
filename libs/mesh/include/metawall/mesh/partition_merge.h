// Merging a level's dealt partitions back into the whole level, in deal order (several viewers at
// one wall: a renderer may be asked to draw any level's share at run time, so it holds the whole
// level and re-deals it to whatever count the frame needs; partition_renderer.h,
// ViewRequest::deal_count).
//
// metawall-prep deals each level's cluster hierarchy over the level's n renderers
// (dealHierarchy): the clusters in deal order (depth-major, Morton order within a depth, the
// count carrying on from one depth to the next), cluster g going to renderer g mod n. Partition
// j's m-th cluster therefore has the global deal index g = m·n + j, and reading the parts round
// robin (cluster 0 of part 0, cluster 0 of part 1, ..., cluster 1 of part 0, ...) gives the
// clusters back in deal order: clusters[g] of the merge is the level's g-th cluster, so the
// clusters i with i mod k == r of the merge are exactly renderer r-of-k's share of a deal to k.
#pragma once

#include <cstdint>
#include <span>
#include <vector>

#include <glm/vec3.hpp>

#include "metawall/core/result.h"
#include "metawall/mesh/partition_file.h"

namespace metawall::mesh {

// A whole level of a data set, merged from its renderers' partitions. Owns its arrays; view()
// points into them (valid while this object lives and is not modified; a move keeps the
// vectors' buffers, so a view taken before a move stays valid, but take it anew to be safe).
struct MergedPartition {
  // The parts' info with renderer_id 0 and renderers_in_level 1 (the level as one partition).
  PartitionInfo info;
  // Every part's vertices in turn (part 0's first).
  std::vector<glm::vec3> positions, normals;
  // 3 per triangle, cluster after cluster in deal order, rebased onto `positions`.
  std::vector<uint32_t> indices;
  // In global deal order: clusters[g] is the level's g-th cluster; first_triangle follows the
  // merged triangles, every other field is the part's record unchanged.
  std::vector<ClusterRecord> clusters;
  // One RGBA8 per vertex, or empty when the parts have no colours.
  std::vector<uint32_t> colors;
  // Part 0's level sample and its weight (every part of a level holds the same).
  std::vector<ClusterRecord> level_sample;
  uint32_t sample_weight = 0;

  // The merge as a PartitionView (payload_crc32 0: it was never a file).
  PartitionView view() const;
};

// Merges parts[j], renderer j-of-n's partition of one level (n = parts.size(), in renderer order
// within the level), into the whole level in deal order (see the top of this file). The parts
// are only read; their data may be freed once this returns. Triangles that no cluster covers are
// not copied (a partition's clusters cover its triangles exactly once).
// Errors, naming the values: no parts; parts that differ in layout, level, wall_fingerprint or
// level_triangles; a part whose renderers_in_level is not n; some parts with colours and some
// without; a cluster outside its part's triangles; 2^32 or more vertices or triangles in all
// (indices and first_triangle are 32-bit). Throws std::bad_alloc when memory runs out.
core::Result<MergedPartition> mergeDealtPartitions(std::span<const PartitionView> parts);

}  // namespace metawall::mesh

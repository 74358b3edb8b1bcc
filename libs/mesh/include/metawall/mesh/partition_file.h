// The partition file: one renderer's Partition on disk, written by metawall-prep and opened by
// metawall-renderd with one mmap, read in place without a copy. Versioned and checksummed, and
// every field is checked before the renderer trusts it: the file comes from disk, so nothing in
// it may trip an assert or cause an out-of-bounds read.
//
// Layout (version 4, little-endian; this build supports only little-endian hosts):
//   [0, 192)        PartitionFileHeader
//   positions       vertex_count × float3 (12 bytes)        } each section starts at an offset
//   normals         vertex_count × float3                   } that is a multiple of 16, in this
//   indices         3 × triangle_count × u32                } order; gaps between sections are
//   clusters        cluster_count × ClusterRecord (120 bytes)} zero padding
//   colors          vertex_count × u32 RGBA8 (0xAABBGGRR), only with kPartitionHasColors; without
//                   it the section is {0, 0}
//   level_sample    ClusterRecords sampled evenly from the whole level (LevelSample), the same
//                   in every renderer's file of the level; {0, 0} without a sample
// The payload CRC32 (zlib) covers [header_size, file_size), padding included; the header CRC32
// covers the header up to its own field. So any single changed byte is detected.
#pragma once

#include <cstddef>
#include <cstdint>
#include <span>
#include <string>
#include <vector>

#include <glm/vec3.hpp>

#include "metawall/core/result.h"
#include "metawall/mesh/partitioner.h"

namespace metawall::mesh {

inline constexpr char kPartitionMagic[8] = {'M', 'W', 'P', 'A', 'R', 'T', '\r', '\n'};
// Version 2 added the cluster LOD hierarchy to every cluster record, version 3 the optional
// per-vertex colours (and the header's colors section), version 4 the level sample (and the
// header's level_sample section and sample_weight); version 1 to 3 files are refused with a
// message that says to run metawall-prep again.
inline constexpr uint32_t kPartitionFormatVersion = 4;
// PartitionFileHeader::flags: the file has a colors section (one RGBA8 per vertex).
inline constexpr uint32_t kPartitionHasColors = 1u << 0;
// Every section offset is a multiple of this, and parsePartition requires the buffer itself to be
// aligned to it (mmap, operator new and malloc on 64-bit Linux all are).
inline constexpr size_t kPartitionAlignment = 16;

// PartitionInfo::layout values: the foveated data set, or the full-resolution baseline.
inline constexpr uint32_t kLayoutFoveated = 0;
inline constexpr uint32_t kLayoutFullres = 1;

// What the renderer needs to know about the partition besides its geometry.
struct PartitionInfo {
  uint64_t wall_fingerprint = 0;    // identifies the wall the data set was made for; the renderer
                                    // refuses a partition made for another wall
  uint32_t layout = 0;              // kLayoutFoveated or kLayoutFullres
  uint32_t level = 0;               // pyramid level, 0 = fovea
  uint32_t renderer_id = 0;         // the renderer that owns it (metawall-renderd --id)
  uint32_t renderers_in_level = 1;  // renderers sharing the level's LOD, >= 1
  uint64_t level_triangles = 0;     // triangles of the whole LOD of the level, >= this partition's

  friend bool operator==(const PartitionInfo&, const PartitionInfo&) = default;
};

// One Cluster as stored in the file: exact on-disk layout (120 bytes, 4-byte aligned, no padding
// bytes), read in place. Fields mean what Cluster's do.
struct ClusterRecord {
  uint32_t first_triangle;
  uint32_t triangle_count;
  glm::vec3 bounds_min;
  glm::vec3 bounds_max;
  glm::vec3 sphere_center;
  float sphere_radius;
  glm::vec3 cone_apex;
  glm::vec3 cone_axis;
  float cone_cutoff;
  uint32_t depth;
  glm::vec3 self_center;  // Cluster::self and Cluster::parent (LodBound)
  float self_radius;
  float self_error;
  glm::vec3 parent_center;
  float parent_radius;
  float parent_error;
};
static_assert(sizeof(glm::vec3) == 12 && alignof(glm::vec3) == 4, "float3 on disk is 12 bytes");
static_assert(sizeof(ClusterRecord) == 120 && alignof(ClusterRecord) == 4);

// The record of `cluster` as the file stores it.
ClusterRecord toClusterRecord(const Cluster& cluster);

// A sample of a whole level's clusters that every renderer of the level holds alike, so that all
// of them can estimate the level's cut from it and agree on the estimate (the triangle budget,
// partition_renderer.h). metawall-prep takes every m-th cluster of the level's first renderer's
// share: with the deal of cluster g to renderer g mod n, that is every (m·n)-th cluster of the
// level in deal order, so every depth is sampled evenly and each record stands for weight = m·n
// clusters of the level. The records are that renderer's (first_triangle counts in its file, not
// in this one; nothing here reads it). Empty (weight 0): no sample.
struct LevelSample {
  std::vector<ClusterRecord> clusters;
  uint32_t weight = 0;
};

// The sample of at most max_records records of the level whose first renderer's share has
// `first_share` clusters, out of renderers_in_level renderers: every m-th of first_share, m the
// smallest that gives at most max_records (weight m·renderers_in_level). Empty for an empty share.
LevelSample sampleLevel(std::span<const Cluster> first_share, uint32_t renderers_in_level,
                        size_t max_records = 4096);

// A byte range of the file: [offset, offset + size), offsets from the start of the file.
struct PartitionSection {
  uint64_t offset;
  uint64_t size;
};

// The fixed header at the start of every partition file: exact on-disk layout (192 bytes).
// Read with memcpy; exposed for tools and tests that inspect or patch files.
struct PartitionFileHeader {
  char magic[8];                // kPartitionMagic
  uint32_t version;             // kPartitionFormatVersion
  uint32_t header_size;         // sizeof(PartitionFileHeader)
  uint32_t flags;               // kPartitionHasColors or 0; no other bit is defined
  uint32_t layout;              // PartitionInfo::layout
  uint64_t wall_fingerprint;    // PartitionInfo::wall_fingerprint
  uint32_t level;               // PartitionInfo::level
  uint32_t renderer_id;         // PartitionInfo::renderer_id
  uint32_t renderers_in_level;  // PartitionInfo::renderers_in_level
  uint32_t sample_weight;       // LevelSample::weight: 0 exactly when level_sample is {0, 0}
  uint64_t level_triangles;     // PartitionInfo::level_triangles
  uint64_t triangle_count;
  uint64_t vertex_count;
  uint64_t cluster_count;
  PartitionSection positions;
  PartitionSection normals;
  PartitionSection indices;
  PartitionSection clusters;
  PartitionSection colors;        // {0, 0} unless flags has kPartitionHasColors
  PartitionSection level_sample;  // LevelSample::clusters, after the colours; {0, 0}: none
  uint64_t file_size;             // bytes of the whole file
  uint32_t payload_crc32;         // zlib crc32 of bytes [header_size, file_size)
  uint32_t header_crc32;  // zlib crc32 of bytes [0, offsetof(PartitionFileHeader, header_crc32))
};
static_assert(sizeof(PartitionFileHeader) == 192);

// Writes `partition` and `info` as a partition file at `path`, replacing any file there. The
// caller writes into a temporary directory and renames the directory when every file is
// complete; this function does not fsync. Refuses (and writes nothing) a partition that
// parsePartition would refuse: normals (or colours, when present) not one per vertex, an index
// count not a multiple of 3, an index >= vertex count, a cluster range outside the triangles, a
// non-finite float, or info with renderers_in_level 0, an unknown layout or level_triangles below
// the partition's triangle count, or a sample with a non-finite bound, an error that shrinks
// towards the root or a weight of 0 with records (or records without a weight). I/O errors name
// the path and the errno text; a failed write may leave a partial file behind.
core::Status writePartitionFile(const std::string& path, const Partition& partition,
                                const PartitionInfo& info, const LevelSample& sample = {});

// A validated partition, read in place: every span points into the buffer given to
// parsePartition (or the mapping of a PartitionFile) and is valid as long as that is.
// positions.size() == normals.size() == vertex count, indices.size() == 3 × triangle count.
struct PartitionView {
  PartitionInfo info;
  std::span<const glm::vec3> positions, normals;  // model units
  std::span<const uint32_t> indices;              // 3 per triangle, each < positions.size()
  std::span<const ClusterRecord> clusters;        // ranges inside the triangles
  std::span<const uint32_t> colors;  // one RGBA8 (0xAABBGGRR) per vertex, or empty: no colours
  // The level sample (LevelSample; its first_triangle fields are not this file's): empty, with
  // sample_weight 0, when the file has none.
  std::span<const ClusterRecord> level_sample;
  uint32_t sample_weight = 0;
  uint32_t payload_crc32 = 0;  // the header's payload CRC32, verified; manifests record it

  size_t triangleCount() const { return indices.size() / 3; }
};

// Validates `bytes` as a partition file and returns a view into it (no copy; `bytes` must outlive
// the view). Checks, in this order: the buffer is aligned to kPartitionAlignment; magic; version
// ("partition format version 1 ... run metawall-prep again", the same for 2); the size holds a
// header; header size and header CRC; the file size the header states equals bytes.size()
// ("truncated: header says 1234 bytes, file has 1000"); no flag but kPartitionHasColors is set;
// info is consistent; every section lies inside the buffer after the
// header, is 16-byte aligned, in order, and its size matches its count (the colors section {0, 0}
// without the flag, vertex_count u32 after the clusters with it; the level sample after those,
// whole records, {0, 0} exactly when sample_weight is 0);
// the payload CRC; every index < vertex count; every cluster range lies inside the triangles; every
// float is finite; errors grow towards the root (the sample's too). The error says which check
// failed and with which values. Reads every byte once or twice; never reads outside `bytes`;
// thread-safe.
core::Result<PartitionView> parsePartition(std::span<const std::byte> bytes);

// A partition file opened for a renderer: one read-only private mapping of the whole file,
// validated by parsePartition. Owns the mapping (unmapped in the destructor); move-only. The
// view's spans point into the mapping and stay valid for the life of this object (moves
// included, the mapping does not move). The file descriptor is closed once mapped.
class PartitionFile {
 public:
  // Opens, fstats and maps `path` and parses it. Errors start with the path:
  // "data/p0.mwpart: cannot open: No such file or directory", "data/p0.mwpart: truncated: ...".
  static core::Result<PartitionFile> open(const std::string& path);

  PartitionFile(PartitionFile&& other) noexcept;
  PartitionFile& operator=(PartitionFile&& other) noexcept;
  PartitionFile(const PartitionFile&) = delete;
  PartitionFile& operator=(const PartitionFile&) = delete;
  ~PartitionFile();

  const PartitionView& view() const { return view_; }
  // Bytes of the file (and of the mapping).
  size_t sizeBytes() const { return size_; }
  // The file's verified payload CRC32 (zlib), e.g. for the data set manifest.
  uint32_t payloadCrc32() const { return view_.payload_crc32; }

 private:
  PartitionFile(void* mapping, size_t size, PartitionView view)
      : mapping_(mapping), size_(size), view_(view) {}
  void reset();

  void* mapping_ = nullptr;  // nullptr when moved from
  size_t size_ = 0;
  PartitionView view_;
};

}  // namespace metawall::mesh

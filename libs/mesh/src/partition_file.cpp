#include "metawall/mesh/partition_file.h"

#include <fcntl.h>
#include <sys/mman.h>
#include <sys/stat.h>
#include <unistd.h>
#include <zlib.h>

#include <bit>
#include <cerrno>
#include <cmath>
#include <cstring>
#include <system_error>
#include <utility>
#include <vector>

#include <fmt/format.h>

namespace metawall::mesh {
namespace {

static_assert(std::endian::native == std::endian::little,
              "partition files are little-endian and read in place");

constexpr size_t kHeaderCrcBytes = offsetof(PartitionFileHeader, header_crc32);

std::string errnoText(int error) {
  return std::generic_category().message(error);
}

uint64_t alignUp(uint64_t offset) {
  return (offset + kPartitionAlignment - 1) / kPartitionAlignment * kPartitionAlignment;
}

uint32_t crc32Of(uint32_t crc, const void* data, size_t size) {
  return static_cast<uint32_t>(crc32_z(crc, static_cast<const Bytef*>(data), size));
}

bool isFinite(glm::vec3 v) {
  return std::isfinite(v.x) && std::isfinite(v.y) && std::isfinite(v.z);
}

// A record's bounds: finite, and errors that grow towards the root. `what` and `i` name it.
core::Status checkBounds(const char* what, size_t i, const ClusterRecord& c) {
  if (!isFinite(c.bounds_min) || !isFinite(c.bounds_max) || !isFinite(c.sphere_center) ||
      !std::isfinite(c.sphere_radius) || !isFinite(c.cone_apex) || !isFinite(c.cone_axis) ||
      !std::isfinite(c.cone_cutoff) || !isFinite(c.self_center) || !std::isfinite(c.self_radius) ||
      !std::isfinite(c.self_error) || !isFinite(c.parent_center) ||
      !std::isfinite(c.parent_radius) || !std::isfinite(c.parent_error)) {
    return core::Error(fmt::format("{} {} has a non-finite bound", what, i));
  }
  // The cut (cluster_lod.h) is only crack-free when no cluster's error exceeds its parent's.
  if (!(c.self_error >= 0 && c.self_error <= c.parent_error && c.self_radius >= 0 &&
        c.parent_radius >= 0)) {
    return core::Error(fmt::format(
        "{} {}: LOD error {} (radius {}) against its parent's {} (radius {}): errors must be >= 0 "
        "and grow towards the root",
        what, i, c.self_error, c.self_radius, c.parent_error, c.parent_radius));
  }
  return {};
}

// The level sample's records and weight (the writer's and the reader's check).
core::Status checkSample(std::span<const ClusterRecord> sample, uint32_t weight) {
  if (sample.empty() != (weight == 0)) {
    return core::Error(
        fmt::format("level sample of {} records with weight {}: a sample needs a "
                    "weight and a weight needs a sample",
                    sample.size(), weight));
  }
  for (size_t i = 0; i < sample.size(); ++i) {
    if (auto ok = checkBounds("level sample record", i, sample[i]); !ok) return ok;
  }
  return {};
}

// The checks on the arrays that the writer and the reader share, so that the writer never
// produces a file the reader refuses.
core::Status checkContent(std::span<const glm::vec3> positions, std::span<const glm::vec3> normals,
                          std::span<const uint32_t> indices,
                          std::span<const ClusterRecord> clusters) {
  for (size_t i = 0; i < positions.size(); ++i) {
    if (!isFinite(positions[i])) {
      return core::Error(fmt::format("vertex {}: position is not finite", i));
    }
  }
  for (size_t i = 0; i < normals.size(); ++i) {
    if (!isFinite(normals[i])) {
      return core::Error(fmt::format("vertex {}: normal is not finite", i));
    }
  }
  const size_t vertex_count = positions.size();
  for (size_t i = 0; i < indices.size(); ++i) {
    if (indices[i] >= vertex_count) {
      return core::Error(fmt::format("triangle {} has vertex index {}, partition has {} vertices",
                                     i / 3, indices[i], vertex_count));
    }
  }
  const uint64_t triangle_count = indices.size() / 3;
  for (size_t i = 0; i < clusters.size(); ++i) {
    const ClusterRecord& c = clusters[i];
    if (uint64_t{c.first_triangle} + c.triangle_count > triangle_count) {
      return core::Error(
          fmt::format("cluster {} covers triangles [{}, {}), partition has {}", i, c.first_triangle,
                      uint64_t{c.first_triangle} + c.triangle_count, triangle_count));
    }
    if (auto ok = checkBounds("cluster", i, c); !ok) return ok;
  }
  return {};
}

core::Status checkInfo(const PartitionInfo& info, uint64_t triangle_count) {
  if (info.renderers_in_level == 0) return core::Error("renderers_in_level is 0");
  if (info.layout != kLayoutFoveated && info.layout != kLayoutFullres) {
    return core::Error(fmt::format("unknown layout {} (0 foveated, 1 fullres)", info.layout));
  }
  if (info.level_triangles < triangle_count) {
    return core::Error(fmt::format("level_triangles {} is below the partition's {} triangles",
                                   info.level_triangles, triangle_count));
  }
  return {};
}

// Writes all of [data, data + size) to fd, retrying short writes and EINTR. Returns 0 or errno.
int writeAll(int fd, const void* data, size_t size) {
  const auto* p = static_cast<const std::byte*>(data);
  while (size > 0) {
    const ssize_t n = ::write(fd, p, size);
    if (n < 0) {
      if (errno == EINTR) continue;
      return errno;
    }
    p += n;
    size -= static_cast<size_t>(n);
  }
  return 0;
}

// Checks that `section` holds `count` elements of `element_size` bytes, starts on a 16-byte
// boundary at or after `min_offset` and ends inside the file of `file_size` bytes. Returns its end.
core::Result<uint64_t> checkSection(const char* name, const PartitionSection& section,
                                    uint64_t count, uint64_t element_size, uint64_t min_offset,
                                    uint64_t file_size) {
  if (section.offset % kPartitionAlignment != 0) {
    return core::Error(fmt::format("{} section: offset {} is not a multiple of {}", name,
                                   section.offset, kPartitionAlignment));
  }
  if (section.offset < min_offset) {
    return core::Error(fmt::format("{} section: offset {} overlaps what precedes it (ends at {})",
                                   name, section.offset, min_offset));
  }
  if (section.offset > file_size || section.size > file_size - section.offset) {
    return core::Error(
        fmt::format("{} section: {} bytes at offset {} run past the end of the file ({} bytes)",
                    name, section.size, section.offset, file_size));
  }
  if (section.size % element_size != 0 || section.size / element_size != count) {
    return core::Error(fmt::format("{} section: {} bytes, but {} elements of {} bytes need {}",
                                   name, section.size, count, element_size,
                                   count <= file_size ? fmt::format("{}", count * element_size)
                                                      : std::string("more than the file")));
  }
  return section.offset + section.size;
}

template <class T>
std::span<const T> sectionSpan(std::span<const std::byte> bytes, const PartitionSection& s) {
  // Alignment holds: the buffer is kPartitionAlignment-aligned, so is the offset, and
  // alignof(T) <= 4 divides it.
  static_assert(kPartitionAlignment % alignof(T) == 0);
  return {reinterpret_cast<const T*>(bytes.data() + s.offset), s.size / sizeof(T)};
}

}  // namespace

ClusterRecord toClusterRecord(const Cluster& c) {
  ClusterRecord r{};
  r.first_triangle = c.first_triangle;
  r.triangle_count = c.triangle_count;
  r.bounds_min = c.bounds.min;
  r.bounds_max = c.bounds.max;
  r.sphere_center = c.sphere_center;
  r.sphere_radius = c.sphere_radius;
  r.cone_apex = c.cone_apex;
  r.cone_axis = c.cone_axis;
  r.cone_cutoff = c.cone_cutoff;
  r.depth = c.depth;
  r.self_center = c.self.center;
  r.self_radius = c.self.radius;
  r.self_error = c.self.error;
  r.parent_center = c.parent.center;
  r.parent_radius = c.parent.radius;
  r.parent_error = c.parent.error;
  return r;
}

LevelSample sampleLevel(std::span<const Cluster> first_share, uint32_t renderers_in_level,
                        size_t max_records) {
  LevelSample sample;
  if (first_share.empty() || renderers_in_level == 0 || max_records == 0) return sample;
  const size_t m = (first_share.size() + max_records - 1) / max_records;
  for (size_t i = 0; i < first_share.size(); i += m) {
    sample.clusters.push_back(toClusterRecord(first_share[i]));
  }
  sample.weight = static_cast<uint32_t>(m * renderers_in_level);
  return sample;
}

core::Status writePartitionFile(const std::string& path, const Partition& partition,
                                const PartitionInfo& info, const LevelSample& sample) {
  const TriangleMesh& mesh = partition.mesh;
  auto fail = [&](const std::string& message) {
    return core::Error(fmt::format("{}: {}", path, message));
  };
  if (mesh.normals.size() != mesh.positions.size()) {
    return fail(fmt::format("partition has {} normals for {} vertices", mesh.normals.size(),
                            mesh.positions.size()));
  }
  if (mesh.hasColors() && mesh.colors.size() != mesh.positions.size()) {
    return fail(fmt::format("partition has {} colours for {} vertices", mesh.colors.size(),
                            mesh.positions.size()));
  }
  if (mesh.indices.size() % 3 != 0) {
    return fail(fmt::format("partition has {} indices, not a multiple of 3", mesh.indices.size()));
  }
  std::vector<ClusterRecord> records;
  records.reserve(partition.clusters.size());
  for (const Cluster& c : partition.clusters) records.push_back(toClusterRecord(c));
  if (auto ok = checkInfo(info, mesh.triangleCount()); !ok) return fail(ok.error().message());
  if (auto ok = checkContent(mesh.positions, mesh.normals, mesh.indices, records); !ok) {
    return fail(ok.error().message());
  }
  if (auto ok = checkSample(sample.clusters, sample.weight); !ok) return fail(ok.error().message());

  PartitionFileHeader h{};
  std::memcpy(h.magic, kPartitionMagic, sizeof(h.magic));
  h.version = kPartitionFormatVersion;
  h.header_size = sizeof(PartitionFileHeader);
  h.flags = mesh.hasColors() ? kPartitionHasColors : 0;
  h.layout = info.layout;
  h.wall_fingerprint = info.wall_fingerprint;
  h.level = info.level;
  h.renderer_id = info.renderer_id;
  h.renderers_in_level = info.renderers_in_level;
  h.sample_weight = sample.weight;
  h.level_triangles = info.level_triangles;
  h.triangle_count = mesh.triangleCount();
  h.vertex_count = mesh.positions.size();
  h.cluster_count = records.size();

  // Payload chunks in file order: zero padding up to each section, then the section.
  static constexpr std::byte kZeros[kPartitionAlignment] = {};
  struct Chunk {
    const void* data;
    size_t size;
  };
  std::vector<Chunk> chunks;
  uint64_t end = sizeof(PartitionFileHeader);
  auto place = [&](PartitionSection& section, const void* data, size_t size) {
    section.offset = alignUp(end);
    section.size = size;
    chunks.push_back({kZeros, static_cast<size_t>(section.offset - end)});
    chunks.push_back({data, size});
    end = section.offset + size;
  };
  place(h.positions, mesh.positions.data(), mesh.positions.size() * sizeof(glm::vec3));
  place(h.normals, mesh.normals.data(), mesh.normals.size() * sizeof(glm::vec3));
  place(h.indices, mesh.indices.data(), mesh.indices.size() * sizeof(uint32_t));
  place(h.clusters, records.data(), records.size() * sizeof(ClusterRecord));
  if (mesh.hasColors()) place(h.colors, mesh.colors.data(), mesh.colors.size() * sizeof(uint32_t));
  if (!sample.clusters.empty()) {
    place(h.level_sample, sample.clusters.data(), sample.clusters.size() * sizeof(ClusterRecord));
  }
  h.file_size = end;

  uint32_t crc = 0;  // zlib: crc32(0, NULL, 0) == 0
  for (const Chunk& c : chunks) crc = crc32Of(crc, c.data, c.size);
  h.payload_crc32 = crc;
  h.header_crc32 = crc32Of(0, &h, kHeaderCrcBytes);

  const int fd = ::open(path.c_str(), O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC, 0644);
  if (fd < 0) return fail("cannot create: " + errnoText(errno));
  int error = writeAll(fd, &h, sizeof(h));
  for (size_t i = 0; error == 0 && i < chunks.size(); ++i) {
    error = writeAll(fd, chunks[i].data, chunks[i].size);
  }
  if (error != 0) {
    ::close(fd);
    return fail("cannot write: " + errnoText(error));
  }
  // close() is where NFS and some full disks report a failed write.
  if (::close(fd) != 0) return fail("cannot close after writing: " + errnoText(errno));
  return {};
}

core::Result<PartitionView> parsePartition(std::span<const std::byte> bytes) {
  const size_t size = bytes.size();
  if (reinterpret_cast<uintptr_t>(bytes.data()) % kPartitionAlignment != 0) {
    return core::Error(fmt::format("buffer at {} is not {}-byte aligned",
                                   static_cast<const void*>(bytes.data()), kPartitionAlignment));
  }
  // Magic and version come before the size checks, so that a file of another kind or another
  // version (whose header may be shorter or longer) gets the message that helps.
  if (size >= sizeof(kPartitionMagic) &&
      std::memcmp(bytes.data(), kPartitionMagic, sizeof(kPartitionMagic)) != 0) {
    return core::Error("not a metawall partition file (bad magic)");
  }
  if (size >= offsetof(PartitionFileHeader, version) + sizeof(uint32_t)) {
    uint32_t version = 0;
    std::memcpy(&version, bytes.data() + offsetof(PartitionFileHeader, version), sizeof(version));
    if (version >= 1 && version <= 3) {
      static constexpr const char* kBefore[] = {"before the cluster LOD hierarchy",
                                                "before vertex colours", "before the level sample"};
      return core::Error(fmt::format(
          "partition format version {} ({}), this build reads {}: run metawall-prep again to "
          "rebuild the data set",
          version, kBefore[version - 1], kPartitionFormatVersion));
    }
    if (version != kPartitionFormatVersion) {
      return core::Error(fmt::format("partition format version {}, this build reads {}", version,
                                     kPartitionFormatVersion));
    }
  }
  if (size < sizeof(PartitionFileHeader)) {
    return core::Error(fmt::format("truncated: file has {} bytes, less than the {}-byte header",
                                   size, sizeof(PartitionFileHeader)));
  }
  PartitionFileHeader h;
  std::memcpy(&h, bytes.data(), sizeof(h));
  if (h.header_size != sizeof(PartitionFileHeader)) {
    return core::Error(fmt::format("header size {}, version {} headers are {} bytes", h.header_size,
                                   kPartitionFormatVersion, sizeof(PartitionFileHeader)));
  }
  const uint32_t header_crc = crc32Of(0, bytes.data(), kHeaderCrcBytes);
  if (header_crc != h.header_crc32) {
    return core::Error(fmt::format("header checksum mismatch: stored {:#010x}, computed {:#010x}",
                                   h.header_crc32, header_crc));
  }
  if (h.file_size > size) {
    return core::Error(
        fmt::format("truncated: header says {} bytes, file has {}", h.file_size, size));
  }
  if (h.file_size < size) {
    return core::Error(
        fmt::format("trailing bytes: header says {} bytes, file has {}", h.file_size, size));
  }
  if ((h.flags & ~kPartitionHasColors) != 0) {
    return core::Error(fmt::format("unknown flags {:#x}", h.flags & ~kPartitionHasColors));
  }
  const bool has_colors = (h.flags & kPartitionHasColors) != 0;
  if (!has_colors && (h.colors.offset != 0 || h.colors.size != 0)) {
    return core::Error(
        fmt::format("colors section ({} bytes at offset {}) without the colours flag",
                    h.colors.size, h.colors.offset));
  }
  const bool has_sample = h.level_sample.offset != 0 || h.level_sample.size != 0;
  if (has_sample != (h.sample_weight != 0)) {
    return core::Error(fmt::format("level sample section ({} bytes at offset {}) with weight {}",
                                   h.level_sample.size, h.level_sample.offset, h.sample_weight));
  }

  PartitionView view;
  view.info.wall_fingerprint = h.wall_fingerprint;
  view.info.layout = h.layout;
  view.info.level = h.level;
  view.info.renderer_id = h.renderer_id;
  view.info.renderers_in_level = h.renderers_in_level;
  view.info.level_triangles = h.level_triangles;
  if (auto ok = checkInfo(view.info, h.triangle_count); !ok) return ok.error();

  uint64_t end = sizeof(PartitionFileHeader);
  const struct {
    const char* name;
    const PartitionSection& section;
    uint64_t count;
    uint64_t element_size;
  } sections[] = {
      {"positions", h.positions, h.vertex_count, sizeof(glm::vec3)},
      {"normals", h.normals, h.vertex_count, sizeof(glm::vec3)},
      {"indices", h.indices, h.triangle_count, 3 * sizeof(uint32_t)},
      {"clusters", h.clusters, h.cluster_count, sizeof(ClusterRecord)},
  };
  for (const auto& s : sections) {
    auto section_end = checkSection(s.name, s.section, s.count, s.element_size, end, size);
    if (!section_end) return section_end.error();
    end = *section_end;
  }
  if (has_colors) {
    auto section_end =
        checkSection("colors", h.colors, h.vertex_count, sizeof(uint32_t), end, size);
    if (!section_end) return section_end.error();
    end = *section_end;
  }
  if (has_sample) {
    if (h.level_sample.size % sizeof(ClusterRecord) != 0 || h.level_sample.size == 0) {
      return core::Error(fmt::format("level sample section: {} bytes, not whole {}-byte records",
                                     h.level_sample.size, sizeof(ClusterRecord)));
    }
    auto section_end =
        checkSection("level sample", h.level_sample, h.level_sample.size / sizeof(ClusterRecord),
                     sizeof(ClusterRecord), end, size);
    if (!section_end) return section_end.error();
  }

  const uint32_t payload_crc = crc32Of(0, bytes.data() + h.header_size, size - h.header_size);
  if (payload_crc != h.payload_crc32) {
    return core::Error(fmt::format("payload checksum mismatch: stored {:#010x}, computed {:#010x}",
                                   h.payload_crc32, payload_crc));
  }

  view.positions = sectionSpan<glm::vec3>(bytes, h.positions);
  view.normals = sectionSpan<glm::vec3>(bytes, h.normals);
  view.indices = sectionSpan<uint32_t>(bytes, h.indices);
  view.clusters = sectionSpan<ClusterRecord>(bytes, h.clusters);
  if (has_colors) view.colors = sectionSpan<uint32_t>(bytes, h.colors);
  if (has_sample) view.level_sample = sectionSpan<ClusterRecord>(bytes, h.level_sample);
  view.sample_weight = h.sample_weight;
  view.payload_crc32 = payload_crc;
  if (auto ok = checkContent(view.positions, view.normals, view.indices, view.clusters); !ok) {
    return ok.error();
  }
  if (auto ok = checkSample(view.level_sample, view.sample_weight); !ok) return ok.error();
  return view;
}

core::Result<PartitionFile> PartitionFile::open(const std::string& path) {
  auto fail = [&](const std::string& message) {
    return core::Error(fmt::format("{}: {}", path, message));
  };
  const int fd = ::open(path.c_str(), O_RDONLY | O_CLOEXEC);
  if (fd < 0) return fail("cannot open: " + errnoText(errno));
  struct stat st {};
  if (::fstat(fd, &st) != 0) {
    const int error = errno;
    ::close(fd);
    return fail("cannot stat: " + errnoText(error));
  }
  if (!S_ISREG(st.st_mode)) {
    ::close(fd);
    return fail("not a regular file");
  }
  const auto size = static_cast<size_t>(st.st_size);
  void* mapping = nullptr;
  if (size > 0) {  // mmap refuses length 0; an empty file fails parsePartition below
    mapping = ::mmap(nullptr, size, PROT_READ, MAP_PRIVATE, fd, 0);
    if (mapping == MAP_FAILED) {
      const int error = errno;
      ::close(fd);
      return fail("cannot map: " + errnoText(error));
    }
  }
  ::close(fd);  // the mapping keeps the file alive

  // If another process truncates the file while it is mapped, reads past the new end raise
  // SIGBUS; prep never rewrites a published data set (it renames a fresh directory into place).
  auto view = parsePartition({static_cast<const std::byte*>(mapping), size});
  if (!view) {
    if (mapping) ::munmap(mapping, size);
    return view.error().context(path);
  }
  return PartitionFile(mapping, size, *view);
}

PartitionFile::PartitionFile(PartitionFile&& other) noexcept
    : mapping_(std::exchange(other.mapping_, nullptr)),
      size_(std::exchange(other.size_, 0)),
      view_(std::exchange(other.view_, {})) {}

PartitionFile& PartitionFile::operator=(PartitionFile&& other) noexcept {
  if (this != &other) {
    reset();
    mapping_ = std::exchange(other.mapping_, nullptr);
    size_ = std::exchange(other.size_, 0);
    view_ = std::exchange(other.view_, {});
  }
  return *this;
}

PartitionFile::~PartitionFile() {
  reset();
}

void PartitionFile::reset() {
  if (mapping_ != nullptr) ::munmap(mapping_, size_);
  mapping_ = nullptr;
  size_ = 0;
  view_ = {};
}

}  // namespace metawall::mesh

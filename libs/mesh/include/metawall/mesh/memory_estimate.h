// What metawall-prep's pipeline will hold in memory for a job, estimated from what is known before
// any of it is read: a volume's declared dims (a raw volume's --dims, a NRRD header's sizes) or a
// mesh's triangle count. A gzip NRRD of a few megabytes may declare 2048 x 2048 x 1024 voxels,
// 16 GiB of samples: such a job is refused with the figures before anything is allocated, rather
// than found out by the kernel's OOM killer halfway through.
//
// The figures are rough on purpose. The per-triangle costs are metawall-prep's measured peak
// (RSS) over the triangles it built; the triangles of a volume's surface are not known before
// extraction, so they are estimated from the grid's size (see kSurfaceTrianglesPerFaceSample).
// Pure: no file or /proc is read here.
#pragma once

#include <cstdint>
#include <optional>
#include <string>
#include <string_view>

#include <glm/vec3.hpp>

#include "metawall/core/result.h"

namespace metawall::mesh {

// Bytes a Volume holds per sample: readRawVolume and readNrrd convert every type to float.
inline constexpr uint64_t kVolumeBytesPerSample = sizeof(float);
// Marching cubes' scratch per thread and per sample of one z-slice: two slices of samples and
// corner masks, the edge-vertex ids of two planes and of the z-edges between them (29 bytes in
// marching_cubes.cpp), rounded up.
inline constexpr uint64_t kExtractionScratchBytesPerSliceSample = 32;
// Marching cubes' output per triangle while it is assembled: the slabs' blocks and the welded mesh
// they are copied into, each 12 bytes of indices per triangle and 12 of position per vertex (about
// half a vertex per triangle).
inline constexpr uint64_t kExtractionBytesPerTriangle = 48;
// The LOD build's peak per triangle of the full mesh: the mesh with normals, the coarser LODs, the
// simplifier's scratch, the cluster hierarchies and one layout's partitions. Measured: 170-185
// bytes of metawall-prep's peak RSS per triangle for 1M-8M-triangle synthetic and marching-cubes
// surfaces on the demo-3x3 wall, rounded up.
inline constexpr uint64_t kLodBuildBytesPerTriangle = 192;
// A volume's surface in triangles per sample of the grid's three faces (nx*ny + ny*nz + nz*nx):
// the bones of a CT give about 4 (the Visible Human's 9.1M triangles from 512 x 512 x 1878), twice
// that leaves room for a busier surface. A surface as dense as noise has far more; the check
// after extraction (estimateMeshMemory of the real count) catches that before the LOD build.
inline constexpr uint64_t kSurfaceTrianglesPerFaceSample = 8;
// Marching cubes emits at most this many triangles per cell.
inline constexpr uint64_t kMaxTrianglesPerCell = 5;

struct MemoryEstimate {
  uint64_t sample_bytes = 0;      // a volume's samples as floats (0 for a mesh)
  uint64_t extraction_bytes = 0;  // marching cubes' scratch and output, while the samples are held
  uint64_t triangles = 0;         // of the full mesh: given, or estimated from a volume's dims
  uint64_t lod_bytes = 0;         // the LOD build (the samples are freed by then)

  // The larger of the two phases: extraction (samples held) and the LOD build (samples freed).
  uint64_t peakBytes() const;
};

// The estimate for a volume of `dims` (every component >= 1) extracted on `threads` threads
// (0 counts as 1). Saturates instead of overflowing for absurd dims.
MemoryEstimate estimateVolumeMemory(glm::ivec3 dims, unsigned threads);

// The estimate for the LOD build of a mesh of `triangles` triangles (read or synthesized).
MemoryEstimate estimateMeshMemory(uint64_t triangles);

struct MemoryLimits {
  // The largest estimated peak accepted; 0: no cap. `cap_name` says where it came from in the
  // refusal ("--max-memory"), `cap_hint` ends that refusal ("; raise it ...").
  uint64_t cap_bytes = 0;
  std::string cap_name = "the cap";
  std::string cap_hint;
  // What the system can still give (MemAvailable of /proc/meminfo); nullopt when unknown.
  std::optional<uint64_t> available_bytes;
};

// OK when estimate.peakBytes() fits every limit. Otherwise an error that starts with `what` (say,
// the file and its declared dims) and gives the estimate, its parts and the limit it is over:
// "big.nrrd: sizes 2048 2048 1024: about 20.4 GiB (16.0 GiB of samples as floats, ...) is more
// than the 4.0 GiB of --max-memory". MemAvailable is named first when both are exceeded: a cap can
// be raised, the machine's memory cannot.
core::Status checkMemory(std::string_view what, const MemoryEstimate& estimate,
                         const MemoryLimits& limits);

// MemAvailable from the text of /proc/meminfo ("MemAvailable:   23639240 kB"), in bytes: the
// kernel's estimate of what a new job can allocate without swapping, reclaimable page cache
// included. nullopt when the line is missing or malformed.
std::optional<uint64_t> parseMemAvailable(std::string_view meminfo);

// 17179869184 -> "16.0 GiB", 3145728 -> "3.0 MiB", 1000 -> "1000 B".
std::string formatBytes(uint64_t bytes);

// Parses a size: a non-negative number with an optional binary unit K, M, G or T (each may be
// followed by "iB" or "B": 512M, 4G, 1.5GiB, 8TB are all powers of 1024), or bytes without one.
// Errors: anything else, and sizes of 2^64 bytes or more.
core::Result<uint64_t> parseByteSize(std::string_view text);

}  // namespace metawall::mesh

// Scalar fields on a regular grid: the input of marching cubes. A Volume holds samples read from a
// file (raw or NRRD); procedural fields (synthetic.h) compute theirs slice by slice and store none.
#pragma once

#include <cstddef>
#include <span>
#include <string>
#include <string_view>
#include <vector>

#include <glm/vec3.hpp>

#include "metawall/core/result.h"

namespace metawall::mesh {

// Voxel types of raw volume files: unsigned 8-bit, unsigned 16-bit, 32-bit IEEE float.
enum class VoxelType { kU8, kU16, kF32 };

// Parses "u8", "u16" or "f32"; anything else is an error that lists the accepted names.
core::Result<VoxelType> parseVoxelType(std::string_view text);

// "u8", "u16" or "f32".
std::string_view voxelTypeName(VoxelType type);

// Bytes per voxel of `type` in a file: 1, 2 or 4.
size_t voxelBytes(VoxelType type);

// A scalar field sampled on a regular grid nx × ny × nz (x fastest). Marching cubes reads it slab
// by slab, so procedural fields need no storage.
class ScalarField {
 public:
  virtual ~ScalarField() = default;

  // Samples per axis; every component >= 1.
  virtual glm::ivec3 dims() const = 0;

  // Model units per voxel along each axis; every component > 0.
  virtual glm::vec3 spacing() const = 0;

  // Fills out[x + nx*y] for z-slice `z` (0 <= z < nz); out.size() == nx*ny. Must be deterministic
  // (the same z gives the same samples every time) and is called concurrently from several threads
  // for different z, so it must not modify shared state.
  virtual void sampleSlice(int z, std::span<float> out) const = 0;
};

// A scalar field that owns its samples as floats (x fastest, then y, then z).
class Volume final : public ScalarField {
 public:
  // Precondition: every component of dims >= 1, of spacing > 0, and
  // samples.size() == dims.x * dims.y * dims.z. Takes ownership of `samples`.
  Volume(glm::ivec3 dims, glm::vec3 spacing, std::vector<float> samples);

  glm::ivec3 dims() const override { return dims_; }
  glm::vec3 spacing() const override { return spacing_; }
  void sampleSlice(int z, std::span<float> out) const override;

  // The sample at (x, y, z); precondition: inside dims().
  float at(int x, int y, int z) const;
  // All samples, x fastest.
  std::span<const float> samples() const { return samples_; }

 private:
  glm::ivec3 dims_;
  glm::vec3 spacing_;
  std::vector<float> samples_;
};

// Reads a headerless little-endian volume of dims.x × dims.y × dims.z voxels of `type`, x fastest,
// with spacing 1. The file size must equal the voxel count times the voxel size exactly, every
// component of dims must be >= 1 (>= 2 to extract a surface), and f32 samples must be finite.
// Errors name the file: "skull.raw: 1000 bytes but dims 10,10,11 of u8 need 1100"; a program
// that took dims and type from its flags adds them as context.
core::Result<Volume> readRawVolume(const std::string& path, glm::ivec3 dims, VoxelType type);

// Reads a NRRD volume (magic NRRD0001 … NRRD0005; http://teem.sourceforge.net/nrrd/format.html).
// Supported: type uchar/uint8 (and the other spellings of unsigned 8-bit), ushort/uint16, short/
// int16, float; dimension 3; sizes; encoding raw or gzip; endian little or big; spacings or space
// directions (only the length of each direction is used: the grid is taken as axis-aligned); byte
// skip (-1 for raw: the data are the last bytes) and line skip; the data inline after the blank
// line that ends the header, or in a detached file named by "data file:" (relative to the header's
// directory). Informational fields (content, space, space origin, kinds, units, centers, labels,
// min/max, …) and key:=value pairs are ignored. Any other field or value is an error that names
// the line, e.g. "ct.nhdr:4: encoding 'bzip2' is not supported (raw, gzip)". The data must hold
// exactly the voxels the sizes call for; float samples must be finite.
core::Result<Volume> readNrrd(const std::string& path);

// What a NRRD header declares, read without the data: a gzip file of a few megabytes may declare
// gigavoxels, so a caller checks the declared size against memory (memory_estimate.h) before
// readNrrd allocates the samples.
struct NrrdInfo {
  glm::ivec3 dims{0};
  glm::vec3 spacing{1.0f};
  std::string type;  // the sample type as readNrrd names it: "uint8", "uint16", "int16", "float"
  size_t sample_bytes = 0;  // of the type in the file: 1, 2 or 4
  std::string encoding;     // "raw" or "gzip"
};

// Reads and checks the header of `path` as readNrrd does, with the same errors, but no data: it
// reads only up to the blank line that ends the header (or the end of a detached header).
core::Result<NrrdInfo> readNrrdInfo(const std::string& path);

}  // namespace metawall::mesh

// metawall-prep's pipeline, callable without the command line: source mesh (file, volume or
// synthetic) -> LOD per level -> partitions (foveated and fullres layouts) -> manifest. It
// builds everything in a temporary directory next to the output and renames it into place, so
// on any error there is no partial output.
#pragma once

#include <cstdint>
#include <string>

#include <glm/vec3.hpp>

#include "metawall/core/result.h"
#include "metawall/mesh/simplify.h"
#include "metawall/v1/manifest.pb.h"

namespace metawall::prep {

struct PrepOptions {
  enum class Source { kMesh, kVolume, kSynthetic };

  std::string wall_path;
  std::string out_dir;
  Source source = Source::kSynthetic;
  std::string mesh_path;        // kMesh
  std::string volume_path;      // kVolume: raw (with dims and type) or NRRD (.nrrd / .nhdr)
  glm::ivec3 dims{0};           // kVolume raw: voxels per axis
  std::string voxel_type;       // kVolume raw: u8 | u16 | f32
  float iso = 0.0f;             // kVolume
  std::string synthetic_name;   // kSynthetic
  uint64_t triangles = 0;       // kSynthetic: requested size of the full mesh
  uint32_t cluster_size = 128;  // triangles per cluster; 1 = the paper's per-triangle modulo
  // Level 0's shading weight in the cluster LOD errors (mesh::HierarchyOptions::shading_weight).
  float shading_weight = 0.25f;
  mesh::Simplifier simplifier = mesh::Simplifier::kMeshoptimizer;
  unsigned threads = 0;  // 0 = all cores
  bool force = false;    // replace an existing output directory
  bool quiet = false;    // no progress lines
};

// Runs the whole pipeline; returns the manifest it wrote to out_dir/manifest.textproto.
core::Result<v1::DatasetManifest> runPrep(const PrepOptions& options);

// Name of a partition file inside the data set directory, e.g. "foveated/renderer_03.mwpart".
std::string partitionFileName(const std::string& layout, uint32_t renderer_id);

}  // namespace metawall::prep

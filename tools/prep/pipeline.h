// metawall-prep's pipeline, callable without the command line: source mesh (file, volume or
// synthetic) -> LOD per level -> partitions (foveated and fullres layouts) -> manifest. It
// builds everything in a temporary directory next to the output and renames it into place, so
// on any error there is no partial output (nor on SIGTERM or SIGINT in metawall-prep, whose
// main installs interrupt.h's cleanup).
#pragma once

#include <cstdint>
#include <string>
#include <string_view>
#include <vector>

#include <glm/vec3.hpp>

#include "metawall/core/result.h"
#include "metawall/mesh/simplify.h"
#include "metawall/v1/manifest.pb.h"
#include "metawall/v1/wall.pb.h"
#include "metawall/wall/frame_view.h"

namespace metawall::prep {

// --max-memory's default: a volume of up to about a gigavoxel (4 bytes a sample as floats) with
// a surface of a few tens of millions of triangles.
inline constexpr uint64_t kDefaultMaxMemory = uint64_t{4} << 30;

// One --iso surface: `--iso VALUE[:NAME][=#RRGGBB][@OPACITY]`.
struct IsoSurface {
  float value = 0.0f;
  std::string name;         // empty: unnamed
  bool has_colour = false;  // false: the renderer's default colour
  uint32_t colour = 0;      // RGBA8, 0xAABBGGRR (mesh::TriangleMesh::colors), alpha 255
  friend bool operator==(const IsoSurface&, const IsoSurface&) = default;
};

// Parses one --iso argument: "300", "300:bone", "300:bone=#e8dcc8", "-500=#c08060",
// "300:bone=#e8dcc8@1". An opacity below 1 is refused: sort-last depth compositing keeps the
// nearest fragment of each pixel, so a translucent surface cannot be composited exactly across
// renderers (what lies behind it may be on another renderer).
core::Result<IsoSurface> parseIsoSurface(std::string_view text);

// The default surface colour when some surfaces have colours and this one has none: the
// renderer's bone white (0.93, 0.89, 0.80), RGBA8.
inline constexpr uint32_t kDefaultSurfaceColour = 0xffcce3edu;

struct PrepOptions {
  enum class Source { kMesh, kVolume, kSynthetic };

  std::string wall_path;
  std::string out_dir;
  Source source = Source::kSynthetic;
  std::string mesh_path;  // kMesh
  // kVolume: raw (with dims and type), NRRD (.nrrd / .nhdr), a folder of a DICOM series, or a
  // folder of PNG slices (an image stack, with stack_spacing).
  std::string volume_path;
  bool dicom = false;          // kVolume: volume_path is a DICOM series folder (--dicom)
  std::string series_uid;      // kVolume DICOM: the series to read where the folder holds several
  glm::vec3 stack_spacing{0};  // kVolume image stack: --spacing X,Y,Z (every component > 0)
  glm::ivec3 dims{0};          // kVolume raw: voxels per axis
  std::string voxel_type;      // kVolume raw: u8 | u16 | f32
  // kVolume: the surfaces to extract, each with marching cubes on its own and merged into one
  // mesh (separate components). One surface without a colour (plain --iso V): a mesh without
  // colours, as before; otherwise every vertex gets its surface's colour (or
  // kDefaultSurfaceColour).
  std::vector<IsoSurface> isos;
  std::string synthetic_name;   // kSynthetic
  uint64_t triangles = 0;       // kSynthetic: requested size of the full mesh
  uint32_t cluster_size = 128;  // triangles per cluster; 1 = the paper's per-triangle modulo
  // Level 0's shading weight in the cluster LOD errors (mesh::HierarchyOptions::shading_weight).
  float shading_weight = 0.25f;
  mesh::Simplifier simplifier = mesh::Simplifier::kMeshoptimizer;
  unsigned threads = 0;  // 0 = all cores
  bool force = false;    // replace an existing data set directory (never anything else)
  bool quiet = false;    // no progress lines
  // The largest estimated peak memory of a volume job (mesh/memory_estimate.h), checked against
  // the declared dims before anything is read; every job is also held to MemAvailable.
  uint64_t max_memory = kDefaultMaxMemory;
  // --node HOST (repeatable): write only the partitions of the renderers on these hosts (both
  // layouts) and a manifest that lists just those and names the hosts (DatasetManifest.nodes).
  // Empty: the whole wall. Everything is still built for the whole wall, so that a node's files
  // are the same bytes as a whole-wall data set's.
  std::vector<std::string> nodes;
};

// The renderer ids (ascending) that run on `nodes` (hosts as renderers { host } writes them,
// dataset::rendererHost); all of the wall's when `nodes` is empty. An Error naming the wall file
// and the wall's renderer hosts when a node runs no renderer, so that a typo is refused before
// anything is built.
core::Result<std::vector<uint32_t>> nodeRenderers(const v1::WallFile& wall,
                                                  const std::string& wall_path,
                                                  const std::vector<std::string>& nodes);

// Runs the whole pipeline; returns the manifest it wrote to out_dir/manifest.textproto. Before
// anything is written it checks options.nodes (nodeRenderers), that out_dir may be used (absent,
// empty, or with `force` a data set: see checkOutDir) and that the job's estimated memory fits
// (max_memory for a volume's declared size, MemAvailable for all); after the source mesh is built,
// that its LOD build fits MemAvailable. Running out of memory anyway (std::bad_alloc) is an error
// like the others.
core::Result<v1::DatasetManifest> runPrep(const PrepOptions& options);

// OK when `out` may receive a new data set: it does not exist, it is an empty directory, or
// `force` is set and it is a data set that prep wrote: a directory holding manifest.textproto and
// nothing but the foveated/ and fullres/ directories of renderer_NN.mwpart files. Anything else
// (a file, a symbolic link, a directory with other entries) is refused, even with `force`, and
// left as it is; the error names the first unexpected entry.
core::Status checkOutDir(const std::string& out, bool force);

// Name of a partition file inside the data set directory, e.g. "foveated/renderer_03.mwpart": the
// directory and the manifest's layout are the mode's wall::viewModeName.
std::string partitionFileName(wall::ViewMode mode, uint32_t renderer_id);

}  // namespace metawall::prep

// A data set as metawall-prep writes it and renderd and metawall-launch read it (the README's
// "metawall-prep": DIR/manifest.textproto lists the layouts and which renderer owns which file):
// which partition one renderer opens. Everything a renderer must refuse before it says READY=1 is
// checked here, so that a wrong data set is a clear error at start-up and never a wrong picture: a
// manifest of another format, a data set made for another wall, a layout or a renderer the data set
// does not have, unusable model bounds, and a partition file that is not the one the manifest
// lists.
//
// A data set is either the whole wall's (every renderer's partitions) or, from metawall-prep
// --node HOST, a node's: DatasetManifest.nodes names the hosts it was written for and its layouts
// list only their renderers' partitions. Such a subset is accepted exactly like a whole-wall data
// set by the renderers it lists; any other renderer is refused with a message naming the data set,
// its nodes and the renderer's host, instead of a missing file.
#pragma once

#include <cstdint>
#include <string>
#include <string_view>

#include "metawall/core/result.h"
#include "metawall/mesh/partition_file.h"
#include "metawall/v1/manifest.pb.h"
#include "metawall/v1/wall.pb.h"
#include "metawall/wall/frame_view.h"

namespace metawall::dataset {

// The manifest format version this build reads (DatasetManifest.version).
// 2: partitions carry a cluster LOD hierarchy (partition format 2).
inline constexpr uint32_t kManifestVersion = 2;
// The manifest's name in a data set's directory.
inline constexpr std::string_view kManifestFile = "manifest.textproto";

// The partition file's layout code of a view mode (mesh::kLayoutFoveated or kLayoutFullres).
// libs/mesh may link only core (docs/ARCHITECTURE.md "Libraries"), so the file format keeps its
// own on-disk constants and this is the one place that maps a wall::ViewMode onto them. A
// manifest names its layouts by wall::viewModeName instead.
uint32_t partitionLayout(wall::ViewMode mode);

// Reads and parses DIR/manifest.textproto (protobuf text format). Errors name the file and, for a
// parse error, the line and column: "data/manifest.textproto:3:7: Expected integer".
core::Result<v1::DatasetManifest> loadManifest(const std::string& dataset_dir);

// The host a renderer runs on as the wall file writes it: renderers { host }, 127.0.0.1 when
// empty (the wall file's default). metawall-prep --node and metawall-launch units match nodes
// against this.
std::string rendererHost(const v1::Renderer& renderer);

// Pure: the checks of `manifest` that do not depend on the renderer (choosePartition makes them
// first): the version, the wall's fingerprint, the model bounds and, for the foveated mode, the
// pyramid's levels. Errors are choosePartition's, naming the manifest. Returns the bounds.
core::Result<wall::ModelBounds> checkManifest(const v1::DatasetManifest& manifest,
                                              const std::string& dataset_dir,
                                              const v1::WallFile& wall, wall::ViewMode mode);

// "the whole wall" or "node(s) a, b" (DatasetManifest.nodes), for messages about a data set.
std::string describeCoverage(const v1::DatasetManifest& manifest);

// The entry a renderer opens, and what the frame view needs from the manifest.
struct PartitionChoice {
  v1::PartitionEntry entry;
  std::string path;  // dataset_dir / entry.file
  wall::ModelBounds bounds;
};

// Checks `manifest` against the running wall and picks renderer `renderer_id`'s partition in the
// layout of `mode`. Pure (reads no file). Errors, each naming the values: version other than
// kManifestVersion; wall_fingerprint not wall::wallFingerprint(wall) ("data set made for wall
// 'paper-3x3' (fingerprint 0x...), this is wall 'demo-3x3' (0x...)"); bounds not three finite
// values each with min <= max; a foveated manifest whose levels differ from the wall's in number
// or scale; no layout of that name; no or more than one entry for the renderer; an entry whose
// level is outside the pyramid (foveated) or not 0 (fullres), or whose file name is empty,
// absolute or leads out of the directory. A node's data set (manifest.nodes not empty) without an
// entry for the renderer: "data set /data was written for node(s) render-a and has no partition
// for renderer 3, which runs on host render-b: ..." (kOtherNode; the programs add how a node's
// data set is made, since the library names no program's options). The renderer is matched by
// its entry, not its host, because the partition's bytes depend on its id alone and
// metawall-launch moves every renderer to 127.0.0.1 for a run on one machine. `why`, if given,
// says which kind of refusal it was (kOther on success).
enum class PartitionRefusal {
  kOther,
  kOtherNode,  // a node's data set without the renderer: another node's copy
};
core::Result<PartitionChoice> choosePartition(const v1::DatasetManifest& manifest,
                                              const std::string& dataset_dir,
                                              const v1::WallFile& wall, uint32_t renderer_id,
                                              wall::ViewMode mode, PartitionRefusal* why = nullptr);

// Several viewers (WallFile.max_viewers above 1): any renderer may draw any level's share for any
// viewer, so each opens every partition of the foveated layout. The choices of every level, level
// k at index k, each level's in the order of its renderers (DatasetManifest.levels' renderer_ids,
// the order metawall-prep dealt them in, which the runtime deal follows), each as choosePartition
// makes it. Errors: choosePartition's; a manifest whose levels do not list the wall's levels and
// renderers; a node's data set (DatasetManifest.nodes): "several viewers need the whole wall's
// data set on every render node; data set D was written for node(s) ...".
core::Result<std::vector<std::vector<PartitionChoice>>> chooseEveryLevel(
    const v1::DatasetManifest& manifest, const std::string& dataset_dir, const v1::WallFile& wall);

// Ok when the opened file is the one `entry` lists (size and payload CRC32); otherwise an Error
// that says the data set is inconsistent (a partition replaced after the manifest was written).
core::Status checkAgainstManifest(const mesh::PartitionFile& file, const v1::PartitionEntry& entry,
                                  const std::string& path);

// What renderd does with its choice before any GL: opens choice.path (mesh::PartitionFile, which
// checks the header and the payload CRC32) and checkAgainstManifest. For tools that check a node
// without starting its renderers (metawall-launch units --check).
core::Status checkPartitionFile(const PartitionChoice& choice);

}  // namespace metawall::dataset

// What one node of a wall must have for its units to run (`metawall-launch units` lists it, in
// NODE-NEEDS.txt and on stdout), and the check of that list on the node itself
// (`metawall-launch units --check`), so that a node that cannot start says what is missing before
// systemd starts, restarts and gives up on its daemons.
//
// The list follows from the same nodeUnits() that writes the units: the programs of the daemons
// the node runs (in bin_dir), every file units writes for config_dir (the wall copy, each
// instance's environment file), the wall's stream key, stated's keys file when the wall has one,
// the data set with the partitions of the node's renderers in both layouts, the GPU's device
// nodes, and the units, udev rules and sysusers.d entry as installed in /etc.
//
// The data set is checked with libs/dataset, the renderers' own check (the manifest against the
// wall, then each renderer's partition chosen, opened and compared with the manifest, as renderd
// does before it says READY=1), so that --check accepts exactly the data sets the renderers will.
//
// Threads: any. nodeNeeds and formatting are pure; checkNodeNeeds reads the files it checks.
#pragma once

#include <cstdint>
#include <filesystem>
#include <string>
#include <string_view>
#include <vector>

#include "metawall/core/result.h"
#include "metawall/launch/systemd_units.h"
#include "metawall/v1/wall.pb.h"

namespace metawall::launch {

// The list's name in the output directory of `metawall-launch units`.
inline constexpr const char* kNodeNeedsFile = "NODE-NEEDS.txt";

enum class NeedKind {
  kProgram,      // an executable in bin_dir
  kWallFile,     // config_dir/wall.textproto: the wall file given to units
  kEnvironment,  // config_dir/NAME.env: as units writes it
  kStreamKey,    // config_dir/stream.key: the wall's key, mode 0600
  kKeysFile,     // stated's device keys (the wall's keys_file), mode 0600
  kDataSet,      // dataset_dir/manifest.textproto, for this wall
  kPartitions,   // one renderer's partitions in the data set, both layouts
  kDevice,       // a GPU device node (a glob for the DRM render nodes)
  kUnit,         // /etc/systemd/system/...: as units writes it
  kUdevRule,     // /etc/udev/rules.d/...: as units writes it
  kSysusers,     // /etc/sysusers.d/...: as units writes it
};

// "program", "wall file", "environment", "stream key", "keys file", "data set", "partitions",
// "device", "unit", "udev rule", "sysusers".
std::string_view needKindName(NeedKind kind);

struct NodeNeed {
  NeedKind kind = NeedKind::kProgram;
  // Where it must be on the node, absolute as the options give it; for kDevice of a Mesa GPU the
  // glob "/dev/dri/renderD*", for kPartitions the data set's directory.
  std::filesystem::path path;
  std::string what;  // what it is and must be, for the list
  // kWallFile, kEnvironment, kUnit, kUdevRule, kSysusers: the bytes it must hold.
  std::string content;
  uint32_t renderer_id = 0;  // kPartitions
};

struct NodeNeeds {
  std::string node;
  std::string wall_name;
  std::vector<NodeNeed> items;
};

// Pure: what `units` (nodeUnits(wall, ..., options), already made) needs on options.node, in the
// order of the list: programs, wall file, environment files, stream key, keys file, data set and
// the partitions of each renderer, devices, then the units, udev rules and sysusers.d entry.
NodeNeeds nodeNeeds(const v1::WallFile& wall, const NodeUnits& units, const UnitOptions& options);

// The command that checks the node, for the list's header: `metawall-launch units --wall
// WALL_PATH --node NODE --check` and every option that changes what is checked.
std::string checkCommand(const std::string& wall_path, const UnitOptions& options);

// NODE-NEEDS.txt: a header naming the node, the wall and `check_command`, then one line per
// item: kind, path, what.
std::string formatNodeNeeds(const NodeNeeds& needs, const std::string& check_command);

enum class CheckState { kOk, kMissing, kWrong };

// "ok", "missing", "wrong".
std::string_view checkStateName(CheckState state);

struct NeedCheck {
  NodeNeed need;
  CheckState state = CheckState::kOk;
  std::string reason;  // why it is missing or wrong; for ok, what was found (may be empty)
};

struct CheckOptions {
  // Prefixed to every absolute path checked (like systemd-analyze --root): a tree that stands for
  // the node's /. Empty: this machine's own /, where the stream key must also be root's (a tree
  // made for a check belongs to whoever made it, so its owner is not checked).
  std::filesystem::path root;
  // When not empty and present: the wall's key as units made it (OUT/metawall/stream.key); the
  // node's key must be the same bytes, since every node of a wall holds one key.
  std::filesystem::path reference_key;
};

// Checks every item of `needs` on this machine (under options.root): ok, missing (absent), or
// wrong with the reason (a stream key of mode 0644, a data set for another wall's fingerprint, a
// unit that differs from what units writes, and which line). The data set and partitions with
// libs/dataset against `wall`.
std::vector<NeedCheck> checkNodeNeeds(const NodeNeeds& needs, const v1::WallFile& wall,
                                      const CheckOptions& options);

// One line per check, "ok      unit        /etc/systemd/system/metawall.target", then a summary
// line naming the node and how many are not ok.
std::string formatNodeCheck(const NodeNeeds& needs, const std::vector<NeedCheck>& checks);

// True when every check is ok.
bool allOk(const std::vector<NeedCheck>& checks);

// `metawall-launch units --check`: loads the wall file, makes the node's units as `units` would
// (nodeUnits), checks their needs and prints formatNodeCheck to stdout. Returns 0 when all are
// ok, 1 when any is not, kExitSetup (errors on stderr) when the wall file or the options are bad.
// `out_dir`, when not empty, is units' output directory: its stream key is the reference.
int runNodeCheck(const std::string& wall_path, const UnitOptions& options,
                 const std::filesystem::path& root, const std::filesystem::path& out_dir);

}  // namespace metawall::launch

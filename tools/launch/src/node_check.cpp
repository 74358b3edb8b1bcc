#include "metawall/launch/node_check.h"

#include <sys/stat.h>

#include <algorithm>
#include <fstream>
#include <iterator>
#include <optional>
#include <sstream>
#include <system_error>

#include <fmt/format.h>

#include "metawall/auth/stream_key.h"
#include "metawall/dataset/dataset.h"
#include "metawall/launch/launcher.h"
#include "metawall/state/packet_codec.h"
#include "metawall/wall/frame_view.h"
#include "metawall/wall/wall_file.h"
#include "prep_node_hint.h"

namespace metawall::launch {
namespace {

namespace fs = std::filesystem;

std::string idList(const std::vector<uint32_t>& ids) {
  return fmt::format("{}", fmt::join(ids, ", "));
}

// Where a file of units' output directory is installed on the node, as the install line of
// `metawall-launch units` copies them (metawall/ goes to config_dir, handled on its own).
struct InstallPlace {
  std::string_view out_dir;
  NeedKind kind;
  const char* installed;
};
constexpr InstallPlace kPlaces[] = {
    {"systemd", NeedKind::kUnit, "/etc/systemd/system"},
    {"udev", NeedKind::kUdevRule, "/etc/udev/rules.d"},
    {"sysusers.d", NeedKind::kSysusers, "/etc/sysusers.d"},
};

// The file's text, or nullopt when it cannot be read.
std::optional<std::string> readText(const fs::path& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) return std::nullopt;
  std::string text((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  if (in.bad()) return std::nullopt;
  return text;
}

std::vector<std::string> lines(const std::string& text) {
  std::vector<std::string> out;
  std::istringstream in(text);
  for (std::string line; std::getline(in, line);) out.push_back(line);
  return out;
}

// Where `actual` first differs from `expected`, for a reason: "line 12 is 'X', units writes
// 'Y'", or which one has lines the other has not.
std::string firstDifference(const std::string& actual, const std::string& expected) {
  const auto a = lines(actual), e = lines(expected);
  for (size_t i = 0; i < std::min(a.size(), e.size()); ++i) {
    if (a[i] != e[i]) {
      return fmt::format("line {} is '{}', units writes '{}'", i + 1, a[i], e[i]);
    }
  }
  if (a.size() > e.size()) {
    return fmt::format("line {} is '{}', units writes no more lines", e.size() + 1, a[e.size()]);
  }
  if (a.size() < e.size()) {
    return fmt::format("it ends after line {}, units writes '{}' next", a.size(), e[a.size()]);
  }
  return "only its line ends differ";
}

std::string modeText(fs::perms p) {
  return fmt::format("{:04o}", static_cast<unsigned>(p & fs::perms::mask));
}

// The path to look at on this machine: `path` under `root` when that is set.
fs::path rooted(const fs::path& root, const fs::path& path) {
  if (root.empty() || !path.is_absolute()) return path;
  return root / path.relative_path();
}

class Checker {
 public:
  Checker(const v1::WallFile& wall, std::string node, const CheckOptions& options)
      : wall_(wall), node_(std::move(node)), o_(options) {}

  NeedCheck check(const NodeNeed& need) {
    NeedCheck c;
    c.need = need;
    const fs::path path = rooted(o_.root, need.path);
    switch (need.kind) {
      case NeedKind::kProgram:
        program(path, c);
        break;
      case NeedKind::kWallFile:
        wallFile(path, c);
        break;
      case NeedKind::kEnvironment:
      case NeedKind::kUnit:
      case NeedKind::kUdevRule:
      case NeedKind::kSysusers:
        sameText(path, c);
        break;
      case NeedKind::kStreamKey:
        streamKey(path, c);
        break;
      case NeedKind::kKeysFile:
        keysFile(path, c);
        break;
      case NeedKind::kDataSet:
        dataSet(path, c);
        break;
      case NeedKind::kPartitions:
        partitions(path, c);
        break;
      case NeedKind::kDevice:
        device(path, c);
        break;
    }
    return c;
  }

 private:
  static void set(NeedCheck& c, CheckState state, std::string reason) {
    c.state = state;
    c.reason = std::move(reason);
  }

  // Absent (also a dangling link): missing; true when there is something to look at.
  static bool present(const fs::path& path, NeedCheck& c) {
    std::error_code ec;
    const auto st = fs::status(path, ec);
    if (st.type() == fs::file_type::not_found) {
      set(c, CheckState::kMissing, "not there");
      return false;
    }
    if (ec) {
      set(c, CheckState::kWrong, fmt::format("cannot read it: {}", ec.message()));
      return false;
    }
    return true;
  }

  static bool regularFile(const fs::path& path, NeedCheck& c) {
    if (!present(path, c)) return false;
    std::error_code ec;
    if (!fs::is_regular_file(path, ec)) {
      set(c, CheckState::kWrong, "not a regular file");
      return false;
    }
    return true;
  }

  void program(const fs::path& path, NeedCheck& c) {
    if (!regularFile(path, c)) return;
    std::error_code ec;
    const fs::perms p = fs::status(path, ec).permissions();
    if ((p & fs::perms::owner_exec) == fs::perms::none) {
      set(c, CheckState::kWrong, fmt::format("not executable (mode {})", modeText(p)));
    }
  }

  void wallFile(const fs::path& path, NeedCheck& c) {
    if (!regularFile(path, c)) return;
    const auto text = readText(path);
    if (!text) return set(c, CheckState::kWrong, "cannot read it");
    if (*text == c.need.content) return;
    // Say how far off it is: another wall (the data set and the other nodes will not match), or
    // the same wall written differently (addresses and hosts are not in the fingerprint).
    auto installed = wall::loadWallFile(path.string());
    if (!installed) {
      return set(c, CheckState::kWrong, "not a usable wall file: " + installed.error().message());
    }
    const uint64_t want = wall::wallFingerprint(wall_), have = wall::wallFingerprint(*installed);
    if (want != have) {
      return set(c, CheckState::kWrong,
                 fmt::format("it is wall '{}' (fingerprint {:#018x}), units was given wall '{}' "
                             "({:#018x}): install the wall file again",
                             installed->name(), have, wall_.name(), want));
    }
    set(c, CheckState::kWrong,
        fmt::format("differs from the wall file given to units ({}; same fingerprint): install "
                    "it again",
                    firstDifference(*text, c.need.content)));
  }

  void sameText(const fs::path& path, NeedCheck& c) {
    if (!regularFile(path, c)) return;
    const auto text = readText(path);
    if (!text) return set(c, CheckState::kWrong, "cannot read it");
    if (*text != c.need.content) {
      set(c, CheckState::kWrong,
          fmt::format("differs from what units writes ({}): install it again",
                      firstDifference(*text, c.need.content)));
    }
  }

  void streamKey(const fs::path& path, NeedCheck& c) {
    if (!regularFile(path, c)) return;
    // The daemons' own loader: the mode and the form they refuse, in their words.
    auto key = auth::loadStreamKey(path);
    if (!key) return set(c, CheckState::kWrong, key.error().message());
    struct stat st {};
    if (o_.root.empty() && ::stat(path.c_str(), &st) == 0 && st.st_uid != 0) {
      return set(c, CheckState::kWrong,
                 fmt::format("owned by uid {}, not root: systemd loads it as root's", st.st_uid));
    }
    if (o_.reference_key.empty()) return;
    std::error_code ec;
    if (!fs::exists(o_.reference_key, ec)) return;
    const auto mine = readText(path), wall_key = readText(o_.reference_key);
    if (mine && wall_key && *mine != *wall_key) {
      set(c, CheckState::kWrong,
          fmt::format("not the wall's key {}: the other nodes would refuse this node's streams; "
                      "copy that key here",
                      o_.reference_key.string()));
    }
  }

  void keysFile(const fs::path& path, NeedCheck& c) {
    if (!regularFile(path, c)) return;
    std::error_code ec;
    const fs::perms p = fs::status(path, ec).permissions();
    if ((p & (fs::perms::group_all | fs::perms::others_all)) != fs::perms::none) {
      return set(c, CheckState::kWrong,
                 fmt::format("mode {} lets group or others at the device keys; chmod 600 it",
                             modeText(p)));
    }
    // stated's own reader, and its refusal of a file without devices.
    auto keys = state::loadKeysFile(path.string());
    if (!keys) return set(c, CheckState::kWrong, keys.error().message());
    if (keys->empty()) return set(c, CheckState::kWrong, "lists no device");
  }

  void dataSet(const fs::path& dir, NeedCheck& c) {
    manifest_.reset();
    manifest_error_.clear();
    if (!fs::exists(dir / dataset::kManifestFile)) {
      manifest_missing_ = true;
      manifest_error_ = "the data set is not there";
      return set(c, CheckState::kMissing,
                 fmt::format("no {}: make it with metawall-prep --wall WALL --node {} --out DIR "
                             "and copy DIR here",
                             (dir / dataset::kManifestFile).string(), node_));
    }
    manifest_missing_ = false;
    auto m = dataset::loadManifest(dir.string());
    if (!m) {
      manifest_error_ = "the data set's manifest is unusable";
      return set(c, CheckState::kWrong, m.error().message());
    }
    // The renderer-independent checks; the foveated ones include the pyramid's levels.
    if (auto b = dataset::checkManifest(*m, dir.string(), wall_, wall::ViewMode::kFoveated); !b) {
      manifest_error_ = "the data set is not this wall's";
      return set(c, CheckState::kWrong, b.error().message());
    }
    c.reason = fmt::format("wall '{}', {}", m->wall_name(), dataset::describeCoverage(*m));
    // Whether it serves this node is the renderers' question (their lines below): a renderer
    // takes any data set that lists its partition. Said here too, since a copy of another node's
    // data set is the likely mistake.
    if (!m->nodes().empty() &&
        std::find(m->nodes().begin(), m->nodes().end(), node_) == m->nodes().end()) {
      c.reason += fmt::format(" (not node {}: see its renderers' partitions)", node_);
    }
    manifest_ = std::move(*m);
  }

  void partitions(const fs::path& dir, NeedCheck& c) {
    const uint32_t id = c.need.renderer_id;
    if (!manifest_) {
      return set(c, manifest_missing_ ? CheckState::kMissing : CheckState::kWrong,
                 fmt::format("renderer {}'s partitions not checked: {}", id, manifest_error_));
    }
    std::vector<std::string> files;
    for (auto mode : {wall::ViewMode::kFoveated, wall::ViewMode::kFullres}) {
      const std::string_view layout = wall::viewModeName(mode);
      dataset::PartitionRefusal why{};
      auto choice = dataset::choosePartition(*manifest_, dir.string(), wall_, id, mode, &why);
      if (!choice) {
        // No entry at all is a partition that is not there; anything else a broken manifest.
        bool listed = false;
        for (const auto& l : manifest_->layouts()) {
          if (l.name() != layout) continue;
          for (const auto& p : l.partitions()) listed = listed || p.renderer_id() == id;
        }
        return set(c, listed ? CheckState::kWrong : CheckState::kMissing,
                   withPrepNodeHint(choice.error(), why).message());
      }
      std::error_code ec;
      if (!fs::exists(choice->path, ec)) {
        return set(
            c, CheckState::kMissing,
            fmt::format("renderer {}'s {} partition {} is not there", id, layout, choice->path));
      }
      if (auto s = dataset::checkPartitionFile(*choice); !s) {
        return set(c, CheckState::kWrong, s.error().message());
      }
      files.push_back(choice->entry.file());
    }
    // Several viewers: the renderer loads every level's partitions, so the node needs them all.
    if (wall_.max_viewers() > 1) {
      auto every = dataset::chooseEveryLevel(*manifest_, dir.string(), wall_);
      if (!every) return set(c, CheckState::kWrong, every.error().message());
      for (const auto& level : *every) {
        for (const auto& choice : level) {
          std::error_code ec;
          if (!fs::exists(choice.path, ec)) {
            return set(c, CheckState::kMissing,
                       fmt::format("renderer {} draws for several viewers and needs every level's "
                                   "partitions: {} is not there",
                                   id, choice.path));
          }
        }
      }
      files.push_back("every level's partitions (several viewers)");
    }
    c.reason = fmt::format("{}", fmt::join(files, ", "));
  }

  static void device(const fs::path& path, NeedCheck& c) {
    const std::string name = path.filename().string();
    std::error_code ec;
    if (name.ends_with("*")) {
      const std::string prefix = name.substr(0, name.size() - 1);
      bool any = false;
      std::vector<std::string> not_devices;
      for (fs::directory_iterator it(path.parent_path(), ec), end; !ec && it != end;
           it.increment(ec)) {
        const std::string entry = it->path().filename().string();
        if (!entry.starts_with(prefix)) continue;
        if (fs::is_character_file(it->path(), ec)) {
          any = true;
          c.reason = (c.reason.empty() ? "" : c.reason + ", ") + entry;
        } else {
          not_devices.push_back(entry);
        }
      }
      if (any) return;
      if (!not_devices.empty()) {
        return set(c, CheckState::kWrong,
                   fmt::format("{} is not a character device", fmt::join(not_devices, ", ")));
      }
      return set(c, CheckState::kMissing,
                 "no such device node: is the GPU's kernel driver loaded (or is the GPU not "
                 "what --gpu says)?");
    }
    if (!present(path, c)) {
      c.reason =
          "no such device node: is the GPU's kernel driver loaded (or is the GPU not what "
          "--gpu, --nvidia-gpus say)?";
      return;
    }
    if (!fs::is_character_file(path, ec)) set(c, CheckState::kWrong, "not a character device");
  }

  const v1::WallFile& wall_;
  const std::string node_;
  const CheckOptions& o_;
  std::optional<v1::DatasetManifest> manifest_;
  bool manifest_missing_ = true;
  std::string manifest_error_ = "no data set item was checked before it";
};

}  // namespace

std::string_view needKindName(NeedKind kind) {
  switch (kind) {
    case NeedKind::kProgram:
      return "program";
    case NeedKind::kWallFile:
      return "wall file";
    case NeedKind::kEnvironment:
      return "environment";
    case NeedKind::kStreamKey:
      return "stream key";
    case NeedKind::kKeysFile:
      return "keys file";
    case NeedKind::kDataSet:
      return "data set";
    case NeedKind::kPartitions:
      return "partitions";
    case NeedKind::kDevice:
      return "device";
    case NeedKind::kUnit:
      return "unit";
    case NeedKind::kUdevRule:
      return "udev rule";
    case NeedKind::kSysusers:
      return "sysusers";
  }
  return "?";  // not reached: every kind is named above
}

std::string_view checkStateName(CheckState state) {
  switch (state) {
    case CheckState::kOk:
      return "ok";
    case CheckState::kMissing:
      return "missing";
    case CheckState::kWrong:
      return "wrong";
  }
  return "?";  // not reached
}

NodeNeeds nodeNeeds(const v1::WallFile& wall, const NodeUnits& units, const UnitOptions& o) {
  NodeNeeds n;
  n.node = o.node;
  n.wall_name = wall.name();
  auto add = [&](NeedKind kind, fs::path path, std::string what, std::string content = {},
                 uint32_t id = 0) {
    n.items.push_back({kind, std::move(path), std::move(what), std::move(content), id});
  };
  if (units.stated) add(NeedKind::kProgram, o.bin_dir / "metawall-stated", "executable: stated");
  if (!units.renderers.empty()) {
    add(NeedKind::kProgram, o.bin_dir / "metawall-renderd",
        fmt::format("executable: renderers {}", idList(units.renderers)));
  }
  if (!units.compositors.empty()) {
    add(NeedKind::kProgram, o.bin_dir / "metawall-compositord",
        fmt::format("executable: compositors {}", idList(units.compositors)));
  }
  if (units.webd) add(NeedKind::kProgram, o.bin_dir / "metawall-webd", "executable: webd");
  // config_dir's files, then the key, in the order units writes them.
  for (const auto& f : units.files) {
    if (*f.path.begin() != "metawall") continue;
    const fs::path rel = f.path.lexically_relative("metawall");
    if (rel == "wall.textproto") {
      add(NeedKind::kWallFile, o.config_dir / rel, "the wall file given to units", f.content);
    } else {
      add(NeedKind::kEnvironment, o.config_dir / rel,
          fmt::format("as units writes it in OUT/{}", f.path.string()), f.content);
    }
  }
  add(NeedKind::kStreamKey, o.config_dir / kStreamKeyFile,
      fmt::format("the wall's key (OUT/metawall/{}), the same on every node, mode 0600, owned by "
                  "root",
                  kStreamKeyFile));
  if (units.stated && !wall.keys_file().empty()) {
    const fs::path keys = wall.keys_file();
    add(NeedKind::kKeysFile, keys.is_absolute() ? keys : o.config_dir / keys,
        "stated's device keys (the wall's keys_file), mode 0600, owned by root");
  }
  if (!units.renderers.empty()) {
    add(NeedKind::kDataSet, o.dataset_dir,
        fmt::format("metawall-prep's data set for wall '{}': the whole wall's, or this node's "
                    "(metawall-prep --node {})",
                    wall.name(), o.node));
    for (uint32_t id : units.renderers) {
      add(NeedKind::kPartitions, o.dataset_dir,
          fmt::format("renderer {}'s partitions, foveated and fullres", id), {}, id);
    }
    if (o.gpu == "mesa") {
      add(NeedKind::kDevice, "/dev/dri/renderD*", "a DRM render node (--gpu mesa)");
    } else if (o.gpu == "nvidia") {
      add(NeedKind::kDevice, "/dev/nvidiactl", "NVIDIA's control device (--gpu nvidia)");
      for (int i = 0; i < o.nvidia_gpus; ++i) {
        add(NeedKind::kDevice, fmt::format("/dev/nvidia{}", i),
            fmt::format("NVIDIA GPU {} of {} (--nvidia-gpus)", i, o.nvidia_gpus));
      }
    }
    // --gpu none: llvmpipe draws on the CPU and opens no device.
  }
  for (const auto& place : kPlaces) {
    for (const auto& f : units.files) {
      if (*f.path.begin() != place.out_dir) continue;
      add(place.kind, fs::path(place.installed) / f.path.lexically_relative(place.out_dir),
          fmt::format("as units writes it in OUT/{}", f.path.string()), f.content);
    }
  }
  return n;
}

std::string checkCommand(const std::string& wall_path, const UnitOptions& o) {
  std::string cmd = fmt::format(
      "metawall-launch units --wall {} --node {} --check --bin-dir {} --config-dir {} --dataset "
      "{} --mode {} --gpu {}",
      wall_path, o.node, o.bin_dir.string(), o.config_dir.string(), o.dataset_dir.string(),
      wall::viewModeName(o.mode), o.gpu);
  if (o.gpu == "nvidia") cmd += fmt::format(" --nvidia-gpus {}", o.nvidia_gpus);
  const UnitOptions defaults;
  if (o.compositor_out != defaults.compositor_out) {
    cmd += fmt::format(" --compositor-out {}", o.compositor_out);
  }
  if (o.usb_group != defaults.usb_group) cmd += fmt::format(" --usb-group {}", o.usb_group);
  return cmd;
}

std::string formatNodeNeeds(const NodeNeeds& needs, const std::string& check_command) {
  std::string out = fmt::format(
      "# What node {} of wall '{}' must have (written by metawall-launch units).\n"
      "# Check it on the node: {}\n",
      needs.node, needs.wall_name, check_command);
  size_t width = 0;
  for (const auto& item : needs.items) width = std::max(width, item.path.string().size());
  for (const auto& item : needs.items) {
    out += fmt::format("{:<11} {:<{}}  {}\n", needKindName(item.kind), item.path.string(), width,
                       item.what);
  }
  return out;
}

std::vector<NeedCheck> checkNodeNeeds(const NodeNeeds& needs, const v1::WallFile& wall,
                                      const CheckOptions& options) {
  Checker checker(wall, needs.node, options);
  std::vector<NeedCheck> checks;
  for (const auto& item : needs.items) checks.push_back(checker.check(item));
  return checks;
}

std::string formatNodeCheck(const NodeNeeds& needs, const std::vector<NeedCheck>& checks) {
  std::string out;
  size_t missing = 0, wrong = 0;
  for (const auto& c : checks) {
    missing += c.state == CheckState::kMissing ? 1 : 0;
    wrong += c.state == CheckState::kWrong ? 1 : 0;
    std::string path = c.need.path.string();
    if (c.need.kind == NeedKind::kPartitions) {
      path = fmt::format("{} renderer {}", path, c.need.renderer_id);
    }
    out += fmt::format("{:<7} {:<11} {}{}\n", checkStateName(c.state), needKindName(c.need.kind),
                       path, c.reason.empty() ? "" : ": " + c.reason);
  }
  if (missing + wrong == 0) {
    out += fmt::format("node {} of wall '{}': all {} ok\n", needs.node, needs.wall_name,
                       checks.size());
  } else {
    out += fmt::format("node {} of wall '{}': {} of {} not ok ({} missing, {} wrong)\n", needs.node,
                       needs.wall_name, missing + wrong, checks.size(), missing, wrong);
  }
  return out;
}

bool allOk(const std::vector<NeedCheck>& checks) {
  for (const auto& c : checks) {
    if (c.state != CheckState::kOk) return false;
  }
  return true;
}

int runNodeCheck(const std::string& wall_path, const UnitOptions& options, const fs::path& root,
                 const fs::path& out_dir) {
  auto wall = wall::loadWallFile(wall_path);
  if (!wall) {
    fmt::print(stderr, "metawall-launch units --check: {}\n", wall.error().message());
    return kExitSetup;
  }
  auto text = readText(wall_path);
  if (!text) {
    fmt::print(stderr, "metawall-launch units --check: {}: cannot read it\n", wall_path);
    return kExitSetup;
  }
  auto units = nodeUnits(*wall, *text, options);
  if (!units) {
    fmt::print(stderr, "metawall-launch units --check: {}\n", units.error().message());
    return kExitSetup;
  }
  if (!root.empty() && !fs::is_directory(root)) {
    fmt::print(stderr, "metawall-launch units --check: --root {}: not a directory\n",
               root.string());
    return kExitSetup;
  }
  const NodeNeeds needs = nodeNeeds(*wall, *units, options);
  CheckOptions co;
  co.root = root;
  if (!out_dir.empty()) co.reference_key = out_dir / "metawall" / kStreamKeyFile;
  const auto checks = checkNodeNeeds(needs, *wall, co);
  fmt::print("{}", formatNodeCheck(needs, checks));
  return allOk(checks) ? 0 : 1;
}

}  // namespace metawall::launch

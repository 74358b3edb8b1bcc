// What a node needs and its check (tools/launch node_check.h), on a tree that stands for the
// node's / (CheckOptions::root): installed here as the install line of `metawall-launch units`
// would, with a real data set from metawall-prep's pipeline, then broken one item at a time.
#include "metawall/launch/node_check.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <set>
#include <string>
#include <vector>

#include <fmt/format.h>

#include "metawall/auth/stream_key.h"
#include "metawall/wall/wall_file.h"
#include "pipeline.h"
#include "temp_dir.h"

namespace metawall::launch {
namespace {

namespace fs = std::filesystem;
using testing::TempDir;
using testing::writeFile;

const std::string kDemoWall = std::string(METAWALL_SOURCE_DIR) + "/deploy/walls/demo-3x3.textproto";

std::string fileText(const fs::path& path) {
  std::ifstream in(path, std::ios::binary);
  return std::string((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
}

// demo-3x3 over two render nodes; render-a also runs stated (signed, with a USB pointer) and the
// compositors, so that its list has every kind of item.
std::string twoNodeWallText() {
  std::string text = fileText(kDemoWall);
  auto replace = [&](const std::string& from, const std::string& to) {
    for (size_t p = text.find(from); p != std::string::npos; p = text.find(from, p + to.size())) {
      text.replace(p, from.size(), to);
    }
  };
  for (int id = 0; id < 6; ++id) {
    replace(
        fmt::format("renderers {{ id: {} host: \"127.0.0.1\" }}", id),
        fmt::format("renderers {{ id: {} host: \"{}\" }}", id, id < 3 ? "render-a" : "render-b"));
  }
  replace("\"127.0.0.1:", "\"render-a:");
  replace("\"tcp:127.0.0.1:", "\"tcp:render-a:");
  text +=
      "usb_pointers { vendor_id: 0x046d product_id: 0xc077 kind: RELATIVE_MOUSE device_id: 50 }\n";
  text += "keys_file: \"keys.txt\"\n";
  return text;
}

class NodeCheckTest : public ::testing::Test {
 protected:
  void SetUp() override {
    wall_text = twoNodeWallText();
    wall_path = writeFile(dir.file("wall.textproto"), wall_text);
    auto w = wall::loadWallFile(wall_path);
    ASSERT_TRUE(w) << w.error().message();
    wall = *w;
    options.node = "render-a";
    options.bin_dir = "/usr/bin";
    options.config_dir = "/etc/metawall";
    options.dataset_dir = "/srv/metawall/dataset";
    options.gpu = "mesa";
    makeNeeds();
    for (const char* sub : {"usr/bin", "etc/metawall", "srv/metawall", "dev/dri"}) {
      fs::create_directories(root / sub);
    }
  }

  void makeNeeds() {
    auto u = nodeUnits(wall, wall_text, options);
    ASSERT_TRUE(u) << u.error().message();
    units = *u;
    needs = nodeNeeds(wall, units, options);
  }

  fs::path at(const fs::path& absolute) const { return root / absolute.relative_path(); }

  // A data set of a small synthetic mesh from metawall-prep's pipeline, for `nodes` (empty: the
  // whole wall), at `out` (replaced).
  void prep(const std::vector<std::string>& nodes, const fs::path& out) {
    prep::PrepOptions o;
    o.wall_path = wall_path;
    o.out_dir = out.string();
    o.source = prep::PrepOptions::Source::kSynthetic;
    o.synthetic_name = "engine";
    o.triangles = 4000;
    o.cluster_size = 32;
    o.threads = 2;
    o.quiet = true;
    o.force = true;
    o.nodes = nodes;
    auto m = prep::runPrep(o);
    ASSERT_TRUE(m) << m.error().message();
  }

  // Everything render-a needs, where the install line puts it.
  void install() {
    for (const auto& item : needs.items) {
      const fs::path path = at(item.path);
      switch (item.kind) {
        case NeedKind::kProgram:
          writeFile(path.string(), "#!/bin/sh\n");
          fs::permissions(path, fs::perms::owner_all | fs::perms::group_read |
                                    fs::perms::group_exec | fs::perms::others_read |
                                    fs::perms::others_exec);
          break;
        case NeedKind::kWallFile:
        case NeedKind::kEnvironment:
        case NeedKind::kUnit:
        case NeedKind::kUdevRule:
        case NeedKind::kSysusers:
          fs::create_directories(path.parent_path());
          writeFile(path.string(), item.content);
          break;
        case NeedKind::kStreamKey: {
          auto key = auth::writeNewStreamKey(path);
          ASSERT_TRUE(key) << key.error().message();
          break;
        }
        case NeedKind::kKeysFile:
          writeFile(path.string(), "# device keys\n50 " + std::string(64, 'a') + "\n");
          fs::permissions(path, fs::perms::owner_read | fs::perms::owner_write);
          break;
        case NeedKind::kDataSet:
          prep({"render-a"}, path);
          break;
        case NeedKind::kPartitions:
          break;  // with the data set
        case NeedKind::kDevice: {
          // A character device without mknod: the tree's device nodes are links to /dev/null.
          const fs::path node =
              path.filename() == "renderD*" ? path.parent_path() / "renderD128" : path;
          std::error_code ec;
          if (!fs::exists(fs::symlink_status(node, ec))) fs::create_symlink("/dev/null", node);
          break;
        }
      }
    }
  }

  std::vector<NeedCheck> check(const fs::path& reference_key = {}) const {
    CheckOptions o;
    o.root = root;
    o.reference_key = reference_key;
    return checkNodeNeeds(needs, wall, o);
  }

  // The check of the item of `kind` whose path ends with `path_end` (and of renderer `id`, for
  // partitions).
  static NeedCheck find(const std::vector<NeedCheck>& checks, NeedKind kind,
                        const std::string& path_end, uint32_t id = 0) {
    for (const auto& c : checks) {
      if (c.need.kind != kind || !c.need.path.string().ends_with(path_end)) continue;
      if (kind == NeedKind::kPartitions && c.need.renderer_id != id) continue;
      return c;
    }
    ADD_FAILURE() << "no " << needKindName(kind) << " item " << path_end;
    return {};
  }

  // Expects exactly the item of `kind` / `path_end` not ok, in `state`, saying `reason`; every
  // other item ok.
  void expectOnly(NeedKind kind, const std::string& path_end, CheckState state,
                  const std::string& reason, uint32_t id = 0) const {
    const auto checks = check();
    const NeedCheck c = find(checks, kind, path_end, id);
    EXPECT_EQ(c.state, state) << formatNodeCheck(needs, checks);
    EXPECT_NE(c.reason.find(reason), std::string::npos)
        << "expected '" << reason << "' in: " << c.reason;
    size_t not_ok = 0;
    for (const auto& other : checks) not_ok += other.state != CheckState::kOk ? 1 : 0;
    EXPECT_EQ(not_ok, 1u) << formatNodeCheck(needs, checks);
    EXPECT_FALSE(allOk(checks));
    const std::string text = formatNodeCheck(needs, checks);
    EXPECT_NE(text.find(fmt::format("{:<7} {:<11} ", checkStateName(state), needKindName(kind))),
              std::string::npos)
        << text;
    EXPECT_NE(text.find("1 of " + std::to_string(checks.size()) + " not ok"), std::string::npos)
        << text;
  }

  TempDir dir;
  const fs::path root = dir / "root";
  std::string wall_text, wall_path;
  v1::WallFile wall;
  UnitOptions options;
  NodeUnits units;
  NodeNeeds needs;
};

TEST_F(NodeCheckTest, ListsEveryKindOfItemTheNodeNeeds) {
  std::set<NeedKind> kinds;
  for (const auto& item : needs.items) kinds.insert(item.kind);
  EXPECT_EQ(kinds.size(), 11u) << formatNodeNeeds(needs, "");
  const std::string text = formatNodeNeeds(needs, checkCommand(wall_path, options));
  for (const char* line :
       {"program     /usr/bin/metawall-stated", "program     /usr/bin/metawall-renderd",
        "program     /usr/bin/metawall-compositord", "wall file   /etc/metawall/wall.textproto",
        "environment /etc/metawall/renderd-2.env", "environment /etc/metawall/stated.env",
        "stream key  /etc/metawall/stream.key", "keys file   /etc/metawall/keys.txt",
        "data set    /srv/metawall/dataset", "device      /dev/dri/renderD*",
        "unit        /etc/systemd/system/metawall-renderd@.service",
        "unit        /etc/systemd/system/metawall-stated.service.d/keys.conf",
        "unit        /etc/systemd/system/metawall.target", "udev rule   /etc/udev/rules.d/",
        "sysusers    /etc/sysusers.d/metawall.conf"}) {
    EXPECT_NE(text.find(line), std::string::npos) << line << " in:\n" << text;
  }
  for (uint32_t id = 0; id < 3; ++id) {
    EXPECT_NE(text.find(fmt::format("renderer {}'s partitions, foveated and fullres", id)),
              std::string::npos)
        << text;
  }
  EXPECT_EQ(text.find("renderer 3's"), std::string::npos) << text;
  EXPECT_NE(text.find("# Check it on the node: metawall-launch units --wall " + wall_path +
                      " --node render-a --check --bin-dir /usr/bin --config-dir /etc/metawall "
                      "--dataset /srv/metawall/dataset --mode foveated --gpu mesa\n"),
            std::string::npos)
      << text;
}

TEST_F(NodeCheckTest, ARenderNodeNeedsNoStatedNorItsKeysAndEachGpuItsDevices) {
  options.node = "render-b";
  options.gpu = "nvidia";
  options.nvidia_gpus = 2;
  makeNeeds();
  const std::string text = formatNodeNeeds(needs, "");
  for (const char* absent : {"metawall-stated", "metawall-compositord", "keys.txt", "sysusers",
                             "udev", "renderD*", "renderer 0's"}) {
    EXPECT_EQ(text.find(absent), std::string::npos) << absent << " in:\n" << text;
  }
  for (const char* present : {"/dev/nvidiactl", "/dev/nvidia0", "/dev/nvidia1",
                              "renderer 5's partitions", "renderd-3.env"}) {
    EXPECT_NE(text.find(present), std::string::npos) << present << " in:\n" << text;
  }
  EXPECT_EQ(text.find("/dev/nvidia2"), std::string::npos) << text;
  options.gpu = "none";  // llvmpipe: no device at all
  makeNeeds();
  for (const auto& item : needs.items) EXPECT_NE(item.kind, NeedKind::kDevice) << item.path;
}

TEST_F(NodeCheckTest, EveryItemOfAnInstalledNodeIsOk) {
  install();
  const auto checks = check();
  EXPECT_TRUE(allOk(checks)) << formatNodeCheck(needs, checks);
  EXPECT_EQ(checks.size(), needs.items.size());
  const std::string text = formatNodeCheck(needs, checks);
  EXPECT_NE(text.find(fmt::format("node render-a of wall 'demo-3x3': all {} ok\n", checks.size())),
            std::string::npos)
      << text;
  EXPECT_NE(
      text.find("ok      data set    /srv/metawall/dataset: wall 'demo-3x3', node render-a\n"),
      std::string::npos)
      << text;
  EXPECT_NE(text.find("ok      partitions  /srv/metawall/dataset renderer 1: "
                      "foveated/renderer_01.mwpart, fullres/renderer_01.mwpart"),
            std::string::npos)
      << text;
  // The whole wall's data set serves the node as well.
  prep({}, at(options.dataset_dir));
  const auto whole = check();
  EXPECT_TRUE(allOk(whole)) << formatNodeCheck(needs, whole);
  EXPECT_NE(find(whole, NeedKind::kDataSet, "dataset").reason.find("the whole wall"),
            std::string::npos);
}

TEST_F(NodeCheckTest, MissingOrNonExecutableProgram) {
  install();
  fs::permissions(at("/usr/bin/metawall-compositord"), fs::perms::owner_read);
  expectOnly(NeedKind::kProgram, "metawall-compositord", CheckState::kWrong,
             "not executable (mode 0400)");
  fs::remove(at("/usr/bin/metawall-compositord"));
  expectOnly(NeedKind::kProgram, "metawall-compositord", CheckState::kMissing, "not there");
}

TEST_F(NodeCheckTest, WallFileOfAnotherWallOrWrittenDifferently) {
  install();
  const fs::path installed = at("/etc/metawall/wall.textproto");
  writeFile(installed.string(), wall_text + "# a note\n");
  expectOnly(NeedKind::kWallFile, "wall.textproto", CheckState::kWrong,
             "differs from the wall file given to units (line");
  std::string other = wall_text;
  other.replace(other.find("viewer_distance_m: "), 19, "viewer_distance_m: 1");
  writeFile(installed.string(), other);
  expectOnly(NeedKind::kWallFile, "wall.textproto", CheckState::kWrong, "it is wall 'demo-3x3'");
  fs::remove(installed);
  expectOnly(NeedKind::kWallFile, "wall.textproto", CheckState::kMissing, "not there");
}

TEST_F(NodeCheckTest, EnvironmentFileMissingOrEdited) {
  install();
  const fs::path env = at("/etc/metawall/renderd-1.env");
  std::string text = fileText(env);
  text.replace(text.find("METAWALL_MODE=\"foveated\""), 24, "METAWALL_MODE=\"fullres\"");
  writeFile(env.string(), text);
  expectOnly(NeedKind::kEnvironment, "renderd-1.env", CheckState::kWrong,
             "is 'METAWALL_MODE=\"fullres\"', units writes 'METAWALL_MODE=\"foveated\"'");
  fs::remove(env);
  expectOnly(NeedKind::kEnvironment, "renderd-1.env", CheckState::kMissing, "not there");
}

TEST_F(NodeCheckTest, StreamKeyThatOthersMayReadOrThatIsNotTheWalls) {
  install();
  const fs::path key = at("/etc/metawall/stream.key");
  fs::permissions(key, fs::perms::owner_read | fs::perms::owner_write | fs::perms::group_read |
                           fs::perms::others_read);
  expectOnly(NeedKind::kStreamKey, "stream.key", CheckState::kWrong, "mode 0644");
  fs::permissions(key, fs::perms::owner_read | fs::perms::owner_write);
  // Another key than the one units made for the wall: the other nodes hold that one.
  const fs::path wall_key = dir / "out" / "metawall" / "stream.key";
  fs::create_directories(wall_key.parent_path());
  ASSERT_TRUE(auth::writeNewStreamKey(wall_key));
  auto checks = check(wall_key);
  const NeedCheck c = find(checks, NeedKind::kStreamKey, "stream.key");
  EXPECT_EQ(c.state, CheckState::kWrong);
  EXPECT_NE(c.reason.find("not the wall's key " + wall_key.string()), std::string::npos)
      << c.reason;
  fs::copy_file(wall_key, key, fs::copy_options::overwrite_existing);
  checks = check(wall_key);
  EXPECT_TRUE(allOk(checks)) << formatNodeCheck(needs, checks);
  fs::remove(key);
  expectOnly(NeedKind::kStreamKey, "stream.key", CheckState::kMissing, "not there");
}

TEST_F(NodeCheckTest, KeysFileThatOthersMayReadOrThatStatedRefuses) {
  install();
  const fs::path keys = at("/etc/metawall/keys.txt");
  fs::permissions(keys, fs::perms::owner_read | fs::perms::owner_write | fs::perms::others_read);
  expectOnly(NeedKind::kKeysFile, "keys.txt", CheckState::kWrong, "mode 0604");
  fs::permissions(keys, fs::perms::owner_read | fs::perms::owner_write);
  writeFile(keys.string(), "50 abcd\n");
  expectOnly(NeedKind::kKeysFile, "keys.txt", CheckState::kWrong, "keys.txt:1:");
  fs::remove(keys);
  expectOnly(NeedKind::kKeysFile, "keys.txt", CheckState::kMissing, "not there");
}

TEST_F(NodeCheckTest, DataSetOfAnotherWallIsWrongAndItsPartitionsUnchecked) {
  install();
  const fs::path manifest = at("/srv/metawall/dataset/manifest.textproto");
  std::string text = fileText(manifest);
  const size_t at_fp = text.find("wall_fingerprint: ");
  ASSERT_NE(at_fp, std::string::npos);
  text.replace(at_fp, text.find('\n', at_fp) - at_fp, "wall_fingerprint: 1");
  writeFile(manifest.string(), text);
  const auto checks = check();
  const NeedCheck d = find(checks, NeedKind::kDataSet, "dataset");
  EXPECT_EQ(d.state, CheckState::kWrong);
  EXPECT_NE(d.reason.find("data set made for wall 'demo-3x3' (fingerprint 0x0000000000000001)"),
            std::string::npos)
      << d.reason;
  for (uint32_t id = 0; id < 3; ++id) {
    const NeedCheck p = find(checks, NeedKind::kPartitions, "dataset", id);
    EXPECT_EQ(p.state, CheckState::kWrong);
    EXPECT_NE(p.reason.find("not checked: the data set is not this wall's"), std::string::npos)
        << p.reason;
  }
  fs::remove_all(at("/srv/metawall/dataset"));
  const auto gone = check();
  EXPECT_EQ(find(gone, NeedKind::kDataSet, "dataset").state, CheckState::kMissing);
  EXPECT_NE(find(gone, NeedKind::kDataSet, "dataset")
                .reason.find("metawall-prep --wall WALL "
                             "--node render-a"),
            std::string::npos);
  EXPECT_EQ(find(gone, NeedKind::kPartitions, "dataset", 2).state, CheckState::kMissing);
}

TEST_F(NodeCheckTest, ARenderersPartitionMissingOrNotTheOneTheManifestLists) {
  install();
  const fs::path data = at("/srv/metawall/dataset");
  // Another renderer's file in its place: the renderers' check compares it with the manifest.
  fs::copy_file(data / "foveated/renderer_00.mwpart", data / "foveated/renderer_02.mwpart",
                fs::copy_options::overwrite_existing);
  expectOnly(NeedKind::kPartitions, "dataset", CheckState::kWrong,
             "not the partition the manifest lists", 2);
  fs::remove(data / "foveated/renderer_02.mwpart");
  expectOnly(NeedKind::kPartitions, "dataset", CheckState::kMissing,
             "renderer 2's foveated partition", 2);
}

TEST_F(NodeCheckTest, AnotherNodesDataSetLacksThisNodesPartitions) {
  install();
  prep({"render-b"}, at(options.dataset_dir));
  const auto checks = check();
  const NeedCheck d = find(checks, NeedKind::kDataSet, "dataset");
  EXPECT_EQ(d.state, CheckState::kOk);
  EXPECT_NE(d.reason.find("node render-b (not node render-a"), std::string::npos) << d.reason;
  for (uint32_t id = 0; id < 3; ++id) {
    const NeedCheck p = find(checks, NeedKind::kPartitions, "dataset", id);
    EXPECT_EQ(p.state, CheckState::kMissing) << formatNodeCheck(needs, checks);
    EXPECT_NE(p.reason.find(fmt::format("was written for node render-b and has no partition for "
                                        "renderer {}, which runs on host render-a: give this "
                                        "renderer the data set of its own node or the whole "
                                        "wall's (metawall-prep --node HOST writes a node's data "
                                        "set)",
                                        id)),
              std::string::npos)
        << p.reason;
  }
  EXPECT_NE(formatNodeCheck(needs, checks).find("3 of"), std::string::npos);
}

// Several viewers: each renderer loads every level's partitions, so a node's own data set is
// not enough; the whole wall's is.
TEST_F(NodeCheckTest, SeveralViewersNeedTheWholeWallsDataSetOnEveryRenderNode) {
  wall_text += "max_viewers: 2\n";
  wall_path = writeFile(dir.file("wall.textproto"), wall_text);
  auto w = wall::loadWallFile(wall_path);
  ASSERT_TRUE(w) << w.error().message();
  wall = *w;
  makeNeeds();
  install();  // render-a's own data set
  auto checks = check();
  for (uint32_t id = 0; id < 3; ++id) {
    const NeedCheck p = find(checks, NeedKind::kPartitions, "dataset", id);
    EXPECT_EQ(p.state, CheckState::kWrong) << formatNodeCheck(needs, checks);
    EXPECT_NE(p.reason.find("several viewers need the whole wall's data set on every render node"),
              std::string::npos)
        << p.reason;
  }
  prep({}, at(options.dataset_dir));
  checks = check();
  for (uint32_t id = 0; id < 3; ++id) {
    const NeedCheck p = find(checks, NeedKind::kPartitions, "dataset", id);
    EXPECT_EQ(p.state, CheckState::kOk) << formatNodeCheck(needs, checks);
    EXPECT_NE(p.reason.find("every level's partitions (several viewers)"), std::string::npos)
        << p.reason;
  }
}

TEST_F(NodeCheckTest, GpuDeviceNodesMissingOrNotDevices) {
  install();
  fs::remove(at("/dev/dri/renderD128"));
  expectOnly(NeedKind::kDevice, "renderD*", CheckState::kMissing, "no such device node");
  writeFile(at("/dev/dri/renderD128").string(), "");
  expectOnly(NeedKind::kDevice, "renderD*", CheckState::kWrong,
             "renderD128 is not a character device");
  options.gpu = "nvidia";
  options.nvidia_gpus = 2;
  makeNeeds();
  install();  // the nvidia units and device nodes
  EXPECT_TRUE(allOk(check()));
  fs::remove(at("/dev/nvidia1"));
  expectOnly(NeedKind::kDevice, "/dev/nvidia1", CheckState::kMissing, "no such device node");
  writeFile(at("/dev/nvidia1").string(), "");
  expectOnly(NeedKind::kDevice, "/dev/nvidia1", CheckState::kWrong, "not a character device");
}

TEST_F(NodeCheckTest, UnitThatDiffersFromWhatUnitsWritesOrIsNotInstalled) {
  install();
  const fs::path unit = at("/etc/systemd/system/metawall-renderd@.service");
  std::string text = fileText(unit);
  text.replace(text.find("DeviceAllow=char-drm rw"), 23, "DeviceAllow=char-drm r");
  writeFile(unit.string(), text);
  expectOnly(NeedKind::kUnit, "metawall-renderd@.service", CheckState::kWrong,
             "is 'DeviceAllow=char-drm r', units writes 'DeviceAllow=char-drm rw'");
  fs::remove(unit);
  expectOnly(NeedKind::kUnit, "metawall-renderd@.service", CheckState::kMissing, "not there");
  writeFile(unit.string(),
            find(check(), NeedKind::kUnit, "metawall-renderd@.service").need.content);
  fs::remove(at("/etc/sysusers.d/metawall.conf"));
  expectOnly(NeedKind::kSysusers, "metawall.conf", CheckState::kMissing, "not there");
}

}  // namespace
}  // namespace metawall::launch

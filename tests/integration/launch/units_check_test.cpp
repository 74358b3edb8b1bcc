// `metawall-launch units --check` as an operator runs it on a node: the real programs, a tree that
// stands for the node's / (--root) into which the test installs what `metawall-launch units` wrote
// (as its install line copies it) and a `metawall-prep --node` data set, then breaks it.
#include <gtest/gtest.h>

#include <filesystem>
#include <string>
#include <vector>

#include <fmt/format.h>

#include "launch_support.h"
#include "run_program.h"
#include "temp_dir.h"

namespace metawall::testing {
namespace {

namespace fs = std::filesystem;

const std::string kDemoWall = std::string(METAWALL_SOURCE_DIR) + "/deploy/walls/demo-3x3.textproto";

// demo-3x3 on three nodes: stated and the compositors on 10.0.0.1, renderers 0..2 on 10.0.0.2,
// 3..5 on 10.0.0.3.
std::string threeNodeWall() {
  std::string text = fileText(kDemoWall);
  auto replace = [&](const std::string& from, const std::string& to) {
    for (size_t p = text.find(from); p != std::string::npos; p = text.find(from, p + to.size())) {
      text.replace(p, from.size(), to);
    }
  };
  for (int id = 0; id < 6; ++id) {
    replace(fmt::format("renderers {{ id: {} host: \"127.0.0.1\" }}", id),
            fmt::format("renderers {{ id: {} host: \"10.0.0.{}\" }}", id, id < 3 ? 2 : 3));
  }
  replace("\"127.0.0.1:", "\"10.0.0.1:");
  replace("\"tcp:127.0.0.1:", "\"tcp:10.0.0.1:");
  return text;
}

class UnitsCheckTest : public ::testing::Test {
 protected:
  void SetUp() override {
    wall = writeFile(dir.file("wall.textproto"), threeNodeWall());
    for (const char* sub :
         {"opt/metawall/bin", "etc/metawall", "etc/systemd/system", "srv/metawall", "dev/dri"}) {
      fs::create_directories(root / sub);
    }
  }

  std::vector<std::string> unitsArgs(const std::string& node) const {
    return {binPath("metawall-launch"),
            "units",
            "--wall",
            wall,
            "--node",
            node,
            "--bin-dir",
            "/opt/metawall/bin",
            "--config-dir",
            "/etc/metawall",
            "--dataset",
            "/srv/metawall/dataset",
            "--gpu",
            "mesa"};
  }

  ProgramResult check(const std::string& node) const {
    auto args = unitsArgs(node);
    args.insert(args.end(), {"--check", "--root", root.string(), "--out", out.string()});
    return runProgram(args, 60);
  }

  // What the install line of `units` does, into the tree: units into etc/systemd/system, the wall
  // copy and environment files into the configuration directory, the key with mode 0600.
  void install() const {
    fs::copy(out / "systemd", root / "etc/systemd/system",
             fs::copy_options::recursive | fs::copy_options::overwrite_existing);
    for (const auto& e : fs::directory_iterator(out / "metawall")) {
      const std::string name = e.path().filename().string();
      if (name == "wall.textproto" || name.ends_with(".env")) {
        fs::copy_file(e.path(), root / "etc/metawall" / name, fs::copy_options::overwrite_existing);
      }
    }
    fs::copy_file(out / "metawall/stream.key", root / "etc/metawall/stream.key",
                  fs::copy_options::overwrite_existing);
    fs::permissions(root / "etc/metawall/stream.key",
                    fs::perms::owner_read | fs::perms::owner_write);
    // The programs: links to the ones built, which is what the check follows.
    fs::create_symlink(binPath("metawall-renderd"), root / "opt/metawall/bin/metawall-renderd");
    // The GPU's render node: a link to a character device, as no test may mknod.
    fs::create_symlink("/dev/null", root / "dev/dri/renderD128");
  }

  ProgramResult prepNode(const std::string& node) const {
    return runProgram(
        {binPath("metawall-prep"), "--wall", wall, "--out", dataset.string(), "--synthetic",
         "engine", "--triangles", "4000", "--cluster", "32", "--node", node, "--quiet", "--force"},
        120);
  }

  TempDir dir;
  const fs::path out = dir / "units";
  const fs::path root = dir / "root";
  const fs::path dataset = root / "srv/metawall/dataset";
  std::string wall;
};

TEST_F(UnitsCheckTest, ChecksARenderNodeInstalledFromUnitsAndAPrepNodeDataSet) {
  auto args = unitsArgs("10.0.0.2");
  args.insert(args.end(), {"--out", out.string()});
  auto units = runProgram(args, 60);
  ASSERT_EQ(units.exit_code, 0) << units.out << units.err;
  // The list, on stdout and as a file, with every item the node needs.
  const std::string needs = fileText(out / "NODE-NEEDS.txt");
  ASSERT_FALSE(needs.empty());
  EXPECT_NE(units.out.find(needs), std::string::npos) << units.out;
  for (const char* line :
       {"program     /opt/metawall/bin/metawall-renderd",
        "wall file   /etc/metawall/wall.textproto", "environment /etc/metawall/renderd-2.env",
        "stream key  /etc/metawall/stream.key", "data set    /srv/metawall/dataset",
        "device      /dev/dri/renderD*",
        "unit        /etc/systemd/system/metawall-renderd@.service",
        "unit        /etc/systemd/system/metawall.target",
        "# Check it on the node: metawall-launch units --wall "}) {
    EXPECT_NE(needs.find(line), std::string::npos) << line << " in:\n" << needs;
  }
  EXPECT_EQ(needs.find("metawall-stated"), std::string::npos) << needs;
  EXPECT_EQ(needs.find("renderd-3.env"), std::string::npos) << needs;

  // Nothing installed yet: every item missing, exit 1.
  auto bare = check("10.0.0.2");
  EXPECT_EQ(bare.exit_code, 1) << bare.out << bare.err;
  EXPECT_NE(bare.out.find("missing data set    /srv/metawall/dataset: no "), std::string::npos)
      << bare.out;
  EXPECT_EQ(bare.out.find("ok      "), std::string::npos) << bare.out;

  install();
  ASSERT_EQ(prepNode("10.0.0.2").exit_code, 0);
  auto good = check("10.0.0.2");
  EXPECT_EQ(good.exit_code, 0) << good.out << good.err;
  // One line per item of the list (less its two header lines), then the summary.
  size_t items = 0, lines = 0;
  for (char c : needs) items += c == '\n' ? 1 : 0;
  for (char c : good.out) lines += c == '\n' ? 1 : 0;
  EXPECT_EQ(lines, items - 2 + 1) << good.out;
  EXPECT_NE(good.out.find(fmt::format("node 10.0.0.2 of wall 'demo-3x3': all {} ok", items - 2)),
            std::string::npos)
      << good.out;
  EXPECT_NE(good.out.find("ok      data set    /srv/metawall/dataset: wall 'demo-3x3', node "
                          "10.0.0.2\n"),
            std::string::npos)
      << good.out;
  EXPECT_NE(good.out.find("ok      partitions  /srv/metawall/dataset renderer 2: "
                          "foveated/renderer_02.mwpart, fullres/renderer_02.mwpart\n"),
            std::string::npos)
      << good.out;

  // A key others may read, a partition gone, a unit edited: each said, exit 1.
  fs::permissions(root / "etc/metawall/stream.key", fs::perms::group_read | fs::perms::others_read,
                  fs::perm_options::add);
  fs::remove(dataset / "fullres/renderer_01.mwpart");
  {
    const fs::path unit = root / "etc/systemd/system/metawall.target";
    writeFile(unit.string(), fileText(unit) + "# local change\n");
  }
  auto broken = check("10.0.0.2");
  EXPECT_EQ(broken.exit_code, 1) << broken.out << broken.err;
  for (const char* line :
       {"wrong   stream key  /etc/metawall/stream.key: ", "mode 0644 lets others read it",
        "missing partitions  /srv/metawall/dataset renderer 1: renderer 1's fullres partition ",
        "wrong   unit        /etc/systemd/system/metawall.target: differs from what units writes "
        "(line ",
        "3 of "}) {
    EXPECT_NE(broken.out.find(line), std::string::npos) << line << " in:\n" << broken.out;
  }

  // The other render node's data set here: its partitions are not this node's.
  fs::permissions(root / "etc/metawall/stream.key", fs::perms::owner_read | fs::perms::owner_write);
  {
    const fs::path unit = root / "etc/systemd/system/metawall.target";
    fs::copy_file(out / "systemd/metawall.target", unit, fs::copy_options::overwrite_existing);
  }
  ASSERT_EQ(prepNode("10.0.0.3").exit_code, 0);
  auto other = check("10.0.0.2");
  EXPECT_EQ(other.exit_code, 1) << other.out << other.err;
  EXPECT_NE(other.out.find("was written for node 10.0.0.3 and has no partition for renderer 0, "
                           "which runs on host 10.0.0.2"),
            std::string::npos)
      << other.out;
  EXPECT_NE(other.out.find("3 of "), std::string::npos) << other.out;

  // Put right, all is ok again.
  ASSERT_EQ(prepNode("10.0.0.2").exit_code, 0);
  auto fixed = check("10.0.0.2");
  EXPECT_EQ(fixed.exit_code, 0) << fixed.out << fixed.err;
}

TEST_F(UnitsCheckTest, BadCommandLinesAreRefused) {
  // A node that runs nothing: the wall's hosts are named.
  auto nothing = check("10.0.0.9");
  EXPECT_EQ(nothing.exit_code, 3) << nothing.out << nothing.err;
  EXPECT_NE(nothing.err.find("node 10.0.0.9 runs no daemon"), std::string::npos) << nothing.err;
  // --root without --check, and units without --out, write nothing.
  auto args = unitsArgs("10.0.0.2");
  auto no_out = runProgram(args, 30);
  EXPECT_EQ(no_out.exit_code, 2) << no_out.err;
  EXPECT_NE(no_out.err.find("--out is required"), std::string::npos) << no_out.err;
  args.insert(args.end(), {"--out", out.string(), "--root", root.string()});
  auto root_only = runProgram(args, 30);
  EXPECT_EQ(root_only.exit_code, 2) << root_only.err;
  EXPECT_NE(root_only.err.find("--root goes with --check"), std::string::npos) << root_only.err;
  EXPECT_FALSE(fs::exists(out));
}

}  // namespace
}  // namespace metawall::testing

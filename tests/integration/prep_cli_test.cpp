// metawall-prep as a user runs it: real processes, real files. Every bad input must give a clear
// message, a non-zero exit and no output directory.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <string>

#include <fmt/format.h>

#include "run_program.h"
#include "temp_dir.h"

namespace metawall::testing {
namespace {

namespace fs = std::filesystem;

const std::string kWalls = std::string(METAWALL_SOURCE_DIR) + "/deploy/walls/";

class PrepCli : public ::testing::Test {
 protected:
  std::string path(const std::string& name) const { return dir_.file(name); }

  void write(const std::string& name, const std::string& bytes) const {
    writeFile(path(name), bytes);
  }

  ProgramResult prep(std::vector<std::string> args) const {
    args.insert(args.begin(), binPath("metawall-prep"));
    return runProgram(args);
  }

  // A UV sphere as OFF text: `rings` x `segments` quads split in two.
  static std::string sphereOff(int rings, int segments) {
    std::string v;
    std::string f;
    int nv = 0;
    for (int r = 0; r <= rings; ++r) {
      for (int s = 0; s < segments; ++s) {
        const double th = M_PI * r / rings;
        const double ph = 2 * M_PI * s / segments;
        v += fmt::format("{} {} {}\n", std::sin(th) * std::cos(ph), std::sin(th) * std::sin(ph),
                         std::cos(th));
        ++nv;
      }
    }
    int nf = 0;
    for (int r = 0; r < rings; ++r) {
      for (int s = 0; s < segments; ++s) {
        const int a = r * segments + s;
        const int b = r * segments + (s + 1) % segments;
        const int c = a + segments;
        const int d = b + segments;
        if (r > 0) {
          f += fmt::format("3 {} {} {}\n", a, c, b);
          ++nf;
        }
        if (r < rings - 1) {
          f += fmt::format("3 {} {} {}\n", b, c, d);
          ++nf;
        }
      }
    }
    return fmt::format("OFF\n{} {} 0\n{}{}", nv, nf, v, f);
  }

  // Expects a failure that says `what` and left no output (nor a staging directory) behind.
  void expectRefused(const ProgramResult& r, const std::string& what) const {
    EXPECT_FALSE(r.timed_out);
    EXPECT_NE(r.exit_code, 0) << r.err;
    EXPECT_NE(r.err.find(what), std::string::npos) << "stderr: " << r.err;
    EXPECT_FALSE(fs::exists(path("out")));
    for (const auto& e : fs::directory_iterator(dir_.path())) {
      EXPECT_EQ(e.path().filename().string().find(".out.tmp"), std::string::npos) << e.path();
    }
  }

  TempDir dir_;
};

TEST_F(PrepCli, HasHelpAndVersion) {
  auto help = prep({"--help"});
  EXPECT_EQ(help.exit_code, 0);
  EXPECT_NE(help.out.find("--synthetic"), std::string::npos);
  auto version = prep({"--version"});
  EXPECT_EQ(version.exit_code, 0);
  EXPECT_NE(version.out.find("metawall-prep"), std::string::npos);
}

TEST_F(PrepCli, PlanPrintsThePapersPartitionSizes) {
  auto r = prep({"plan", "--wall", kWalls + "paper-3x3.textproto", "--triangles", "9124090"});
  ASSERT_EQ(r.exit_code, 0) << r.err;
  EXPECT_NE(r.out.find("9,124,090"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("1,303,441-1,303,442"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("0-6"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("7-8"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("912,409 each"), std::string::npos) << r.out;
}

TEST_F(PrepCli, BuildsAMeshIntoBothLayouts) {
  write("sphere.off", sphereOff(40, 60));
  auto r = prep({"--wall", kWalls + "demo-3x3.textproto", "--out", path("out"), "--mesh",
                 path("sphere.off"), "--cluster", "16", "--quiet"});
  ASSERT_EQ(r.exit_code, 0) << r.err;
  EXPECT_TRUE(fs::exists(path("out/manifest.textproto")));
  for (int id = 0; id < 6; ++id) {
    EXPECT_TRUE(fs::exists(path(fmt::format("out/foveated/renderer_{:02}.mwpart", id))));
    EXPECT_TRUE(fs::exists(path(fmt::format("out/fullres/renderer_{:02}.mwpart", id))));
  }
  std::ifstream in(path("out/manifest.textproto"));
  const std::string manifest((std::istreambuf_iterator<char>(in)), {});
  EXPECT_NE(manifest.find("wall_name: \"demo-3x3\""), std::string::npos) << manifest;
  EXPECT_NE(manifest.find("name: \"fullres\""), std::string::npos);

  // A second run refuses to overwrite, --force replaces.
  auto again = prep({"--wall", kWalls + "demo-3x3.textproto", "--out", path("out"), "--mesh",
                     path("sphere.off"), "--quiet"});
  EXPECT_NE(again.exit_code, 0);
  EXPECT_NE(again.err.find("pass --force"), std::string::npos) << again.err;
  auto forced = prep({"--wall", kWalls + "demo-3x3.textproto", "--out", path("out"), "--mesh",
                      path("sphere.off"), "--quiet", "--force"});
  EXPECT_EQ(forced.exit_code, 0) << forced.err;
}

TEST_F(PrepCli, BuildsARawVolume) {
  const int n = 40;
  std::string voxels(static_cast<size_t>(n * n * n), '\0');
  for (int z = 0; z < n; ++z) {
    for (int y = 0; y < n; ++y) {
      for (int x = 0; x < n; ++x) {
        const double d = std::hypot(x - n / 2.0, y - n / 2.0, z - n / 2.0);
        voxels[static_cast<size_t>(x + n * (y + n * z))] = static_cast<char>(d < 15 ? 200 : 0);
      }
    }
  }
  write("ball.raw", voxels);
  auto r =
      prep({"--wall", kWalls + "demo-3x3.textproto", "--out", path("out"), "--volume",
            path("ball.raw"), "--dims", "40,40,40", "--type", "u8", "--iso", "100", "--quiet"});
  ASSERT_EQ(r.exit_code, 0) << r.err;
  EXPECT_TRUE(fs::exists(path("out/manifest.textproto")));
}

TEST_F(PrepCli, BuildsASyntheticDataSetAndPrintsThePlan) {
  auto r = prep({"--wall", kWalls + "demo-3x3.textproto", "--out", path("out"), "--synthetic",
                 "engine", "--triangles", "20000"});
  ASSERT_EQ(r.exit_code, 0) << r.err;
  EXPECT_NE(r.err.find("LOD level 1"), std::string::npos) << r.err;
  EXPECT_NE(r.err.find("triangles/renderer"), std::string::npos) << r.err;
  EXPECT_TRUE(fs::exists(path("out/foveated/renderer_05.mwpart")));
}

TEST_F(PrepCli, RefusesTruncatedMesh) {
  const std::string off = sphereOff(10, 10);
  write("cut.off", off.substr(0, off.size() / 2));
  expectRefused(prep({"--wall", kWalls + "demo-3x3.textproto", "--out", path("out"), "--mesh",
                      path("cut.off")}),
                "cut.off");
}

TEST_F(PrepCli, RefusesGarbageMesh) {
  write("junk.ply", "this is not a mesh\x01\x02\x03");
  expectRefused(prep({"--wall", kWalls + "demo-3x3.textproto", "--out", path("out"), "--mesh",
                      path("junk.ply")}),
                "junk.ply");
}

TEST_F(PrepCli, RefusesNonFiniteCoordinates) {
  write("nan.off", "OFF\n3 1 0\n0 0 0\n1 nan 0\n0 1 0\n3 0 1 2\n");
  expectRefused(prep({"--wall", kWalls + "demo-3x3.textproto", "--out", path("out"), "--mesh",
                      path("nan.off")}),
                "nan.off");
  write("inf.off", "OFF\n3 1 0\n0 0 0\n1 inf 0\n0 1 0\n3 0 1 2\n");
  expectRefused(prep({"--wall", kWalls + "demo-3x3.textproto", "--out", path("out"), "--mesh",
                      path("inf.off")}),
                "inf.off");
}

TEST_F(PrepCli, RefusesVolumeOfTheWrongSize) {
  write("small.raw", std::string(1000, '\x10'));
  expectRefused(prep({"--wall", kWalls + "demo-3x3.textproto", "--out", path("out"), "--volume",
                      path("small.raw"), "--dims", "10,10,11", "--type", "u8", "--iso", "5"}),
                "small.raw");
}

TEST_F(PrepCli, RefusesIsoValueWithoutSurface) {
  write("flat.raw", std::string(1000, '\x10'));
  expectRefused(prep({"--wall", kWalls + "demo-3x3.textproto", "--out", path("out"), "--volume",
                      path("flat.raw"), "--dims", "10,10,10", "--type", "u8", "--iso", "100"}),
                "no surface");
}

TEST_F(PrepCli, RefusesBadWallFiles) {
  write("sphere.off", sphereOff(10, 10));
  write("missing.textproto", "name: \"x\"\ncolumns: 1\n");
  expectRefused(prep({"--wall", path("missing.textproto"), "--out", path("out"), "--mesh",
                      path("sphere.off")}),
                "missing.textproto: rows: required field is missing");
  write("dup.textproto", "name: \"x\"\ncolumns: 1\ncolumns: 2\n");
  expectRefused(
      prep({"--wall", path("dup.textproto"), "--out", path("out"), "--mesh", path("sphere.off")}),
      "dup.textproto:3:");
  std::ifstream demo(kWalls + "demo-3x3.textproto");
  std::string text((std::istreambuf_iterator<char>(demo)), {});
  text.replace(text.find("tile_width_px: 320"), 18, "tile_width_px: 3");
  write("range.textproto", text);
  expectRefused(
      prep({"--wall", path("range.textproto"), "--out", path("out"), "--mesh", path("sphere.off")}),
      "tile_width_px: 3 is outside 16..16384");
}

TEST_F(PrepCli, RefusesUnknownSyntheticAndBadFlags) {
  expectRefused(prep({"--wall", kWalls + "demo-3x3.textproto", "--out", path("out"), "--synthetic",
                      "teapot", "--triangles", "5000"}),
                "teapot");
  expectRefused(prep({"--wall", kWalls + "demo-3x3.textproto", "--out", path("out"), "--synthetic",
                      "engine"}),
                "--triangles");
  expectRefused(prep({"--wall", kWalls + "demo-3x3.textproto", "--out", path("out"), "--synthetic",
                      "engine", "--triangles", "20000", "--cluster", "0"}),
                "--cluster");
}

}  // namespace
}  // namespace metawall::testing

// metawall-prep as a user runs it: real processes, real files. Every bad input must give a clear
// message, a non-zero exit and no output directory.
#include <gtest/gtest.h>
#include <signal.h>
#include <sys/resource.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdint>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <functional>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include <fmt/format.h>

#include "metawall/auth/stream_key.h"
#include "metawall/mesh/partition_file.h"
#include "run_program.h"
#include "temp_dir.h"

namespace metawall::testing {
namespace {

namespace fs = std::filesystem;
using Clock = std::chrono::steady_clock;

const std::string kWalls = std::string(METAWALL_SOURCE_DIR) + "/deploy/walls/";

std::string slurp(const fs::path& path) {
  std::ifstream in(path, std::ios::binary);
  std::ostringstream s;
  s << in.rdbuf();
  return s.str();
}

// A metawall-prep process that a test can watch and signal while it runs, and whose peak RSS it
// reads when it ends (wait4). Its address space may be capped (RLIMIT_AS), so that a regression
// that allocates what a file declares fails the test instead of the machine.
class PrepProcess {
 public:
  struct Ended {
    int exit_code = -1;  // -1 when killed by a signal or the timeout
    bool timed_out = false;
    long max_rss_kb = 0;
    std::string err;
  };

  PrepProcess(const std::vector<std::string>& args, const fs::path& err_path,
              uint64_t address_space_cap = 0)
      : err_path_(err_path) {
    std::vector<std::string> argv{binPath("metawall-prep")};
    argv.insert(argv.end(), args.begin(), args.end());
    pid_ = fork();
    if (pid_ == 0) {
      if (address_space_cap > 0) {
        const rlimit cap{address_space_cap, address_space_cap};
        setrlimit(RLIMIT_AS, &cap);
      }
      std::FILE* null = std::freopen("/dev/null", "r", stdin);
      std::FILE* err = std::freopen(err_path.c_str(), "w", stderr);
      if (null == nullptr || err == nullptr) _exit(126);
      std::vector<char*> cargs;
      for (auto& a : argv) cargs.push_back(a.data());
      cargs.push_back(nullptr);
      execv(cargs[0], cargs.data());
      _exit(127);
    }
  }
  ~PrepProcess() {
    if (pid_ > 0 && !ended_) {
      kill(pid_, SIGKILL);
      waitpid(pid_, nullptr, 0);
    }
  }
  PrepProcess(const PrepProcess&) = delete;
  PrepProcess& operator=(const PrepProcess&) = delete;

  bool started() const { return pid_ > 0; }
  void signal(int sig) const { kill(pid_, sig); }
  std::string err() const { return slurp(err_path_); }

  // Polls `done` every 10 ms until it holds (true) or the process ends or `timeout` passes.
  bool waitUntil(const std::function<bool()>& done, std::chrono::milliseconds timeout) {
    const auto end = Clock::now() + timeout;
    while (Clock::now() < end) {
      if (done()) return true;
      if (!ended_ && waitpid(pid_, &status_, WNOHANG) == pid_) {
        ended_ = true;
        return done();
      }
      std::this_thread::sleep_for(std::chrono::milliseconds(10));
    }
    return false;
  }

  // Waits for the end (killing the process after `timeout`).
  Ended wait(std::chrono::milliseconds timeout) {
    Ended r;
    rusage usage{};
    const auto end = Clock::now() + timeout;
    while (!ended_) {
      if (wait4(pid_, &status_, WNOHANG, &usage) == pid_) {
        ended_ = true;
        r.max_rss_kb = usage.ru_maxrss;
        break;
      }
      if (Clock::now() > end) {
        kill(pid_, SIGKILL);
        wait4(pid_, &status_, 0, &usage);
        ended_ = true;
        r.timed_out = true;
        break;
      }
      std::this_thread::sleep_for(std::chrono::milliseconds(5));
    }
    if (!r.timed_out && WIFEXITED(status_)) r.exit_code = WEXITSTATUS(status_);
    r.err = err();
    return r;
  }

 private:
  fs::path err_path_;
  pid_t pid_ = -1;
  int status_ = 0;
  bool ended_ = false;
};

// MemAvailable of this machine in bytes; 0 when unknown.
uint64_t memAvailable() {
  std::istringstream in(slurp("/proc/meminfo"));
  std::string key;
  uint64_t kb = 0;
  std::string unit;
  while (in >> key >> kb >> unit) {
    if (key == "MemAvailable:") return kb << 10;
  }
  return 0;
}

// A gzip NRRD of a few bytes whose header declares `sizes` of uint8 (the stream is gzip of
// nothing: that the data fall short is never reached).
std::string hugeGzipNrrd(const std::string& sizes) {
  static const char kEmptyGzip[] =
      "\x1f\x8b\x08\x00\x00\x00\x00\x00\x02\x03\x03\x00\x00\x00\x00\x00\x00\x00\x00\x00";
  return "NRRD0004\ntype: uint8\ndimension: 3\nsizes: " + sizes + "\nencoding: gzip\n\n" +
         std::string(kEmptyGzip, sizeof(kEmptyGzip) - 1);
}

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
    expectNoLeftovers();
  }

  // No staging directory (.out.tmp-PID) nor old data set (.out.old-PID) next to the output.
  void expectNoLeftovers() const {
    for (const auto& e : fs::directory_iterator(dir_.path())) {
      const std::string name = e.path().filename().string();
      EXPECT_EQ(name.find(".out.tmp"), std::string::npos) << e.path();
      EXPECT_EQ(name.find(".out.old"), std::string::npos) << e.path();
    }
  }

  // Starts a prep that takes several seconds (a synthetic data set of 3M triangles; about 20 s
  // and 600 MB on two cores; its address space capped at 4 GiB), waits until it has begun
  // building, and signals it when `ready(stderr)` holds. Expects an exit of 128 + `sig` soon
  // after, with nothing left behind.
  void expectCleanExitOnSignal(int sig, const std::function<bool(const std::string&)>& ready,
                               const std::vector<std::string>& extra = {}) {
    std::vector<std::string> args{"--wall",      kWalls + "demo-3x3.textproto",
                                  "--out",       path("out"),
                                  "--synthetic", "engine",
                                  "--triangles", "3000000",
                                  "--threads",   "2"};
    args.insert(args.end(), extra.begin(), extra.end());
    PrepProcess p(args, path("err.txt"), uint64_t{4} << 30);
    ASSERT_TRUE(p.started());
    const bool building = p.waitUntil(
        [&] {
          bool staging = false;
          for (const auto& e : fs::directory_iterator(dir_.path())) {
            staging = staging || e.path().filename().string().starts_with(".out.tmp-");
          }
          return staging && ready(p.err());
        },
        std::chrono::seconds(120));
    ASSERT_TRUE(building) << "prep ended or never got there: " << p.err();
    const auto signalled = Clock::now();
    p.signal(sig);
    const auto r = p.wait(std::chrono::seconds(30));
    const double seconds = std::chrono::duration<double>(Clock::now() - signalled).count();
    EXPECT_FALSE(r.timed_out);
    EXPECT_EQ(r.exit_code, 128 + sig) << r.err;
    // The stages do not poll for it: the signal is acted on at once, whatever stage runs.
    EXPECT_LT(seconds, 5.0);
    EXPECT_NE(r.err.find(sig == SIGINT ? "interrupted by SIGINT; removed "
                                       : "interrupted by SIGTERM; removed "),
              std::string::npos)
        << r.err;
    EXPECT_LT(r.max_rss_kb, 2'000'000);
    EXPECT_FALSE(fs::exists(path("out")));
    expectNoLeftovers();
  }

  // Writes a data set into `out` (a small sphere) and expects it to succeed.
  void buildSphere(std::vector<std::string> extra = {}) {
    if (!fs::exists(path("sphere.off"))) write("sphere.off", sphereOff(20, 30));
    std::vector<std::string> args{
        "--wall", kWalls + "demo-3x3.textproto", "--out", path("out"), "--mesh", path("sphere.off"),
        "--quiet"};
    args.insert(args.end(), extra.begin(), extra.end());
    auto r = prep(args);
    ASSERT_EQ(r.exit_code, 0) << r.err;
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

// Several viewers: the split every renderer makes for those gazes, before a wall runs them.
TEST_F(PrepCli, PlanPrintsTheRendererSplitForSeveralViewers) {
  auto r = prep({"plan", "--wall", kWalls + "paper-3x3.textproto", "--triangles", "9124090",
                 "--viewer", "0.2,0.3", "--viewer", "0.8,0.7"});
  ASSERT_EQ(r.exit_code, 0) << r.err;
  EXPECT_NE(r.out.find("2 viewers: the renderers split between their pyramids (this wall serves "
                       "1: max_viewers)"),
            std::string::npos)
      << r.out;
  // Viewer 0's pyramid on renderers 0-5, then viewer 1's fovea and level 1.
  EXPECT_NE(r.out.find("0       (0.20, 0.30)   0      1024x768 at (102,307)            4  0-3"),
            std::string::npos)
      << r.out;
  EXPECT_NE(r.out.find("1       (0.80, 0.70)   0      1024x768 at (1946,1229)          3  6-8"),
            std::string::npos)
      << r.out;
  auto bad = prep({"plan", "--wall", kWalls + "paper-3x3.textproto", "--triangles", "9124090",
                   "--viewer", "1.5,0.2"});
  EXPECT_EQ(bad.exit_code, 2);
  EXPECT_NE(bad.err.find("--viewer 1.5,0.2: expected X,Y in [0, 1]"), std::string::npos) << bad.err;
  EXPECT_EQ(bad.out, "") << "nothing is printed before the refusal";
}

// A wall that validates but runs badly (the fovea's one renderer draws the whole model while
// the others idle): the plan is printed, with a warning that says so, and nothing is refused.
TEST_F(PrepCli, PlanWarnsOfARendererSplitThatSetsTheFrameTime) {
  std::string wall = R"(name: "t"
columns: 3
rows: 3
tile_width_px: 64
tile_height_px: 48
width_m: 2.6
height_m: 1.95
viewer_distance_m: 2.0
compositors { id: 0 listen: "127.0.0.1:7000"
  tiles { column: 0 row: 0 } tiles { column: 1 row: 0 } tiles { column: 2 row: 0 }
  tiles { column: 0 row: 1 } tiles { column: 1 row: 1 } tiles { column: 2 row: 1 }
  tiles { column: 0 row: 2 } tiles { column: 1 row: 2 } tiles { column: 2 row: 2 } }
)";
  for (int i = 0; i < 3; ++i) wall += "renderers { id: " + std::to_string(i) + " }\n";
  write("t.textproto", wall);
  auto r = prep({"plan", "--wall", path("t.textproto"), "--triangles", "100000"});
  ASSERT_EQ(r.exit_code, 0) << r.err;
  EXPECT_NE(r.out.find("100,000"), std::string::npos) << r.out;
  EXPECT_NE(r.err.find("t.textproto: warning: levels: 3 levels"), std::string::npos) << r.err;
  EXPECT_NE(r.err.find("at least 5 renderers"), std::string::npos) << r.err;
  // The example walls plan without a warning.
  auto paper = prep({"plan", "--wall", kWalls + "paper-3x3.textproto", "--triangles", "9124090"});
  ASSERT_EQ(paper.exit_code, 0) << paper.err;
  EXPECT_EQ(paper.err.find("warning"), std::string::npos) << paper.err;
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

// Two isosurfaces of one volume, each extracted on its own and in its own colour: a float volume
// with a ball of +200 on the left and one of -200 on the right (0 elsewhere), so --iso 100 finds
// only the left ball and --iso -100 only the right one. Every partition of both layouts carries
// colours, every triangle has one colour, and the data set holds both.
TEST_F(PrepCli, TwoColouredIsosurfacesReachThePartitions) {
  const int nx = 60, ny = 30, nz = 30;
  std::vector<float> voxels(static_cast<size_t>(nx * ny * nz), 0.0f);
  for (int z = 0; z < nz; ++z) {
    for (int y = 0; y < ny; ++y) {
      for (int x = 0; x < nx; ++x) {
        const double left = std::hypot(x - 15.0, y - 15.0, z - 15.0);
        const double right = std::hypot(x - 45.0, y - 15.0, z - 15.0);
        float& v = voxels[static_cast<size_t>(x + nx * (y + ny * z))];
        if (left < 9) v = 200.0f;
        if (right < 9) v = -200.0f;
      }
    }
  }
  std::string bytes(voxels.size() * sizeof(float), '\0');
  std::memcpy(bytes.data(), voxels.data(), bytes.size());
  write("two.raw", bytes);
  auto r = prep({"--wall", kWalls + "demo-3x3.textproto", "--out", path("out"), "--volume",
                 path("two.raw"), "--dims", "60,30,30", "--type", "f32", "--iso",
                 "100:bone=#e8dcc8", "--iso", "-100:skin=#c08060", "--quiet"});
  ASSERT_EQ(r.exit_code, 0) << r.err;
  constexpr uint32_t kBone = 0xffc8dce8u, kSkin = 0xff6080c0u;  // RGBA8, R in the low byte
  uint64_t bone = 0, skin = 0;
  float bone_max_x = -INFINITY, skin_min_x = INFINITY;
  for (const char* layout : {"foveated", "fullres"}) {
    for (int id = 0; id < 6; ++id) {
      const std::string file = path(fmt::format("out/{}/renderer_{:02}.mwpart", layout, id));
      auto part = metawall::mesh::PartitionFile::open(file);
      ASSERT_TRUE(part.ok()) << part.error().message();
      const auto& v = part->view();
      if (v.positions.empty()) continue;
      ASSERT_EQ(v.colors.size(), v.positions.size()) << file;
      for (uint32_t c : v.colors) {
        ASSERT_TRUE(c == kBone || c == kSkin) << file << fmt::format(": colour {:#010x}", c);
        (c == kBone ? bone : skin) += 1;
      }
      for (size_t t = 0; t < v.indices.size(); t += 3) {
        const uint32_t c = v.colors[v.indices[t]];
        ASSERT_EQ(v.colors[v.indices[t + 1]], c) << file << ": triangle " << t / 3;
        ASSERT_EQ(v.colors[v.indices[t + 2]], c) << file << ": triangle " << t / 3;
        // The bone ball is the left one, the skin ball the right one.
        for (int k = 0; k < 3; ++k) {
          const float x = v.positions[v.indices[t + k]].x;
          if (c == kBone) bone_max_x = std::max(bone_max_x, x);
          if (c == kSkin) skin_min_x = std::min(skin_min_x, x);
        }
      }
    }
  }
  EXPECT_GT(bone, 0u);
  EXPECT_GT(skin, 0u);
  EXPECT_LT(bone_max_x, skin_min_x);
  std::ifstream in(path("out/manifest.textproto"));
  const std::string manifest((std::istreambuf_iterator<char>(in)), {});
  EXPECT_NE(manifest.find("iso=100,-100"), std::string::npos) << manifest;
}

TEST_F(PrepCli, RefusesATranslucentIsosurfaceAndABadColour) {
  write("ball.raw", std::string(1000, '\x10'));
  const std::vector<std::string> base = {"--wall",   kWalls + "demo-3x3.textproto",
                                         "--out",    path("out"),
                                         "--volume", path("ball.raw"),
                                         "--dims",   "10,10,10",
                                         "--type",   "u8",
                                         "--iso"};
  auto with = [&](const std::string& iso) {
    std::vector<std::string> args = base;
    args.push_back(iso);
    return prep(args);
  };
  expectRefused(with("100:skin=#c08060@0.35"), "sort-last depth compositing");
  expectRefused(with("100=#c0806"), "is not #RRGGBB");
  expectRefused(with("abc"), "is not a number");
  // Opaque is allowed (and this flat volume then has no surface).
  expectRefused(with("100:skin=#c08060@1"), "no surface");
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

// A gzip NRRD of 4 KB may declare 2048 x 2048 x 1024 voxels (16 GiB as floats): refused from its
// header at once, with the figures, before anything is allocated or written. The child's address
// space is capped at 2 GiB, so a prep that allocated what the header declares fails to, and says
// something else.
TEST_F(PrepCli, RefusesAHugeDeclaredVolumeAtOnce) {
  write("huge.nrrd", hugeGzipNrrd("2048 2048 1024"));
  const auto start = Clock::now();
  PrepProcess p({"--wall", kWalls + "demo-3x3.textproto", "--out", path("out"), "--volume",
                 path("huge.nrrd"), "--iso", "1"},
                path("err.txt"), uint64_t{2} << 30);
  const auto r = p.wait(std::chrono::seconds(60));
  EXPECT_LT(std::chrono::duration<double>(Clock::now() - start).count(), 10.0);
  EXPECT_EQ(r.exit_code, 3) << r.err;
  EXPECT_NE(r.err.find(path("huge.nrrd") + ": sizes 2048 2048 1024 (4,294,967,296 voxels of uint8, "
                                           "gzip): needs about "),
            std::string::npos)
      << r.err;
  EXPECT_NE(r.err.find("16.0 GiB of samples"), std::string::npos) << r.err;
  EXPECT_NE(r.err.find("more than the 4.0 GiB of --max-memory"), std::string::npos) << r.err;
  EXPECT_LT(r.max_rss_kb, 200'000);
  EXPECT_FALSE(fs::exists(path("out")));
  expectNoLeftovers();
}

// With the cap lifted, MemAvailable still refuses what the machine cannot hold (4096^3 voxels:
// 256 GiB of samples).
TEST_F(PrepCli, RefusesAVolumeBeyondMemAvailableWhateverTheCap) {
  const uint64_t available = memAvailable();
  if (available == 0 || available > (uint64_t{250} << 30)) {
    GTEST_SKIP() << "MemAvailable unknown or above 250 GiB";
  }
  write("huge.nrrd", hugeGzipNrrd("4096 4096 4096"));
  PrepProcess p({"--wall", kWalls + "demo-3x3.textproto", "--out", path("out"), "--volume",
                 path("huge.nrrd"), "--iso", "1", "--max-memory", "0"},
                path("err.txt"), uint64_t{2} << 30);
  const auto r = p.wait(std::chrono::seconds(60));
  EXPECT_EQ(r.exit_code, 3) << r.err;
  EXPECT_NE(r.err.find("256.0 GiB of samples"), std::string::npos) << r.err;
  EXPECT_NE(r.err.find("available (MemAvailable)"), std::string::npos) << r.err;
  EXPECT_LT(r.max_rss_kb, 200'000);
  EXPECT_FALSE(fs::exists(path("out")));
  expectNoLeftovers();
  // A raw volume's --dims are held to the same estimate.
  write("small.raw", std::string(8, '\0'));
  expectRefused(prep({"--wall", kWalls + "demo-3x3.textproto", "--out", path("out"), "--volume",
                      path("small.raw"), "--dims", "2048,2048,1024", "--type", "u8", "--iso", "1"}),
                "small.raw: --dims 2048,2048,1024: needs about");
  expectRefused(prep({"--wall", kWalls + "demo-3x3.textproto", "--out", path("out"), "--volume",
                      path("small.raw"), "--dims", "2,2,2", "--type", "u8", "--iso", "1",
                      "--max-memory", "lots"}),
                "--max-memory: 'lots' is not a size");
}

// SIGTERM while the synthetic mesh is being built, and SIGINT during the LOD build (after the
// "normals" stage has reported: the simplifier and the cluster hierarchies run then, with no
// point where they look for a signal): each removes the staging directory and exits 128 + signo.
TEST_F(PrepCli, SigtermDuringARunLeavesNothingAndExits143) {
  expectCleanExitOnSignal(SIGTERM, [](const std::string&) { return true; });
}

TEST_F(PrepCli, SigintDuringTheLodBuildLeavesNothingAndExits130) {
  expectCleanExitOnSignal(
      SIGINT, [](const std::string& err) { return err.find("normals") != std::string::npos; });
}

// A node's data set is built in the same staging directory, and a signal removes it the same way.
TEST_F(PrepCli, SigtermDuringANodesRunLeavesNothing) {
  expectCleanExitOnSignal(
      SIGTERM, [](const std::string& err) { return err.find("normals") != std::string::npos; },
      {"--node", "127.0.0.1"});
}

// --force replaces a data set, never anything else: a directory with a stray file (alone or
// beside a data set's files), a regular file and a symbolic link are refused and left as they
// are.
TEST_F(PrepCli, ForceRefusesWhatIsNotADataSet) {
  write("sphere.off", sphereOff(20, 30));
  const std::vector<std::string> args{"--wall",  kWalls + "demo-3x3.textproto",
                                      "--out",   path("out"),
                                      "--mesh",  path("sphere.off"),
                                      "--quiet", "--force"};
  fs::create_directory(path("out"));
  write("out/thesis.tex", "years of work");
  auto r = prep(args);
  EXPECT_EQ(r.exit_code, 3) << r.err;
  EXPECT_NE(r.err.find(path("out") + " is not a metawall data set (thesis.tex); it is not "
                                     "replaced, even with --force"),
            std::string::npos)
      << r.err;
  EXPECT_EQ(slurp(path("out/thesis.tex")), "years of work");
  expectNoLeftovers();

  // A data set with something of the user's put into it.
  fs::remove(path("out/thesis.tex"));
  fs::remove(path("out"));
  buildSphere();
  write("out/fullres/notes.txt", "mine");
  r = prep(args);
  EXPECT_EQ(r.exit_code, 3) << r.err;
  EXPECT_NE(r.err.find("(fullres/notes.txt)"), std::string::npos) << r.err;
  EXPECT_EQ(slurp(path("out/fullres/notes.txt")), "mine");
  EXPECT_TRUE(fs::exists(path("out/manifest.textproto")));
  expectNoLeftovers();

  // A directory of partition files without a manifest is not a data set either.
  fs::remove(path("out/fullres/notes.txt"));
  fs::remove(path("out/manifest.textproto"));
  r = prep(args);
  EXPECT_EQ(r.exit_code, 3) << r.err;
  EXPECT_NE(r.err.find("(no manifest.textproto)"), std::string::npos) << r.err;
  EXPECT_TRUE(fs::exists(path("out/fullres/renderer_00.mwpart")));

  // A file, and a link to a directory.
  fs::remove_all(path("out"));
  write("out", "a file");
  r = prep(args);
  EXPECT_EQ(r.exit_code, 3) << r.err;
  EXPECT_NE(r.err.find("exists and is not a directory"), std::string::npos) << r.err;
  EXPECT_EQ(slurp(path("out")), "a file");
  fs::remove(path("out"));
  fs::create_directory(path("elsewhere"));
  fs::create_directory_symlink(path("elsewhere"), path("out"));
  r = prep(args);
  EXPECT_EQ(r.exit_code, 3) << r.err;
  EXPECT_NE(r.err.find("is a symbolic link"), std::string::npos) << r.err;
  EXPECT_TRUE(fs::is_symlink(path("out")));
  expectNoLeftovers();
}

// --force replaces a previous data set whole; an empty directory is used without it.
TEST_F(PrepCli, ForceReplacesAPreviousDataSetAndAnEmptyDirectoryIsUsed) {
  fs::create_directory(path("out"));
  buildSphere({"--cluster", "16"});
  EXPECT_NE(slurp(path("out/manifest.textproto")).find("cluster_size: 16"), std::string::npos);
  buildSphere({"--cluster", "32", "--force"});
  const std::string manifest = slurp(path("out/manifest.textproto"));
  EXPECT_NE(manifest.find("cluster_size: 32"), std::string::npos) << manifest;
  EXPECT_TRUE(fs::exists(path("out/fullres/renderer_05.mwpart")));
  expectNoLeftovers();
}

// demo-3x3 with its renderers on two nodes: 0..2 on render-a, 3..5 on render-b. Hosts are not in
// the wall's fingerprint, so a data set of this wall also serves demo-3x3.
std::string twoNodeWall() {
  std::string text = slurp(kWalls + "demo-3x3.textproto");
  for (int id = 0; id < 6; ++id) {
    const std::string from = fmt::format("renderers {{ id: {} host: \"127.0.0.1\" }}", id);
    const size_t at = text.find(from);
    if (at == std::string::npos) return {};
    text.replace(
        at, from.size(),
        fmt::format("renderers {{ id: {} host: \"{}\" }}", id, id < 3 ? "render-a" : "render-b"));
  }
  return text;
}

class PrepNodeCli : public PrepCli {
 protected:
  void SetUp() override {
    const std::string text = twoNodeWall();
    ASSERT_FALSE(text.empty()) << "demo-3x3 no longer lists its renderers as this test expects";
    write("two-node.textproto", text);
    write("sphere.off", sphereOff(20, 30));
  }

  // prep of the sphere for the two-node wall into `out`, with `extra` (--node ...).
  ProgramResult prepNodes(const std::string& out, std::vector<std::string> extra) const {
    std::vector<std::string> args{"--wall", path("two-node.textproto"), "--out",  path(out),
                                  "--mesh", path("sphere.off"),         "--quiet"};
    args.insert(args.end(), extra.begin(), extra.end());
    return prep(args);
  }

  // The renderer ids whose partition files a data set holds in `layout`.
  std::vector<int> filesOf(const std::string& out, const std::string& layout) const {
    std::vector<int> ids;
    for (int id = 0; id < 6; ++id) {
      if (fs::exists(path(fmt::format("{}/{}/renderer_{:02}.mwpart", out, layout, id)))) {
        ids.push_back(id);
      }
    }
    return ids;
  }

  // Runs metawall-renderd to its exit; it stops at its first start-up error.
  ProgramResult renderd(const std::string& dataset, int id) const {
    return runProgram({binPath("metawall-renderd"), "--wall", path("two-node.textproto"), "--id",
                       std::to_string(id), "--dataset", path(dataset), "--stream-key",
                       path("stream.key"), "--egl-device", "device:99"},
                      60);
  }
};

TEST_F(PrepNodeCli, NodeDataSetHoldsOnlyThatNodesPartitionsAndTheWholeWallsBytes) {
  auto r = prepNodes("out", {"--node", "render-a"});
  ASSERT_EQ(r.exit_code, 0) << r.err;
  EXPECT_EQ(filesOf("out", "foveated"), (std::vector<int>{0, 1, 2}));
  EXPECT_EQ(filesOf("out", "fullres"), (std::vector<int>{0, 1, 2}));
  const std::string manifest = slurp(path("out/manifest.textproto"));
  EXPECT_NE(manifest.find("nodes: \"render-a\""), std::string::npos) << manifest;
  EXPECT_EQ(manifest.find("render-b"), std::string::npos) << manifest;
  // The manifest lists the partitions present, and only those.
  size_t listed = 0;
  for (size_t p = manifest.find("file: \""); p != std::string::npos;
       p = manifest.find("file: \"", p + 1)) {
    ++listed;
  }
  EXPECT_EQ(listed, 6u) << manifest;
  EXPECT_EQ(manifest.find("renderer_03"), std::string::npos) << manifest;
  expectNoLeftovers();

  // The same bytes as the whole wall's data set: a node's files are a copy of those.
  auto whole = prepNodes("whole", {});
  ASSERT_EQ(whole.exit_code, 0) << whole.err;
  EXPECT_EQ(filesOf("whole", "foveated").size(), 6u);
  EXPECT_EQ(slurp(path("whole/manifest.textproto")).find("nodes:"), std::string::npos);
  for (const char* file : {"foveated/renderer_01.mwpart", "fullres/renderer_02.mwpart"}) {
    EXPECT_EQ(slurp(path(std::string("out/") + file)), slurp(path(std::string("whole/") + file)))
        << file;
  }

  // --node repeated: both nodes' partitions; with --force a node's data set replaces another.
  auto both = prepNodes(
      "out", {"--node", "render-b", "--node", "render-a", "--node", "render-b", "--force"});
  ASSERT_EQ(both.exit_code, 0) << both.err;
  EXPECT_EQ(filesOf("out", "fullres"), (std::vector<int>{0, 1, 2, 3, 4, 5}));
  const std::string both_manifest = slurp(path("out/manifest.textproto"));
  EXPECT_NE(both_manifest.find("nodes: \"render-b\"\nnodes: \"render-a\"\n"), std::string::npos)
      << both_manifest;
  auto b = prepNodes("out", {"--node", "render-b", "--force"});
  ASSERT_EQ(b.exit_code, 0) << b.err;
  EXPECT_EQ(filesOf("out", "foveated"), (std::vector<int>{3, 4, 5}));
  EXPECT_EQ(filesOf("out", "fullres"), (std::vector<int>{3, 4, 5}));
  // Without --force an existing data set is kept, --node or not.
  auto again = prepNodes("out", {"--node", "render-a"});
  EXPECT_NE(again.exit_code, 0);
  EXPECT_NE(again.err.find("pass --force"), std::string::npos) << again.err;
  EXPECT_EQ(filesOf("out", "foveated"), (std::vector<int>{3, 4, 5}));
  expectNoLeftovers();
}

TEST_F(PrepNodeCli, UnknownNodeIsRefusedBeforeAnythingIsWritten) {
  auto r = prepNodes("out", {"--node", "render-a", "--node", "render-c"});
  expectRefused(r, "--node render-c: no renderer of wall 'demo-3x3' (" +
                       path("two-node.textproto") +
                       ") runs on that host; its renderers run on: render-a, render-b");
  EXPECT_EQ(r.exit_code, 2) << r.err;
  // A data set already there is left as it is, even with --force.
  ASSERT_EQ(prepNodes("out", {"--node", "render-a"}).exit_code, 0);
  const std::string before = slurp(path("out/manifest.textproto"));
  auto forced = prepNodes("out", {"--node", "display", "--force"});
  EXPECT_EQ(forced.exit_code, 2) << forced.err;
  EXPECT_NE(forced.err.find("--node display: no renderer"), std::string::npos) << forced.err;
  EXPECT_EQ(slurp(path("out/manifest.textproto")), before);
  EXPECT_EQ(filesOf("out", "foveated"), (std::vector<int>{0, 1, 2}));
  expectNoLeftovers();
  // The plan refuses it too.
  auto plan = prep(
      {"plan", "--wall", path("two-node.textproto"), "--triangles", "1000", "--node", "render-c"});
  EXPECT_EQ(plan.exit_code, 2) << plan.err;
  EXPECT_NE(plan.err.find("--node render-c: no renderer"), std::string::npos) << plan.err;
}

TEST_F(PrepNodeCli, PlanSaysWhatEachNodeGets) {
  auto r = prep({"plan", "--wall", path("two-node.textproto"), "--triangles", "100000"});
  ASSERT_EQ(r.exit_code, 0) << r.err;
  EXPECT_NE(r.out.find("  node render-a: renderers 0, 1, 2 (3 of level 0); 6 files"),
            std::string::npos)
      << r.out;
  EXPECT_NE(r.out.find("  node render-b: renderers 3, 4, 5 (1 of level 0, 1 of level 1, 1 of "
                       "level 2); 6 files"),
            std::string::npos)
      << r.out;
  auto one = prep({"plan", "--wall", path("two-node.textproto"), "--triangles", "100000", "--node",
                   "render-b"});
  ASSERT_EQ(one.exit_code, 0) << one.err;
  EXPECT_EQ(one.out.find("node render-a"), std::string::npos) << one.out;
  EXPECT_NE(one.out.find("node render-b"), std::string::npos) << one.out;
}

// The renderers' own check (libs/dataset) takes a node's data set for that node's renderers and
// refuses it, naming the data set, its node and the renderer's host, for another node's.
TEST_F(PrepNodeCli, RenderdTakesItsNodesDataSetAndRefusesAnotherNodes) {
  ASSERT_TRUE(fs::exists(binPath("metawall-renderd")));
  ASSERT_TRUE(auth::writeNewStreamKey(path("stream.key")));
  ASSERT_EQ(prepNodes("out", {"--node", "render-a"}).exit_code, 0);
  for (int id : {0, 2}) {
    // Past the data set and its partition file, it stops at the GPU context it cannot make.
    auto r = renderd("out", id);
    EXPECT_EQ(r.exit_code, 3) << r.err;
    EXPECT_NE(r.err.find("GL context (--egl-device device:99)"), std::string::npos) << r.err;
    EXPECT_EQ(r.err.find("data set"), std::string::npos) << r.err;
  }
  for (int id : {3, 5}) {
    auto r = renderd("out", id);
    EXPECT_EQ(r.exit_code, 3) << r.err;
    EXPECT_NE(r.err.find(fmt::format("data set {} was written for node render-a and has no "
                                     "partition for renderer {}, which runs on host render-b: "
                                     "give this renderer the data set of its own node or the "
                                     "whole wall's (metawall-prep --node HOST writes a node's "
                                     "data set)",
                                     path("out"), id)),
              std::string::npos)
        << r.err;
    EXPECT_EQ(r.err.find("cannot open"), std::string::npos) << r.err;
  }
  // A whole-wall data set is as before: every renderer takes it.
  ASSERT_EQ(prepNodes("whole", {}).exit_code, 0);
  auto r = renderd("whole", 5);
  EXPECT_NE(r.err.find("GL context (--egl-device device:99)"), std::string::npos) << r.err;
}

// metawall-launch runs every renderer of the wall on one machine: its check before any daemon
// starts (the renderers' own) takes a data set that covers every node and refuses one node's.
TEST_F(PrepNodeCli, LaunchPreflightTakesADataSetOfEveryNodeAndRefusesOneNodes) {
  ASSERT_TRUE(fs::exists(binPath("metawall-launch")));
  fs::create_directory(path("no-bin"));  // the launcher stops at the programs, after the data set
  auto launch = [&](const std::string& dataset) {
    return runProgram(
        {binPath("metawall-launch"), "--wall", path("two-node.textproto"), "--dataset",
         path(dataset), "--out", path("run"), "--bin-dir", path("no-bin"), "--no-progress"},
        60);
  };
  ASSERT_EQ(prepNodes("a", {"--node", "render-a"}).exit_code, 0);
  auto one = launch("a");
  EXPECT_EQ(one.exit_code, 3) << one.err;
  EXPECT_NE(one.err.find("--dataset: " + path("a") + "/manifest.textproto: data set " + path("a") +
                         " was written for node render-a and has no partition for renderer 3, "
                         "which runs on host render-b: give this renderer the data set of its own "
                         "node or the whole wall's (metawall-prep --node HOST writes a node's data "
                         "set)"),
            std::string::npos)
      << one.err;
  ASSERT_EQ(prepNodes("ab", {"--node", "render-a", "--node", "render-b"}).exit_code, 0);
  auto both = launch("ab");
  EXPECT_EQ(both.exit_code, 3) << both.err;
  EXPECT_NE(both.err.find(path("no-bin") + "/metawall-stated is missing"), std::string::npos)
      << both.err;
  EXPECT_EQ(both.err.find("data set"), std::string::npos) << both.err;
}

// DICOM series and image stacks (--volume DIR, --dicom DIR). The test writes its CT phantom's
// slices byte by byte (explicit VR little endian, as scanners' exports are), so that it needs no
// DICOM library of its own.
class PrepDicomCli : public PrepCli {
 protected:
  // One DICOM element in explicit VR little endian; string values padded to an even length.
  static void element(std::string& out, uint16_t group, uint16_t elem, const char* vr,
                      std::string value) {
    const std::string v(vr);
    if (value.size() % 2 == 1) value.push_back(v == "UI" ? '\0' : ' ');
    auto le16 = [&](uint32_t x) {
      out.push_back(static_cast<char>(x & 0xff));
      out.push_back(static_cast<char>((x >> 8) & 0xff));
    };
    le16(group);
    le16(elem);
    out += v;
    if (v == "OB" || v == "OW") {
      le16(0);
      le16(static_cast<uint32_t>(value.size()) & 0xffff);
      le16(static_cast<uint32_t>(value.size()) >> 16);
    } else {
      le16(static_cast<uint32_t>(value.size()));
    }
    out += value;
  }
  static std::string us(uint16_t x) {
    return std::string{static_cast<char>(x & 0xff), static_cast<char>(x >> 8)};
  }

  // Writes a CT series into folder `name`: n x n x slices voxels, 1 mm apart, a sphere of
  // +1000 HU (radius n/3) in air of -1000 HU, stored as int16 with slope 1 and intercept -1024.
  // Slice z is ct_{(z * 5) % slices}.dcm: name order is not position order.
  void writeSeries(const std::string& name, const std::string& uid, int n, int slices,
                   const std::string& description = "phantom") const {
    fs::create_directories(path(name));
    const std::string ct = "1.2.840.10008.5.1.4.1.1.2";
    for (int z = 0; z < slices; ++z) {
      std::string pixels;
      for (int y = 0; y < n; ++y) {
        for (int x = 0; x < n; ++x) {
          const double d = std::hypot(x - n / 2.0, y - n / 2.0, z - slices / 2.0);
          const int16_t stored = static_cast<int16_t>((d < n / 3.0 ? 1000 : -1000) + 1024);
          pixels += us(static_cast<uint16_t>(stored));
        }
      }
      const std::string instance = fmt::format("{}.{}", uid, z + 1);
      std::string meta;
      element(meta, 0x0002, 0x0001, "OB", std::string("\0\1", 2));
      element(meta, 0x0002, 0x0002, "UI", ct);
      element(meta, 0x0002, 0x0003, "UI", instance);
      element(meta, 0x0002, 0x0010, "UI", "1.2.840.10008.1.2.1");
      std::string file(128, '\0');
      file += "DICM";
      const uint32_t meta_length = static_cast<uint32_t>(meta.size());
      element(file, 0x0002, 0x0000, "UL",
              std::string{static_cast<char>(meta_length & 0xff),
                          static_cast<char>((meta_length >> 8) & 0xff), '\0', '\0'});
      file += meta;
      element(file, 0x0008, 0x0016, "UI", ct);
      element(file, 0x0008, 0x0018, "UI", instance);
      element(file, 0x0008, 0x0060, "CS", "CT");
      element(file, 0x0008, 0x103e, "LO", description);
      element(file, 0x0020, 0x000d, "UI", "1.2.3.4");
      element(file, 0x0020, 0x000e, "UI", uid);
      element(file, 0x0020, 0x0013, "IS", std::to_string(z + 1));
      element(file, 0x0020, 0x0032, "DS", fmt::format("0\\0\\{}", z - 100));
      element(file, 0x0020, 0x0037, "DS", "1\\0\\0\\0\\1\\0");
      element(file, 0x0028, 0x0002, "US", us(1));
      element(file, 0x0028, 0x0004, "CS", "MONOCHROME2");
      element(file, 0x0028, 0x0010, "US", us(static_cast<uint16_t>(n)));
      element(file, 0x0028, 0x0011, "US", us(static_cast<uint16_t>(n)));
      element(file, 0x0028, 0x0030, "DS", "1\\1");
      element(file, 0x0028, 0x0100, "US", us(16));
      element(file, 0x0028, 0x0101, "US", us(16));
      element(file, 0x0028, 0x0102, "US", us(15));
      element(file, 0x0028, 0x0103, "US", us(1));
      element(file, 0x0028, 0x1052, "DS", "-1024");
      element(file, 0x0028, 0x1053, "DS", "1");
      element(file, 0x7fe0, 0x0010, "OW", pixels);
      write(fmt::format("{}/ct_{}.dcm", name, (z * 5) % slices), file);
    }
  }

  ProgramResult prepVolume(const std::vector<std::string>& extra) const {
    std::vector<std::string> args{"--wall", kWalls + "demo-3x3.textproto", "--out", path("out"),
                                  "--quiet"};
    args.insert(args.end(), extra.begin(), extra.end());
    return prep(args);
  }
};

TEST_F(PrepDicomCli, BuildsADicomSeriesWithIsoInHounsfieldUnits) {
  writeSeries("ct", "1.2.3.4.1", 32, 24);
  auto r = prepVolume({"--volume", path("ct"), "--iso", "300"});
  ASSERT_EQ(r.exit_code, 0) << r.err;
  EXPECT_TRUE(fs::exists(path("out/manifest.textproto")));
  EXPECT_TRUE(fs::exists(path("out/fullres/renderer_00.mwpart")));
  // The stored values reach 2024; in HU (stored - 1024) nothing is above 1000.
  fs::remove_all(path("out"));
  expectRefused(prepVolume({"--dicom", path("ct"), "--iso", "1500"}), "no surface");
  auto dicom = prepVolume({"--dicom", path("ct"), "--iso", "300"});
  EXPECT_EQ(dicom.exit_code, 0) << dicom.err;
}

TEST_F(PrepDicomCli, TwoSeriesAreRefusedWithTheirListAndSeriesChoosesOne) {
  writeSeries("ct", "1.2.3.4.1", 32, 24);
  writeSeries("scout", "1.2.3.4.2", 16, 3, "scout");
  for (const auto& e : fs::directory_iterator(path("scout"))) {
    fs::rename(e.path(), path("ct/scout_" + e.path().filename().string()));
  }
  auto r = prepVolume({"--volume", path("ct"), "--iso", "300"});
  expectRefused(r, "2 series; choose one with --series UID");
  EXPECT_NE(r.err.find("1.2.3.4.1 (CT, \"phantom\", 24 slices)"), std::string::npos) << r.err;
  EXPECT_NE(r.err.find("1.2.3.4.2 (CT, \"scout\", 3 slices)"), std::string::npos) << r.err;
  auto chosen = prepVolume({"--volume", path("ct"), "--series", "1.2.3.4.1", "--iso", "300"});
  EXPECT_EQ(chosen.exit_code, 0) << chosen.err;
}

TEST_F(PrepDicomCli, RefusesAMissingSliceAndAStrayFileBeforeWriting) {
  writeSeries("ct", "1.2.3.4.1", 16, 12);
  write("ct/notes.txt", "patient moved\n");
  expectRefused(prepVolume({"--volume", path("ct"), "--iso", "300"}),
                path("ct/notes.txt") + ": not a DICOM file");
  fs::remove(path("ct/notes.txt"));
  fs::remove(path("ct/ct_5.dcm"));  // slice 1 (1 * 5 % 12)
  expectRefused(prepVolume({"--volume", path("ct"), "--iso", "300"}),
                "a slice is missing between ct_0.dcm (position -100.00 mm) and ct_10.dcm");
}

TEST_F(PrepDicomCli, MemoryCapIsCheckedFromTheHeadersBeforeThePixelsAreRead) {
  writeSeries("ct", "1.2.3.4.1", 32, 24);
  expectRefused(prepVolume({"--volume", path("ct"), "--iso", "300", "--max-memory", "1M"}),
                path("ct") + ": DICOM series of 32 x 32 x 24 voxels: needs about");
}

TEST_F(PrepDicomCli, AnImageStackNeedsSpacingAndItsSlicesArePngs) {
  fs::create_directories(path("stack"));
  write("stack/slice_1.png", "not really a PNG");
  write("stack/slice_2.png", "not really a PNG");
  expectRefused(prepVolume({"--volume", path("stack"), "--iso", "100"}),
                "an image stack needs --spacing X,Y,Z");
  expectRefused(prepVolume({"--volume", path("stack"), "--spacing", "1,1,2", "--iso", "100"}),
                path("stack/slice_1.png") + ": not a PNG or TIFF file");
  expectRefused(prepVolume({"--dicom", path("stack"), "--iso", "100"}),
                path("stack/slice_1.png") + ": not a DICOM file");
}

// A UV sphere as binary glTF (.glb): u32 indices, and a node that rotates and moves it, so that
// prep reads it through the glTF reader's node walk. Built here, byte by byte.
std::string sphereGlb(int rings, int segments) {
  std::string bin;
  auto put32 = [](std::string& s, uint32_t v) {
    for (int b = 0; b < 4; ++b) s += static_cast<char>((v >> (8 * b)) & 0xff);
  };
  auto putF = [&](float f) {
    uint32_t u;
    std::memcpy(&u, &f, 4);
    put32(bin, u);
  };
  int nv = 0;
  for (int r = 0; r <= rings; ++r) {
    for (int s = 0; s < segments; ++s, ++nv) {
      const double th = M_PI * r / rings;
      const double ph = 2 * M_PI * s / segments;
      putF(static_cast<float>(std::sin(th) * std::cos(ph)));
      putF(static_cast<float>(std::sin(th) * std::sin(ph)));
      putF(static_cast<float>(std::cos(th)));
    }
  }
  const size_t pos_bytes = bin.size();
  int ni = 0;
  for (int r = 0; r < rings; ++r) {
    for (int s = 0; s < segments; ++s) {
      const auto a = static_cast<uint32_t>(r * segments + s);
      const auto b = static_cast<uint32_t>(r * segments + (s + 1) % segments);
      const uint32_t c = a + static_cast<uint32_t>(segments);
      const uint32_t d = b + static_cast<uint32_t>(segments);
      for (uint32_t i : {a, c, b, b, c, d}) put32(bin, i);
      ni += 6;
    }
  }
  std::string json = fmt::format(
      R"({{"asset":{{"version":"2.0"}},"scene":0,"scenes":[{{"nodes":[0]}}],)"
      R"("nodes":[{{"rotation":[0,0.7071068,0,0.7071068],"children":[1]}},)"
      R"({{"translation":[0,0,2],"mesh":0}}],)"
      R"("meshes":[{{"name":"sphere","primitives":[{{"attributes":{{"POSITION":0}},"indices":1}}]}}],)"
      R"("accessors":[{{"bufferView":0,"componentType":5126,"count":{},"type":"VEC3"}},)"
      R"({{"bufferView":1,"componentType":5125,"count":{},"type":"SCALAR"}}],)"
      R"("bufferViews":[{{"buffer":0,"byteLength":{}}},{{"buffer":0,"byteOffset":{},"byteLength":{}}}],)"
      R"("buffers":[{{"byteLength":{}}}]}})",
      nv, ni, pos_bytes, pos_bytes, bin.size() - pos_bytes, bin.size());
  while (json.size() % 4 != 0) json += ' ';
  std::string glb = "glTF";
  put32(glb, 2);
  put32(glb, static_cast<uint32_t>(28 + json.size() + bin.size()));
  put32(glb, static_cast<uint32_t>(json.size()));
  put32(glb, 0x4E4F534A);  // JSON
  glb += json;
  put32(glb, static_cast<uint32_t>(bin.size()));
  put32(glb, 0x004E4942);  // BIN
  glb += bin;
  return glb;
}

TEST_F(PrepCli, BuildsAGlbMeshAndRefusesATruncatedOne) {
  const std::string glb = sphereGlb(30, 40);
  write("sphere.glb", glb);
  auto r = prep({"--wall", kWalls + "demo-3x3.textproto", "--out", path("out"), "--mesh",
                 path("sphere.glb"), "--cluster", "16", "--quiet"});
  ASSERT_EQ(r.exit_code, 0) << r.err;
  EXPECT_TRUE(fs::exists(path("out/manifest.textproto")));
  for (int id = 0; id < 6; ++id) {
    EXPECT_TRUE(fs::exists(path(fmt::format("out/fullres/renderer_{:02}.mwpart", id))));
  }
  fs::remove_all(path("out"));
  write("cut.glb", glb.substr(0, glb.size() / 2));
  expectRefused(prep({"--wall", kWalls + "demo-3x3.textproto", "--out", path("out"), "--mesh",
                      path("cut.glb"), "--quiet"}),
                path("cut.glb") + ": truncated glTF binary");
}

}  // namespace
}  // namespace metawall::testing

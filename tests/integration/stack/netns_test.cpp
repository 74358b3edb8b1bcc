// The whole stack across network namespaces: every daemon — stated, the
// handheld, 10 renderd and 9 compositord — is its own host in its own network namespace, on one
// bridge (in a namespace of its own) with an address in 10.77.0.0/24 that exists only inside
// those namespaces, so nothing reaches or leaves the machine. The wall file names each daemon's
// address, as on a real wall, and every daemon and tool of it holds the wall's stream key, so
// every stream across the bridge opens with the handshake (docs/SECURITY.md). Skipped, saying why,
// where namespaces cannot be made (not root, or a container without CAP_SYS_ADMIN / CAP_NET_ADMIN).
#include <gtest/gtest.h>
#include <unistd.h>

#include <regex>
#include <sstream>

#include <fmt/format.h>

#include "metawall/auth/stream_key.h"
#include "metawall/scanout/stitched_wall_sink.h"
#include "metawall/wall/from_wall_file.h"
#include "metawall/wall/wall_file.h"
#include "run_program.h"
#include "stack_support.h"

namespace metawall::testing {
namespace {

namespace fs = std::filesystem;
using namespace std::chrono_literals;
using nlohmann::json;

const char* kIp = "/usr/sbin/ip";

// Hosts: 0 stated, 1 the handheld, 10 + R renderer R, 30 + C compositor C.
std::string hostAddress(int host) {
  return fmt::format("10.77.0.{}", host + 1);
}

// The namespaces and links of one test, removed (with everything in them) by the destructor.
class NetnsLab {
 public:
  NetnsLab() : prefix_(fmt::format("mw{}", ::getpid())) {}
  ~NetnsLab() {
    for (const auto& ns : namespaces_) runProgram({kIp, "netns", "del", ns}, 20);
  }

  // Makes the bridge's namespace; the error when namespaces cannot be made here.
  std::string start() {
    removeOrphans();
    hub_ = prefix_ + "hub";
    auto r = runProgram({kIp, "netns", "add", hub_}, 20);
    if (r.exit_code != 0) return "ip netns add: " + r.err + r.out;
    namespaces_.push_back(hub_);
    for (std::vector<std::string> cmd : {std::vector<std::string>{"link", "set", "lo", "up"},
                                         {"link", "add", "br0", "type", "bridge"},
                                         {"link", "set", "br0", "up"}}) {
      if (auto e = ip(hub_, cmd); !e.empty()) return e;
    }
    return {};
  }

  // A namespace for host `host` on the bridge, with hostAddress(host)/24; its name.
  std::string addHost(int host, std::string* error) {
    const std::string ns = fmt::format("{}h{}", prefix_, host);
    const std::string inner = fmt::format("{}a{}", prefix_, host);
    const std::string outer = fmt::format("{}b{}", prefix_, host);
    auto r = runProgram({kIp, "netns", "add", ns}, 20);
    if (r.exit_code != 0) {
      *error = "ip netns add " + ns + ": " + r.err;
      return {};
    }
    namespaces_.push_back(ns);
    r = runProgram({kIp, "link", "add", inner, "netns", ns, "type", "veth", "peer", "name", outer,
                    "netns", hub_},
                   20);
    if (r.exit_code != 0) {
      *error = "ip link add veth: " + r.err;
      return {};
    }
    for (auto [where, cmd] : std::vector<std::pair<std::string, std::vector<std::string>>>{
             {hub_, {"link", "set", outer, "master", "br0"}},
             {hub_, {"link", "set", outer, "up"}},
             {ns, {"link", "set", "lo", "up"}},
             {ns, {"addr", "add", hostAddress(host) + "/24", "dev", inner}},
             {ns, {"link", "set", inner, "up"}}}) {
      if (auto e = ip(where, cmd); !e.empty()) {
        *error = e;
        return {};
      }
    }
    return ns;
  }

  // argv run as a program inside namespace `ns`.
  static std::vector<std::string> inNs(const std::string& ns, std::vector<std::string> argv) {
    argv.insert(argv.begin(), {kIp, "netns", "exec", ns});
    return argv;
  }

 private:
  // Namespaces of an earlier run of this test that was killed before its destructor ran (a
  // ctest timeout): named for a pid that no longer exists.
  static void removeOrphans() {
    auto list = runProgram({kIp, "netns", "list"}, 20);
    std::istringstream lines(list.out);
    std::string line;
    const std::regex ours("^(mw(\\d+)(hub|h\\d+))\\b.*");
    while (std::getline(lines, line)) {
      std::smatch m;
      if (!std::regex_match(line, m, ours)) continue;
      if (fs::exists("/proc/" + m[2].str())) continue;
      runProgram({kIp, "netns", "del", m[1].str()}, 20);
    }
  }

  std::string ip(const std::string& ns, std::vector<std::string> cmd) {
    cmd.insert(cmd.begin(), {kIp, "-n", ns});
    auto r = runProgram(cmd, 20);
    if (r.exit_code != 0) return fmt::format("{}: {}", fmt::join(cmd, " "), r.err);
    return {};
  }

  std::string prefix_;
  std::string hub_;
  std::vector<std::string> namespaces_;
};

// The paper's wall at 128 x 96 with every daemon at its namespace's address.
std::string netnsWallText() {
  std::string text = paperWallText(128, 96);
  text = std::regex_replace(text, std::regex("stated \\{[^}]*\\}"),
                            fmt::format("stated {{ udp: \"{0}:7800\" query: \"tcp:{0}:7801\" "
                                        "http: \"{0}:7802\" }}",
                                        hostAddress(0)));
  for (int r = 0; r < 10; ++r) {
    text = std::regex_replace(
        text, std::regex(fmt::format("renderers \\{{ id: {} host: \"[^\"]*\" \\}}", r)),
        fmt::format("renderers {{ id: {} host: \"{}\" metrics_port: 7820 }}", r,
                    hostAddress(10 + r)));
  }
  for (int c = 0; c < 9; ++c) {
    text = std::regex_replace(
        text, std::regex(fmt::format("compositors \\{{ id: {} listen: \"[^\"]*\"", c)),
        fmt::format("compositors {{ id: {} listen: \"{}:7810\" metrics_port: 7811", c,
                    hostAddress(30 + c)));
  }
  return text;
}

uint64_t packetsAccepted(const std::string& ctl_json) {
  std::smatch m;
  if (std::regex_search(ctl_json, m, std::regex("\"packets_accepted\"\\s*:\\s*\"?(\\d+)"))) {
    return std::stoull(m[1]);
  }
  return 0;
}

TEST(StackAcrossNamespaces, EveryDaemonOnItsOwnHostRendersEveryFrameWhole) {
  if (!haveStackBinaries()) GTEST_SKIP() << "the stack's programs are not all built (build/bin)";
  if (!fs::exists(kIp)) GTEST_SKIP() << kIp << " (iproute2) is not installed";
  NetnsLab lab;
  if (auto e = lab.start(); !e.empty()) {
    GTEST_SKIP() << "cannot make network namespaces here (needs root with CAP_SYS_ADMIN and "
                    "CAP_NET_ADMIN, e.g. not in an unprivileged container): "
                 << e;
  }
  std::string error;
  std::map<int, std::string> ns;
  for (int host : {0, 1}) ns[host] = lab.addHost(host, &error);
  for (int r = 0; r < 10; ++r) ns[10 + r] = lab.addHost(10 + r, &error);
  for (int c = 0; c < 9; ++c) ns[30 + c] = lab.addHost(30 + c, &error);
  ASSERT_TRUE(error.empty()) << error;

  TempDir dir;
  const fs::path wall = writeFile(dir.file("wall.textproto"), netnsWallText());
  auto wall_file = wall::loadWallFile(wall.string());
  ASSERT_TRUE(wall_file) << wall_file.error().message();
  ASSERT_EQ(wall_file->stated().udp(), hostAddress(0) + ":7800");
  const auto geometry = wall::geometryOf(*wall_file);
  const fs::path dataset = dir.path() / "data";
  auto prep =
      runProgram({binPath("metawall-prep"), "--wall", wall.string(), "--out", dataset.string(),
                  "--synthetic", "skeleton", "--triangles", "20000", "--quiet"},
                 120);
  ASSERT_EQ(prep.exit_code, 0) << prep.err;

  constexpr int kFrames = 6;
  std::vector<std::vector<double>> rows;
  for (int i = 0; i < kFrames; ++i) {
    rows.push_back({0.2 + 0.12 * i, 0.3 + 0.08 * i, 1, 0, 0, 1, 0.3, 0.3, 1});
  }
  const auto script = writeFile(dir.file("gaze.csv"), gazeScriptText(rows));
  const fs::path out = dir.path() / "out";
  // The wall's key, as `metawall-launch units` makes one for a real wall's nodes.
  const fs::path key_file = dir.path() / "stream.key";
  auto key = auth::writeNewStreamKey(key_file);
  ASSERT_TRUE(key) << key.error().message();
  const std::string key_path = key_file.string();
  fs::create_directories(dir.path() / "logs");
  auto log = [&](const std::string& name) { return dir.path() / "logs" / (name + ".log"); };

  std::vector<std::unique_ptr<DaemonProcess>> procs;
  procs.push_back(std::make_unique<DaemonProcess>(
      NetnsLab::inNs(
          ns[0], {binPath("metawall-stated"), "--wall", wall.string(), "--stream-key", key_path}),
      log("stated")));
  // The handheld sends from its own host; the run starts once stated holds every row.
  ASSERT_TRUE(waitUntil(
      [&] {
        auto r = runProgram(
            NetnsLab::inNs(ns[1], {binPath("metawall-ctl"), "--query", wall_file->stated().query(),
                                   "--stream-key", key_path, "--wall", wall.string(), "stats"}),
            10);
        return r.exit_code == 0;
      },
      60s))
      << "stated did not answer at " << wall_file->stated().query() << "\n"
      << procs[0]->log();
  procs.push_back(std::make_unique<DaemonProcess>(
      NetnsLab::inNs(ns[1], {binPath("metawall-handheld"), "--server", wall_file->stated().udp(),
                             "--device", "1", "--rate", "500", "--frame-locked", "--wall",
                             wall.string(), "--script", script}),
      log("handheld")));
  ASSERT_TRUE(waitUntil(
      [&] {
        auto r = runProgram(
            NetnsLab::inNs(ns[1], {binPath("metawall-ctl"), "--query", wall_file->stated().query(),
                                   "--stream-key", key_path, "--wall", wall.string(), "stats"}),
            10);
        return packetsAccepted(r.out) >= kFrames;
      },
      60s))
      << "stated did not get the handheld's packets across the bridge\n"
      << procs[1]->log();

  std::vector<DaemonProcess*> compositors;
  for (int c = 0; c < 9; ++c) {
    procs.push_back(std::make_unique<DaemonProcess>(
        NetnsLab::inNs(
            ns[30 + c],
            {binPath("metawall-compositord"), "--wall", wall.string(), "--id", std::to_string(c),
             "--out", "png:" + out.string(), "--frames", std::to_string(kFrames), "--deadline-ms",
             "20000", "--start-wait-ms", "120000", "--stream-key", key_path, "--stats",
             (dir.path() / fmt::format("c{}.jsonl", c)).string()}),
        log(fmt::format("compositord-{}", c))));
    compositors.push_back(procs.back().get());
  }
  for (int r = 0; r < 10; ++r) {
    procs.push_back(std::make_unique<DaemonProcess>(
        NetnsLab::inNs(ns[10 + r], {binPath("metawall-renderd"), "--wall", wall.string(), "--id",
                                    std::to_string(r), "--dataset", dataset.string(),
                                    "--stream-key", key_path}),
        log(fmt::format("renderd-{}", r))));
  }
  for (int c = 0; c < 9; ++c) {
    const auto code = compositors[c]->wait(180s);
    ASSERT_TRUE(code.has_value()) << "compositor " << c << " did not finish\n"
                                  << compositors[c]->log();
    ASSERT_EQ(*code, 0) << compositors[c]->log();
  }

  for (int c = 0; c < 9; ++c) {
    const auto lines = readJsonLines(dir.path() / fmt::format("c{}.jsonl", c));
    ASSERT_EQ(lines.size(), static_cast<size_t>(kFrames)) << "compositor " << c;
    for (int i = 0; i < kFrames; ++i) {
      SCOPED_TRACE(fmt::format("compositor {} frame {}", c, i + 1));
      EXPECT_EQ(lines[i].frame(), static_cast<uint64_t>(i + 1));
      EXPECT_FALSE(lines[i].degraded());
      EXPECT_EQ(lines[i].renderers_size(), 10);
      if (c == 0) {
        // The gaze of row i crossed two bridges' worth of hosts to reach the frame.
        ASSERT_EQ(lines[i].gaze_px_size(), 2);
        EXPECT_NEAR(lines[i].gaze_px(0), rows[i][0] * 384, 0.5);
        EXPECT_NEAR(lines[i].gaze_px(1), rows[i][1] * 288, 0.5);
      }
    }
  }
  for (int i = 1; i <= kFrames; ++i) {
    auto s = scanout::StitchedWallSink::stitchFromTileDir(out, geometry, i);
    EXPECT_TRUE(s) << s.error().message();
  }
}

}  // namespace
}  // namespace metawall::testing

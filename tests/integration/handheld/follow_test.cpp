// metawall-handheld --follow against a real metawall-stated on 127.0.0.1, the test latching
// frames as a wall's renderers would (QueryClient::snapshot): the handheld sends nothing beyond
// its window ahead of the newest latched frame, keeps every frame's packet there as the frames
// move, and after stated is killed and started again on the same ports sends its window again,
// so the restarted stated latches each frame with its own state.
#include <gtest/gtest.h>
#include <signal.h>

#include <chrono>
#include <filesystem>
#include <memory>
#include <string>
#include <thread>
#include <vector>

#include <fmt/format.h>

#include "compositord_harness.h"
#include "metawall/state/query_client.h"
#include "run_program.h"
#include "temp_dir.h"

namespace metawall::testing {
namespace {

namespace fs = std::filesystem;
using namespace std::chrono_literals;

constexpr uint32_t kDevice = 5;
constexpr uint64_t kWindow = 16;

std::string wallText() {
  return "name: \"follow-test\"\ncolumns: 1\nrows: 1\ntile_width_px: 64\ntile_height_px: 48\n"
         "width_m: 2.0\nheight_m: 1.5\nviewer_distance_m: 2.0\n"
         "stated { udp: \"127.0.0.1:0\" query: \"tcp:127.0.0.1:0\" }\n"
         "renderers { id: 0 }\ncompositors { id: 0 listen: \"127.0.0.1:0\" tiles { column: 0 "
         "row: 0 } }\n";
}

// A metawall-stated on `udp_address` and `query_address` ("127.0.0.1:0", "tcp:127.0.0.1:0": the
// kernel picks), its ports read back from its --port-file.
struct Stated {
  Stated(const TempDir& dir, const std::string& name, const std::string& udp_address,
         const std::string& query_address) {
    const fs::path ports = dir.path() / (name + ".ports");
    process = std::make_unique<DaemonProcess>(
        std::vector<std::string>{binPath("metawall-stated"), "--wall", dir.file("wall.textproto"),
                                 "--udp", udp_address, "--query", query_address, "--port-file",
                                 ports.string()},
        dir.path() / (name + ".log"));
    const auto end = std::chrono::steady_clock::now() + 20s;
    while (std::chrono::steady_clock::now() < end && (udp.empty() || query.empty()) &&
           process->running()) {
      std::this_thread::sleep_for(20ms);
      for (const std::string& line : readLines(ports)) {
        if (line.rfind("udp=", 0) == 0) udp = line.substr(4);
        if (line.rfind("query=tcp:", 0) == 0) query = line.substr(6);
      }
    }
  }
  bool up() const { return !udp.empty() && !query.empty(); }

  std::unique_ptr<DaemonProcess> process;
  std::string udp, query;  // HOST:PORT, tcp:HOST:PORT
};

// Waits until stated accepted at least `count` packets; false after 20 s.
bool waitForAccepted(state::QueryClient& client, uint64_t count) {
  const auto end = std::chrono::steady_clock::now() + 20s;
  while (std::chrono::steady_clock::now() < end) {
    auto stats = client.stats();
    if (!stats) return false;
    if (stats->packets_accepted() >= count) return true;
    std::this_thread::sleep_for(20ms);
  }
  return false;
}

// HandheldPacket.frame of the device's state in the snapshot latched for `frame`; 0 without it.
uint64_t latch(state::QueryClient& client, uint64_t frame) {
  auto snapshot = client.snapshot(frame);
  EXPECT_TRUE(snapshot) << snapshot.error().message();
  if (!snapshot) return 0;
  for (const auto& d : snapshot->devices()) {
    if (d.device_id() == kDevice) return d.packet().frame();
  }
  return 0;
}

TEST(HandheldFollow, KeepsItsWindowAheadOfTheLatchedFramesAndSendsItAgainAfterARestart) {
  TempDir dir;
  writeFile(dir.file("wall.textproto"), wallText());
  auto stated = std::make_unique<Stated>(dir, "stated", "127.0.0.1:0", "tcp:127.0.0.1:0");
  ASSERT_TRUE(stated->up()) << stated->process->log();
  const std::string udp = stated->udp, query = stated->query;
  DaemonProcess handheld(
      {binPath("metawall-handheld"), "--server", udp, "--device", std::to_string(kDevice), "--rate",
       "500", "--frame-locked", "--orbit", "--frames", "1000", "--follow", "--stated", query,
       "--window", std::to_string(kWindow)},
      dir.path() / "handheld.log");
  {
    auto client = state::QueryClient::connect(query, 5000);
    ASSERT_TRUE(client) << client.error().message();
    ASSERT_TRUE(waitForAccepted(*client, 4 * kWindow)) << handheld.log();
    // Nothing is latched: the window is frames 1..16, and a frame beyond it finds the window's
    // last packet, not its own.
    EXPECT_EQ(latch(*client, kWindow + 4), kWindow);
    std::this_thread::sleep_for(200ms);  // the handheld learns of it at its next stats
    // From then on the handheld keeps 16 frames ahead of the newest latched one: frames latched
    // one at a time, each well within the time the window lasts, each find their own packet.
    for (uint64_t frame = kWindow + 5; frame <= 100; ++frame) {
      std::this_thread::sleep_for(30ms);
      ASSERT_EQ(latch(*client, frame), frame) << handheld.log();
    }
  }

  // stated dies and comes back on the same ports: it lost every pending packet.
  stated->process->stop(SIGKILL, 5s);
  stated.reset();
  stated = std::make_unique<Stated>(dir, "stated2", udp, query);
  ASSERT_TRUE(stated->up()) << stated->process->log();
  auto client = state::QueryClient::connect(query, 5000);
  ASSERT_TRUE(client) << client.error().message();
  // A new instance that latched nothing gets the window from frame 1 again: a wall that starts
  // a new run there finds every frame's packet. (What the handheld sent to the old window while
  // stated was away, frames 85 and up, is no use to it.)
  ASSERT_TRUE(waitForAccepted(*client, kWindow)) << handheld.log();
  std::this_thread::sleep_for(200ms);
  for (uint64_t frame = 5; frame <= 60; ++frame) {
    std::this_thread::sleep_for(30ms);
    ASSERT_EQ(latch(*client, frame), frame) << handheld.log();
  }
  handheld.stop(SIGTERM, 5s);
  const std::string log = handheld.log();
  EXPECT_NE(log.find("following the wall through stated at " + query), std::string::npos) << log;
  EXPECT_NE(log.find("2 stream(s)"), std::string::npos) << log;
}

// --follow is a frame-locked handheld's, and --stated and --stream-key go with it; a key needs
// the wall file (the handshake names the wall's fingerprint).
TEST(HandheldFollow, CommandLineErrorsAreClear) {
  TempDir dir;
  const std::string key(64, 'a');
  const std::string key_file = writeFile(dir.file("stream.key"), key + "\n");
  fs::permissions(key_file, fs::perms::owner_read | fs::perms::owner_write);
  const std::vector<std::string> base{
      binPath("metawall-handheld"), "--server", "127.0.0.1:9", "--device", "1", "--orbit"};
  const auto run = [&](std::vector<std::string> more) {
    std::vector<std::string> argv = base;
    argv.insert(argv.end(), more.begin(), more.end());
    return runProgram(argv, 30);
  };
  const ProgramResult not_locked = run({"--follow", "--stated", "tcp:127.0.0.1:9"});
  EXPECT_EQ(not_locked.exit_code, 2);
  EXPECT_NE(not_locked.err.find("--follow goes with --frame-locked"), std::string::npos)
      << not_locked.err;
  const ProgramResult key_alone = run({"--frame-locked", "--stream-key", key_file});
  EXPECT_EQ(key_alone.exit_code, 2);
  EXPECT_NE(key_alone.err.find("--stream-key goes with --follow"), std::string::npos)
      << key_alone.err;
  const ProgramResult no_wall =
      run({"--frame-locked", "--follow", "--stated", "tcp:127.0.0.1:9", "--stream-key", key_file});
  EXPECT_EQ(no_wall.exit_code, 2);
  EXPECT_NE(no_wall.err.find("--follow with a stream key needs --wall FILE"), std::string::npos)
      << no_wall.err;
  const ProgramResult window =
      run({"--frame-locked", "--follow", "--stated", "tcp:127.0.0.1:9", "--window", "5000"});
  EXPECT_EQ(window.exit_code, 2) << window.err;
  // --stated is where --follow asks; without --wall nothing says where stated's queries are.
  const ProgramResult stated_alone = run({"--frame-locked", "--stated", "tcp:127.0.0.1:9"});
  EXPECT_EQ(stated_alone.exit_code, 2);
  EXPECT_NE(stated_alone.err.find("--stated goes with --follow"), std::string::npos)
      << stated_alone.err;
  const ProgramResult nowhere = run({"--frame-locked", "--follow"});
  EXPECT_EQ(nowhere.exit_code, 2);
  EXPECT_NE(nowhere.err.find("where is stated's query address?"), std::string::npos) << nowhere.err;
}

}  // namespace
}  // namespace metawall::testing

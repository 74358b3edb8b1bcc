// The pure parts of the launcher's supervisor (tools/launch supervisor.h): the restart backoff,
// wait statuses in words, the children's environment and the log tail of an error message.
#include "metawall/launch/supervisor.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <csignal>
#include <fstream>
#include <string>
#include <vector>

#include "temp_dir.h"

namespace metawall::launch {
namespace {

using std::chrono::milliseconds;

TEST(SupervisorTest, RestartsBackOffFromHalfASecondDoublingUntilTheyAreUsedUp) {
  ASSERT_EQ(kMaxRestarts, 3);
  EXPECT_EQ(restartDelay(0), milliseconds(500));
  EXPECT_EQ(restartDelay(1), milliseconds(1000));
  EXPECT_EQ(restartDelay(2), milliseconds(2000));
  EXPECT_FALSE(restartDelay(3).has_value());
  EXPECT_FALSE(restartDelay(10).has_value());
}

TEST(SupervisorTest, WaitStatusesInWords) {
  // Wait statuses as the kernel encodes them: exit code in the second byte, signal in the first.
  EXPECT_EQ(describeStatus(0), "exited with status 0");
  EXPECT_EQ(describeStatus(3 << 8), "exited with status 3");
  EXPECT_EQ(describeStatus(SIGKILL), "was killed by signal 9 (Killed)");
  EXPECT_EQ(describeStatus(SIGSEGV), "was killed by signal 11 (Segmentation fault)");
}

TEST(SupervisorTest, ChildrenGetOurEnvironmentWithOurNotifySocketAndNoWatchdogOrSockets) {
  const char* env[] = {"PATH=/usr/bin",
                       "NOTIFY_SOCKET=/run/systemd/notify",
                       "WATCHDOG_USEC=3000000",
                       "WATCHDOG_PID=1",
                       "LISTEN_FDS=2",
                       "LISTEN_PID=1",
                       "HOME=/root",
                       "MY_NOTIFY_SOCKET=kept",
                       nullptr};
  EXPECT_EQ(childEnvironment(env, "@metawall-launch-42-0"),
            (std::vector<std::string>{"PATH=/usr/bin", "HOME=/root", "MY_NOTIFY_SOCKET=kept",
                                      "NOTIFY_SOCKET=@metawall-launch-42-0"}));
  const char* empty[] = {nullptr};
  EXPECT_EQ(childEnvironment(empty, "@x"), (std::vector<std::string>{"NOTIFY_SOCKET=@x"}));
}

TEST(SupervisorTest, LogTailIsTheLastLinesIndented) {
  metawall::testing::TempDir dir;
  const auto log = dir.path() / "renderd-0.log";
  {
    std::ofstream out(log);
    for (int i = 1; i <= 20; ++i) out << "line " << i << "\n";
  }
  EXPECT_EQ(logTail(log, 3), "    line 18\n    line 19\n    line 20\n");
  const std::string all = logTail(log);  // 15 by default
  EXPECT_EQ(all.rfind("    line 6\n", 0), 0u);
  EXPECT_EQ(std::count(all.begin(), all.end(), '\n'), 15);
  EXPECT_EQ(logTail(dir.path() / "missing.log"), "    (empty)\n");
}

}  // namespace
}  // namespace metawall::launch

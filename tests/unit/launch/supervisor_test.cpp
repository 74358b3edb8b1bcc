// The launcher's supervisor (tools/launch supervisor.h): its pure parts (the restart backoff,
// which exits a restart cannot mend, wait statuses in words, the children's environment and the
// log tail of an error message), and stopAll with real children: those that talk on the notify
// socket on their way out stop at once, one that ignores SIGTERM is killed after the grace period.
#include "metawall/launch/supervisor.h"

#include <gtest/gtest.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <csignal>
#include <filesystem>
#include <fstream>
#include <string>
#include <thread>
#include <vector>

#include "metawall/core/exit_codes.h"
#include "metawall/launch/notify_socket.h"
#include "metawall/net/event_loop.h"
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

TEST(SupervisorTest, SetUpAndUsageErrorsAreNotWorthARestart) {
  // Wait statuses as the kernel encodes them: exit code in the second byte, signal in the first.
  EXPECT_TRUE(isSetupFailure(core::kExitSetup << 8));
  EXPECT_TRUE(isSetupFailure(core::kExitUsage << 8));
  EXPECT_FALSE(isSetupFailure(0));
  EXPECT_FALSE(isSetupFailure(core::kExitFailure << 8));
  EXPECT_FALSE(isSetupFailure(4 << 8));
  EXPECT_FALSE(isSetupFailure(127 << 8));  // an exec that failed
  EXPECT_FALSE(isSetupFailure(SIGKILL));
  EXPECT_FALSE(isSetupFailure(SIGSEGV));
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

// A child that says READY=1 on NOTIFY_SOCKET and, on SIGTERM, 40 more notifications and
// STOPPING=1 before it exits 0: more than the socket's queue holds (net.unix.max_dgram_qlen, 10 by
// default), so each send blocks until the supervisor reads the socket.
constexpr const char* kTalkativeChild = R"(
import os, signal, socket, sys, time
address = os.environ["NOTIFY_SOCKET"]
if address.startswith("@"):
    address = "\0" + address[1:]
s = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
s.connect(address)
def stop(signo, frame):
    for i in range(40):
        s.send(b"STATUS=stopping %d" % i)
    s.send(b"STOPPING=1")
    sys.exit(0)
signal.signal(signal.SIGTERM, stop)
s.send(b"READY=1")
while True:
    time.sleep(1)
)";

constexpr const char* kPython = "/usr/bin/python3";

TEST(SupervisorTest, StopAllReadsTheNotifySocketSoThatTalkativeChildrenStopAtOnce) {
  if (::access(kPython, X_OK) != 0) GTEST_SKIP() << kPython << " is not installed";
  metawall::testing::TempDir dir;
  net::EventLoop loop;
  Supervisor supervisor(loop, [](SupervisedDaemon&) {});
  size_t messages = 0, ready = 0;
  auto socket = NotifySocket::open(loop, [&](pid_t pid, const std::string& message) {
    ++messages;
    if (SupervisedDaemon* d = supervisor.notified(pid, message);
        d != nullptr && saysReady(message)) {
      ++ready;
    }
  });
  ASSERT_TRUE(socket.ok()) << socket.error().message();
  const char* env[] = {nullptr};
  supervisor.setEnvironment(childEnvironment(env, (*socket)->address()));
  constexpr int kChildren = 4;
  for (int i = 0; i < kChildren; ++i) {
    DaemonSpec spec{"child-" + std::to_string(i),
                    DaemonKind::kRenderer,
                    static_cast<uint32_t>(i),
                    {kPython, "-c", kTalkativeChild}};
    SupervisedDaemon& d = supervisor.add(std::move(spec), dir.path() / ("child.log"));
    ASSERT_TRUE(supervisor.start(d).ok());
  }
  const auto ready_by = std::chrono::steady_clock::now() + std::chrono::seconds(20);
  while (ready < kChildren && std::chrono::steady_clock::now() < ready_by) {
    loop.runFor(std::chrono::milliseconds(20));
  }
  ASSERT_EQ(ready, static_cast<size_t>(kChildren)) << logTail(dir.path() / "child.log");

  constexpr double kGraceS = 5;
  const auto t0 = std::chrono::steady_clock::now();
  supervisor.stopAll(kGraceS, [&] { (*socket)->drain(); });
  const double took = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  EXPECT_EQ(supervisor.alive(), 0u);
  for (const auto& d : supervisor.daemons()) {
    EXPECT_EQ(d->last_exit, "exited with status 0") << d->spec.name;
  }
  // Every notification was read: READY=1, then 41 on the way out, from each child.
  EXPECT_EQ(messages, static_cast<size_t>(kChildren * 42));
  EXPECT_LT(took, kGraceS) << "a child waited for SIGKILL";
}

TEST(SupervisorTest, StopAllKillsAChildThatIgnoresSigtermAfterTheGracePeriod) {
  metawall::testing::TempDir dir;
  net::EventLoop loop;
  Supervisor supervisor(loop, [](SupervisedDaemon&) {});
  const char* env[] = {nullptr};
  supervisor.setEnvironment(childEnvironment(env, "@none"));
  // The shell ignores SIGTERM and waits for its sleep (which inherits the ignored disposition):
  // only SIGKILL, to it and its process group, ends them.
  SupervisedDaemon& deaf =
      supervisor.add({"deaf",
                      DaemonKind::kRenderer,
                      0,
                      {"/bin/sh", "-c", "trap '' TERM; echo $((40 + 2)); sleep 30; echo never"}},
                     dir.path() / "deaf.log");
  SupervisedDaemon& polite = supervisor.add(
      {"polite", DaemonKind::kRenderer, 1, {"/bin/sleep", "30"}}, dir.path() / "polite.log");
  ASSERT_TRUE(supervisor.start(deaf).ok());
  ASSERT_TRUE(supervisor.start(polite).ok());
  // Until the shell has set its trap (it prints 42, which its command line, at the top of the
  // log, does not hold).
  const auto up_by = std::chrono::steady_clock::now() + std::chrono::seconds(10);
  while (logTail(deaf.log).find("    42\n") == std::string::npos &&
         std::chrono::steady_clock::now() < up_by) {
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  }
  const auto t0 = std::chrono::steady_clock::now();
  supervisor.stopAll(0.3);
  const double took = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  EXPECT_EQ(supervisor.alive(), 0u);
  EXPECT_EQ(polite.last_exit, "was killed by signal 15 (Terminated)");
  EXPECT_EQ(deaf.last_exit, "was killed by signal 9 (Killed)");
  EXPECT_GE(took, 0.3);
  EXPECT_LT(took, 3.0);
  EXPECT_EQ(logTail(deaf.log).find("    never\n"), std::string::npos);
}

}  // namespace
}  // namespace metawall::launch

#include "metawall/net/systemd.h"

#include <gtest/gtest.h>
#include <stdlib.h>
#include <sys/socket.h>
#include <sys/un.h>
#include <unistd.h>

#include <string>
#include <vector>

#include "metawall/net/address.h"
#include "test_util.h"

namespace metawall::net {
namespace {

using namespace std::chrono_literals;

// Plays systemd's side: a datagram socket named by NOTIFY_SOCKET, for the test's duration.
class FakeNotifySocket {
 public:
  FakeNotifySocket() : path_(dir_.file("notify")) {
    fd_ = ::socket(AF_UNIX, SOCK_DGRAM | SOCK_CLOEXEC | SOCK_NONBLOCK, 0);
    auto addr = unixSocketAddress(path_);
    EXPECT_EQ(::bind(fd_, addr->get(), addr->length()), 0);
    setenv("NOTIFY_SOCKET", path_.c_str(), 1);
  }
  ~FakeNotifySocket() {
    unsetenv("NOTIFY_SOCKET");
    unsetenv("WATCHDOG_USEC");
    unsetenv("WATCHDOG_PID");
    ::close(fd_);
  }
  // Every datagram received so far, with the monotonic time it was read.
  std::vector<std::pair<std::string, int64_t>> drain() {
    std::vector<std::pair<std::string, int64_t>> out;
    char buf[512];
    for (;;) {
      const ssize_t n = ::recv(fd_, buf, sizeof(buf), 0);
      if (n < 0) break;
      out.emplace_back(std::string(buf, static_cast<size_t>(n)), nowUs());
    }
    return out;
  }

 private:
  testing::TempDir dir_;
  std::string path_;
  int fd_ = -1;
};

TEST(Systemd, NotifyReadySendsReadyToTheNotifySocket) {
  FakeNotifySocket systemd;
  EXPECT_TRUE(notifyReady());
  EXPECT_TRUE(notifyStatus("serving\nframe 1"));
  EXPECT_TRUE(notifyStopping());
  const auto got = systemd.drain();
  ASSERT_EQ(got.size(), 3u);
  EXPECT_EQ(got[0].first, "READY=1");
  EXPECT_EQ(got[1].first, "STATUS=serving frame 1");
  EXPECT_EQ(got[2].first, "STOPPING=1");
}

TEST(Systemd, NotificationsAreNoOpsWithoutNotifySocket) {
  unsetenv("NOTIFY_SOCKET");
  EXPECT_FALSE(notifyReady());
  EXPECT_FALSE(notifyStatus("x"));
}

TEST(Systemd, WatchdogPingsAtHalfTheIntervalOnlyWhileFramesProgress) {
  FakeNotifySocket systemd;
  setenv("WATCHDOG_USEC", "100000", 1);
  setenv("WATCHDOG_PID", std::to_string(getpid()).c_str(), 1);
  EventLoop loop;
  bool progressing = true;
  std::vector<std::pair<std::string, int64_t>> pings;
  Timer collect(loop, [&] {
    for (auto& p : systemd.drain()) pings.push_back(p);
  });
  collect.startPeriodic(1ms);
  WatchdogPinger pinger(loop, [&] { return progressing; });
  ASSERT_TRUE(pinger.enabled());
  EXPECT_EQ(pinger.watchdogTimeout(), 100ms);
  const int64_t start = nowUs();
  EXPECT_TRUE(testing::runUntil(
      loop, [&] { return pings.size() >= 3; }, 2000ms));
  ASSERT_GE(pings.size(), 3u);
  for (const auto& p : pings) EXPECT_EQ(p.first, "WATCHDOG=1");
  // First ping one half interval in, then every 50 ms (loose bounds: a shared machine).
  EXPECT_GE(pings[0].second - start, 40'000);
  const int64_t gap = pings[2].second - pings[1].second;
  EXPECT_GT(gap, 30'000);
  EXPECT_LT(gap, 150'000);

  progressing = false;  // frames stall: no more pings, so systemd would restart us
  loop.runFor(20ms);    // a ping already on its way may still land
  pings.clear();
  const uint64_t sent = pinger.pings();
  loop.runFor(180ms);
  EXPECT_TRUE(pings.empty()) << pings.size() << " pings while stalled";
  EXPECT_EQ(pinger.pings(), sent);
  EXPECT_GE(pinger.skipped(), 2u);
}

TEST(Systemd, WatchdogIsOffForAnotherProcessOrWithoutWatchdogUsec) {
  FakeNotifySocket systemd;
  EventLoop loop;
  unsetenv("WATCHDOG_USEC");
  {
    WatchdogPinger pinger(loop, [] { return true; });
    EXPECT_FALSE(pinger.enabled());
  }
  setenv("WATCHDOG_USEC", "100000", 1);
  setenv("WATCHDOG_PID", std::to_string(getpid() + 1).c_str(), 1);
  WatchdogPinger pinger(loop, [] { return true; });
  EXPECT_FALSE(pinger.enabled());
  loop.runFor(80ms);
  EXPECT_TRUE(systemd.drain().empty());
}

}  // namespace
}  // namespace metawall::net

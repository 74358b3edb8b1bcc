#include "metawall/daemon/daemon_shell.h"

#include <signal.h>
#include <sys/resource.h>
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <string>

#include <gtest/gtest.h>

#include "metawall/core/log.h"
#include "temp_dir.h"

namespace metawall::daemon {
namespace {

using namespace std::chrono_literals;

TEST(BuildInfo, ExportsOneGaugeSampleLabelledWithTheVersionAndProgram) {
  core::initLogging("metawall-test");
  net::MetricsRegistry registry;
  registerBuildInfo(registry);
  registerBuildInfo(registry);  // a second module's call must not make it 2
  const std::string page = registry.render();
  EXPECT_NE(page.find("# TYPE metawall_build_info gauge\n"), std::string::npos) << page;
  const std::string sample = std::string("\nmetawall_build_info{version=\"") + METAWALL_VERSION +
                             "\",program=\"metawall-test\"} 1\n";
  EXPECT_NE(page.find(sample), std::string::npos) << page;
  EXPECT_EQ(page.find(sample, page.find(sample) + 1), std::string::npos) << page;
}

TEST(DaemonShell, RaisesTheDescriptorLimitToWhatTheUnitsSetButNeverLowersIt) {
  rlimit original{};
  ASSERT_EQ(getrlimit(RLIMIT_NOFILE, &original), 0);
  ASSERT_GE(original.rlim_max, rlim_t{256});
  rlimit low = original;
  low.rlim_cur = 256;  // a login session's limit, or lower
  ASSERT_EQ(setrlimit(RLIMIT_NOFILE, &low), 0);
  {
    net::EventLoop loop;
    DaemonShell shell(loop);
  }
  rlimit now{};
  ASSERT_EQ(getrlimit(RLIMIT_NOFILE, &now), 0);
  EXPECT_EQ(now.rlim_cur, std::min<rlim_t>(original.rlim_max, kWantedDescriptors));
  EXPECT_EQ(now.rlim_max, original.rlim_max);
  // Already above what a daemon wants (the hard limit, when it is higher): left as it is.
  rlimit high = original;
  high.rlim_cur = original.rlim_max;
  ASSERT_EQ(setrlimit(RLIMIT_NOFILE, &high), 0);
  raiseDescriptorLimit();
  ASSERT_EQ(getrlimit(RLIMIT_NOFILE, &now), 0);
  EXPECT_EQ(now.rlim_cur, original.rlim_max);
  ASSERT_EQ(setrlimit(RLIMIT_NOFILE, &original), 0);
}

TEST(DaemonShell, SigtermRunsTheHookAndStopsTheLoop) {
  net::EventLoop loop;
  DaemonShell shell(loop);
  bool hooked = false;
  shell.stopOnSignals([&] { hooked = true; });
  net::Timer raiser(loop, [] { kill(getpid(), SIGTERM); });
  raiser.start(1ms);
  const auto t0 = std::chrono::steady_clock::now();
  loop.runFor(10s);
  EXPECT_TRUE(hooked);
  EXPECT_LT(std::chrono::steady_clock::now() - t0, 5s);
}

TEST(DaemonShell, ServesMetricsOnAKernelPickedPortAndWritesItToThePortFile) {
  net::EventLoop loop;
  DaemonShell shell(loop);
  net::MetricsRegistry registry;
  EXPECT_EQ(shell.metricsPort(), 0);
  ASSERT_TRUE(shell.serveMetrics(registry, "127.0.0.1:0"));
  EXPECT_NE(shell.metricsPort(), 0);

  testing::TempDir dir;
  PortFile ports;
  ports.add("metrics", std::to_string(shell.metricsPort()));
  ASSERT_TRUE(shell.writePortFile(dir / "ports", ports));
  auto read = PortFile::read(dir / "ports");
  ASSERT_TRUE(read);
  EXPECT_EQ(read->port("metrics"), shell.metricsPort());
  // No path: nothing is written and that is not an error.
  EXPECT_TRUE(shell.writePortFile({}, ports));
}

TEST(DaemonShell, NoAddressServesNothingAndABadOneNamesItself) {
  net::EventLoop loop;
  DaemonShell shell(loop);
  net::MetricsRegistry registry;
  EXPECT_TRUE(shell.serveMetrics(registry, ""));
  EXPECT_EQ(shell.metricsPort(), 0);
  auto s = shell.serveMetrics(registry, "not-an-address");
  ASSERT_FALSE(s);
  EXPECT_NE(s.error().message().find("not-an-address"), std::string::npos);
}

TEST(DaemonShell, WatchdogIsOffWithoutSystemd) {
  unsetenv("WATCHDOG_USEC");
  net::EventLoop loop;
  DaemonShell shell(loop);
  EXPECT_EQ(shell.watchdog(), nullptr);
  shell.startWatchdog([] { return true; });
  ASSERT_NE(shell.watchdog(), nullptr);
  EXPECT_FALSE(shell.watchdog()->enabled());
  shell.ready("test");  // no NOTIFY_SOCKET: a no-op
}

}  // namespace
}  // namespace metawall::daemon

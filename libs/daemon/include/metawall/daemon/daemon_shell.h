// What every metawall daemon does around its own loop, in one place (docs/ARCHITECTURE.md
// "Style"): SIGINT and SIGTERM as loop events that stop it cleanly, /metrics on an address, the
// port file, the systemd watchdog fed only while frames progress, and READY=1 once everything is
// bound. A daemon's set-up reads
//
//   DaemonShell shell(loop, "renderer 3");
//   if (auto s = shell.serveMetrics(registry, address); !s) return s;
//   ... bind its own sockets ...
//   if (auto s = shell.writePortFile(path, ports); !s) return s;
//   shell.stopOnSignals([this] { stopping_ = true; });
//   shell.startWatchdog([this] { return progressed(); });
//   shell.ready();
//
// Threads: a loop object (event_loop.h); every call on the loop's thread. Destroy it before the
// loop; it owns the signal handler, the metrics server and the watchdog pinger.
#pragma once

#include <sys/resource.h>

#include <cstdint>
#include <filesystem>
#include <functional>
#include <memory>
#include <string>
#include <string_view>

#include "metawall/core/result.h"
#include "metawall/daemon/port_file.h"
#include "metawall/net/event_loop.h"
#include "metawall/net/metrics.h"
#include "metawall/net/systemd.h"

namespace metawall::daemon {

// The descriptors a daemon wants: what the units set (LimitNOFILE=). Each daemon caps the
// connections it holds far below it; the margin is for a wall's peers, files and the kernel's
// pace at closing sockets.
inline constexpr rlim_t kWantedDescriptors = 65536;

// Raises the soft RLIMIT_NOFILE to kWantedDescriptors, or to the hard limit when that is lower:
// a daemon started from a shell (metawall-launch, by hand) gets the 1,024 of a login session,
// which a wall's idle strangers could use up before any cap of ours bites. Never lowers it.
void raiseDescriptorLimit();

// Adds metawall_build_info{version="<METAWALL_VERSION>"} 1 to `registry`, so that a dashboard
// shows which build each daemon runs (Prometheus's job and instance labels tell the daemons
// apart). Every daemon calls it where it registers its metrics; calling it again changes nothing.
void registerBuildInfo(net::MetricsRegistry& registry);

class DaemonShell {
 public:
  // Raises the descriptor limit (raiseDescriptorLimit) first.
  explicit DaemonShell(net::EventLoop& loop);
  ~DaemonShell();
  DaemonShell(const DaemonShell&) = delete;
  DaemonShell& operator=(const DaemonShell&) = delete;

  // Serves `registry` as /metrics on "HOST:PORT" (port 0: the kernel picks). An empty address
  // serves nothing. The registry must outlive the shell. The error names the address.
  core::Status serveMetrics(const net::MetricsRegistry& registry, std::string_view address);
  // The bound /metrics port, 0 when none is served.
  uint16_t metricsPort() const;

  // Writes `ports` to `path` (nothing when path is empty); the error names the path.
  core::Status writePortFile(const std::filesystem::path& path, const PortFile& ports) const;

  // On SIGINT or SIGTERM: logs it, tells systemd STOPPING=1, calls `before_stop` (may be empty)
  // and stops the loop. The signals' previous dispositions come back when the shell goes.
  void stopOnSignals(std::function<void()> before_stop);

  // Pings the systemd watchdog at half its timeout while `progressing()` returns true at the tick
  // (net::WatchdogPinger); nothing without a watchdog.
  void startWatchdog(std::function<bool()> progressing);
  const net::WatchdogPinger* watchdog() const { return watchdog_.get(); }

  // READY=1 (and STATUS=<status> when not empty): every socket is bound.
  void ready(std::string_view status = {});

 private:
  net::EventLoop& loop_;
  std::unique_ptr<net::MetricsServer> metrics_server_;
  std::unique_ptr<net::SignalHandler> signals_;
  std::unique_ptr<net::WatchdogPinger> watchdog_;
};

}  // namespace metawall::daemon

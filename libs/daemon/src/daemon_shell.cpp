#include "metawall/daemon/daemon_shell.h"

#include <sys/resource.h>

#include <algorithm>
#include <csignal>

#include "metawall/core/log.h"

namespace metawall::daemon {

void raiseDescriptorLimit() {
  rlimit limit{};
  if (getrlimit(RLIMIT_NOFILE, &limit) != 0 || limit.rlim_cur >= kWantedDescriptors) return;
  const rlim_t wanted = std::min<rlim_t>(limit.rlim_max, kWantedDescriptors);
  if (wanted <= limit.rlim_cur) return;
  const rlim_t was = limit.rlim_cur;
  limit.rlim_cur = wanted;
  if (setrlimit(RLIMIT_NOFILE, &limit) == 0) {
    MW_DEBUG("descriptor limit raised from {} to {}", was, wanted);
  }
}

void registerBuildInfo(net::MetricsRegistry& registry) {
  registry.info("metawall_build_info", "Always 1; labelled with the metawall version and program",
                {{"version", METAWALL_VERSION}, {"program", std::string(core::logProgram())}});
}

DaemonShell::DaemonShell(net::EventLoop& loop) : loop_(loop) {
  raiseDescriptorLimit();
}

DaemonShell::~DaemonShell() = default;

core::Status DaemonShell::serveMetrics(const net::MetricsRegistry& registry,
                                       std::string_view address) {
  if (address.empty()) return {};
  auto server = net::MetricsServer::start(loop_, registry, address);
  if (!server) return server.error().context(fmt::format("metrics {}", address));
  metrics_server_ = std::move(*server);
  return {};
}

uint16_t DaemonShell::metricsPort() const {
  return metrics_server_ ? metrics_server_->localPort() : 0;
}

core::Status DaemonShell::writePortFile(const std::filesystem::path& path,
                                        const PortFile& ports) const {
  if (path.empty()) return {};
  return ports.write(path);
}

void DaemonShell::stopOnSignals(std::function<void()> before_stop) {
  signals_ =
      std::make_unique<net::SignalHandler>(loop_, std::initializer_list<int>{SIGINT, SIGTERM},
                                           [this, before_stop = std::move(before_stop)](int signo) {
                                             MW_INFO("signal {}: stopping", signo);
                                             net::notifyStopping();
                                             if (before_stop) before_stop();
                                             loop_.stop();
                                           });
}

void DaemonShell::startWatchdog(std::function<bool()> progressing) {
  watchdog_ = std::make_unique<net::WatchdogPinger>(loop_, std::move(progressing));
}

void DaemonShell::ready(std::string_view status) {
  if (!status.empty()) net::notifyStatus(status);
  net::notifyReady();
}

}  // namespace metawall::daemon

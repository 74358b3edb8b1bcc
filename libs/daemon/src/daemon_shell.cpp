#include "metawall/daemon/daemon_shell.h"

#include <csignal>

#include "metawall/core/log.h"

namespace metawall::daemon {

DaemonShell::DaemonShell(net::EventLoop& loop) : loop_(loop) {}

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

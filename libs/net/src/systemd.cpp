#include "metawall/net/systemd.h"

#include <systemd/sd-daemon.h>

#include <cstdlib>
#include <cstring>
#include <string>

#include "metawall/core/log.h"

namespace metawall::net {

namespace {

bool notify(const std::string& state) {
  const int rc = sd_notify(0, state.c_str());
  if (rc < 0) {
    MW_WARN("sd_notify({}): {}", state.substr(0, state.find('=')), std::strerror(-rc));
    return false;
  }
  return rc > 0;
}

}  // namespace

bool notifyReady() {
  return notify("READY=1");
}

bool notifyStatus(std::string_view text) {
  std::string state = "STATUS=";
  state += text;
  for (char& c : state) {
    if (c == '\n') c = ' ';  // a newline would start another assignment
  }
  return notify(state);
}

bool notifyStopping() {
  return notify("STOPPING=1");
}

WatchdogPinger::WatchdogPinger(EventLoop& loop, std::function<bool()> progressing)
    : progressing_(std::move(progressing)), timer_(loop, [this] { tick(); }) {
  uint64_t usec = 0;
  // > 0 only when WATCHDOG_USEC is set and WATCHDOG_PID, if set, is this process.
  if (sd_watchdog_enabled(0, &usec) > 0 && usec > 0) {
    interval_ = std::chrono::microseconds(usec);
    timer_.startPeriodic(std::chrono::microseconds(usec / 2 > 0 ? usec / 2 : 1));
    MW_DEBUG("watchdog: {} us, pinging every {} us while progressing", usec, usec / 2);
  }
}

WatchdogPinger::~WatchdogPinger() = default;

void WatchdogPinger::tick() {
  if (!progressing_ || !progressing_()) {
    // No ping: if the pipeline stays stuck, systemd's watchdog restarts the service.
    ++skipped_;
    return;
  }
  if (sd_notify(0, "WATCHDOG=1") > 0) ++pings_;
}

}  // namespace metawall::net

// Service readiness and liveness for systemd (sd_notify(3), sd_watchdog_enabled(3)); see
// docs/ARCHITECTURE.md "Style": READY=1 only once sockets are bound (and, for renderers and
// compositors, the GL context exists); watchdog pings from a loop timer at half of WATCHDOG_USEC,
// only while frames progress, so that a daemon whose pipeline is stuck is restarted although its
// loop still spins.
//
// Without NOTIFY_SOCKET in the environment (not run by systemd, or Type= not notify) every
// notification is a no-op. The functions are thread-safe; WatchdogPinger is a loop object.
#pragma once

#include <chrono>
#include <cstdint>
#include <functional>
#include <string_view>

#include "metawall/net/event_loop.h"

namespace metawall::net {

// Each returns true when the notification was sent, false when there is no NOTIFY_SOCKET or
// sending failed (logged as a warning: the daemon goes on either way).
bool notifyReady();                        // "READY=1"
bool notifyStatus(std::string_view text);  // "STATUS=<text>" (a newline in text is replaced)
bool notifyStopping();                     // "STOPPING=1"

// Pings the systemd watchdog ("WATCHDOG=1") every half WATCHDOG_USEC, from a periodic Timer on
// the loop, but only when `progressing()` returns true at that tick, e.g. "the frame counter
// moved since the last tick". When the service has no watchdog (WATCHDOG_USEC unset, or
// WATCHDOG_PID names another process) the pinger does nothing. `progressing` runs on the loop
// thread and must stay callable while the pinger exists.
class WatchdogPinger {
 public:
  WatchdogPinger(EventLoop& loop, std::function<bool()> progressing);
  ~WatchdogPinger();
  WatchdogPinger(const WatchdogPinger&) = delete;
  WatchdogPinger& operator=(const WatchdogPinger&) = delete;

  bool enabled() const { return interval_.count() > 0; }
  // The watchdog timeout systemd gave (0 when disabled); pings come every half of it.
  std::chrono::microseconds watchdogTimeout() const { return interval_; }
  uint64_t pings() const { return pings_; }
  // Ticks at which progressing() was false, so no ping was sent.
  uint64_t skipped() const { return skipped_; }

 private:
  void tick();

  std::function<bool()> progressing_;
  std::chrono::microseconds interval_{0};
  Timer timer_;
  uint64_t pings_ = 0;
  uint64_t skipped_ = 0;
};

}  // namespace metawall::net

// The launcher's NOTIFY_SOCKET (launcher.h "Order": Type=notify readiness through our own
// socket): an abstract unix datagram socket with SO_PASSCRED, so that the kernel stamps every
// notification with the sender's pid, as systemd's own socket does. Children find it through
// the NOTIFY_SOCKET variable (sd_notify(3)) and send READY=1 on it like under systemd.
//
// Threads: the loop's; the callback runs there.
#pragma once

#include <sys/types.h>

#include <functional>
#include <memory>
#include <string>
#include <string_view>

#include "metawall/core/result.h"
#include "metawall/net/event_loop.h"

namespace metawall::launch {

class NotifySocket {
 public:
  // Gets each datagram's text and its sender's pid (0 when the kernel gave none).
  using OnMessage = std::function<void(pid_t pid, const std::string& message)>;

  // Binds a fresh abstract name ("metawall-launch-PID-N") and watches it on `loop`, which must
  // outlive the socket. Errors name the call that failed.
  static core::Result<std::unique_ptr<NotifySocket>> open(net::EventLoop& loop,
                                                          OnMessage on_message);
  ~NotifySocket();
  NotifySocket(const NotifySocket&) = delete;
  NotifySocket& operator=(const NotifySocket&) = delete;

  // Reads every datagram waiting on the socket now, passing each to the callback, without
  // waiting for more. The loop does this whenever the socket is readable; a caller that blocks
  // the loop while children still talk (stopping them) calls it itself.
  void drain();

  // The value of NOTIFY_SOCKET ("@" = the abstract namespace, sd_notify(3)).
  std::string address() const { return "@" + name_; }

 private:
  explicit NotifySocket(OnMessage on_message) : on_message_(std::move(on_message)) {}

  int fd_ = -1;
  std::string name_;
  std::unique_ptr<net::FdWatcher> watcher_;
  OnMessage on_message_;
};

// Pure: true when one line of a notification (newline-separated assignments, sd_notify(3)) is
// exactly READY=1.
bool saysReady(std::string_view message);

}  // namespace metawall::launch

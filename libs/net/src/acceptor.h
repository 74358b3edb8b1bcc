// Acceptor: a listening socket on the loop with the bounds of accept_limits.h (the connection
// cap, the back-off when accept fails). Internal to libs/net: FramedListener and MetricsServer
// build on it.
#pragma once

#include <sys/socket.h>

#include <functional>
#include <memory>
#include <string>

#include "metawall/core/log.h"
#include "metawall/core/result.h"
#include "metawall/net/accept_limits.h"
#include "metawall/net/event_loop.h"

struct evconnlistener;

namespace metawall::net {

class Acceptor {
 public:
  // Receives each accepted socket (non-blocking, close-on-exec), which it owns from then on,
  // the peer's address, and the slot that counts it against the cap until released.
  using Handler = std::function<void(int fd, const sockaddr* addr, int len, AcceptSlot slot)>;

  // Takes `fd`, a socket already listening, and closes it when destroyed (or on failure).
  // `name` says which endpoint, in logs ("tcp:127.0.0.1:7810", "metrics 127.0.0.1:9100").
  static core::Result<std::unique_ptr<Acceptor>> create(EventLoop& loop, int fd, std::string name,
                                                        ListenerOptions options, Handler handler);
  ~Acceptor();
  Acceptor(const Acceptor&) = delete;
  Acceptor& operator=(const Acceptor&) = delete;

  const ListenerStats& stats() const { return stats_; }
  // Connections accepted whose slots are still held.
  size_t open() const { return *open_; }
  // True while accepts are paused after a failure.
  bool paused() const { return resume_.active(); }

 private:
  Acceptor(EventLoop& loop, std::string name, ListenerOptions options, Handler handler);
  static void onAccept(evconnlistener*, int fd, sockaddr* addr, int len, void* self);
  static void onError(evconnlistener*, void* self);
  void failed(AcceptFailure failure);

  std::string name_;
  ListenerOptions options_;
  Handler handler_;
  evconnlistener* listener_ = nullptr;
  std::shared_ptr<size_t> open_ = std::make_shared<size_t>(0);
  ListenerStats stats_;
  // A listener under attack would otherwise log a line per connection.
  core::RateLimitedLog log_{1.0, 5.0};
  Timer resume_;  // re-enables accepting after a failure
};

}  // namespace metawall::net

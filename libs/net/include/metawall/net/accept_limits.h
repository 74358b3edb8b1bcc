// Bounds on what clients can make an endpoint hold before anything they say is read: how many
// connections one listening socket keeps open at once, and what it does when accept(2) fails
// for lack of descriptors. Shared by FramedListener (framed_stream.h) and MetricsServer
// (metrics.h).
//
// The cap. A connection that arrives while `max_connections` of the listener's connections are
// open (accepted and not yet closed, whoever owns them now) is accepted and closed at once, so
// the client learns of it (end of stream) instead of waiting in the kernel's backlog, and the
// daemon keeps its descriptors for the peers it has. It is counted, and logged rate-limited.
//
// Out of descriptors. When accept fails with EMFILE or ENFILE (or ENOBUFS, ENOMEM), the pending
// connection stays in the backlog and keeps the socket readable, so accepting again at once
// would spin the loop. The listener stops accepting for `accept_backoff` instead, counts the
// failure and logs it rate-limited; the pending connection is taken once descriptors are free
// again.
#pragma once

#include <chrono>
#include <cstddef>
#include <cstdint>
#include <functional>
#include <memory>
#include <string_view>

namespace metawall::net {

// Why a listener did not take a connection (ListenerOptions::on_failure).
enum class AcceptFailure {
  kConnectionCap,  // accepted and closed at once: max_connections were open
  kNoDescriptors,  // accept failed with EMFILE, ENFILE, ENOBUFS or ENOMEM; accepts paused
  kError,          // accept failed otherwise; accepts paused
};

// The failure's metric label: "connection_cap", "no_descriptors" or "accept_error".
std::string_view acceptFailureName(AcceptFailure failure);

struct ListenerOptions {
  // Connections open at once (0 = no cap, as before these options existed).
  size_t max_connections = 0;
  // How long accepting pauses after accept failed.
  std::chrono::milliseconds accept_backoff{100};
  // Told of each failure above, on the loop thread, for the owner's counters; may be empty. Must
  // not destroy the listener.
  std::function<void(AcceptFailure failure)> on_failure;
};

struct ListenerStats {
  uint64_t accepted = 0;        // handed to the owner
  uint64_t refused_cap = 0;     // closed at once by the cap
  uint64_t no_descriptors = 0;  // accepts that failed for lack of descriptors or memory
  uint64_t accept_errors = 0;   // accepts that failed otherwise
};

// One open connection of a listener, counted against its cap until this is destroyed or
// reset(). Move-only. Outlives its listener safely.
class AcceptSlot {
 public:
  AcceptSlot() = default;
  explicit AcceptSlot(std::shared_ptr<size_t> open) : open_(std::move(open)) {
    if (open_) ++*open_;
  }
  AcceptSlot(AcceptSlot&& other) noexcept = default;
  AcceptSlot& operator=(AcceptSlot&& other) noexcept {
    if (this != &other) {
      reset();
      open_ = std::move(other.open_);
    }
    return *this;
  }
  AcceptSlot(const AcceptSlot&) = delete;
  AcceptSlot& operator=(const AcceptSlot&) = delete;
  ~AcceptSlot() { reset(); }
  void reset() {
    if (open_) --*open_;
    open_.reset();
  }

 private:
  std::shared_ptr<size_t> open_;
};

}  // namespace metawall::net

#include <unistd.h>

#include <fmt/format.h>
#include <algorithm>

#include "metawall/core/log.h"
#include "metawall/net/framed_stream.h"

namespace metawall::net {

using core::Result;

Result<std::unique_ptr<Reconnector>> Reconnector::create(EventLoop& loop, std::string_view address,
                                                         FramedCallbacks callbacks,
                                                         ReconnectOptions options) {
  auto parsed = parseAddress(address);
  if (!parsed) return parsed.error().context("reconnect");
  std::unique_ptr<Reconnector> r(
      new Reconnector(loop, std::move(parsed).value(), std::move(callbacks), options));
  r->retry_timer_.start(std::chrono::microseconds(0));
  return r;
}

Reconnector::Reconnector(EventLoop& loop, Address address, FramedCallbacks callbacks,
                         ReconnectOptions options)
    : loop_(loop),
      address_(std::move(address)),
      address_text_(formatAddress(address_)),
      callbacks_(std::move(callbacks)),
      options_(options),
      retry_timer_(loop, [this] { attempt(); }),
      delay_(options.initial_delay),
      rng_(static_cast<uint32_t>(nowUs()) ^ static_cast<uint32_t>(getpid())) {}

Reconnector::~Reconnector() = default;

FramedConnection* Reconnector::connection() {
  return isConnected() ? connection_.get() : nullptr;
}

bool Reconnector::send(const google::protobuf::MessageLite& message) {
  FramedConnection* c = connection();
  return c != nullptr && c->send(message);
}

void Reconnector::reconnect(std::string_view reason) {
  if (!connection_ || !connection_->isOpen()) return;  // lost already: a retry is due
  if (connected_at_us_ != 0 &&
      nowUs() - connected_at_us_ >= std::chrono::microseconds(options_.max_delay).count()) {
    delay_ = options_.initial_delay;
  }
  connected_at_us_ = 0;
  // Closed but not destroyed: this may run inside one of its callbacks. The next attempt
  // replaces it.
  connection_->close(reason);
  scheduleRetry();
}

void Reconnector::attempt() {
  FramedCallbacks cbs;
  cbs.on_message = [this](std::span<const std::byte> m) {
    if (callbacks_.on_message) callbacks_.on_message(m);
  };
  cbs.on_drained = [this] {
    if (callbacks_.on_drained) callbacks_.on_drained();
  };
  cbs.on_connected = [this] {
    ++connects_;
    connected_at_us_ = nowUs();
    MW_INFO("connected to {}", address_text_);
    if (callbacks_.on_connected) callbacks_.on_connected();
  };
  cbs.on_closed = [this](const StreamClosed& closed) {
    const bool was_connected = connected_at_us_ != 0;
    if (was_connected &&
        nowUs() - connected_at_us_ >= std::chrono::microseconds(options_.max_delay).count()) {
      delay_ = options_.initial_delay;
    }
    connected_at_us_ = 0;
    // Kept alive to the end of this call: we are inside one of its callbacks.
    const std::unique_ptr<FramedConnection> dying = std::move(connection_);
    scheduleRetry();
    if (was_connected) {
      MW_WARN("lost the stream to {}: {}; reconnecting", address_text_, closed.detail);
      if (callbacks_.on_closed) callbacks_.on_closed(closed);
    } else {
      static thread_local core::RateLimitedLog log(0.5, 3.0);
      log.log(core::LogLevel::kInfo, fmt::format("{}; retrying", closed.detail));
    }
  };
  auto c = connectFramed(loop_, address_, std::move(cbs), options_.framed);
  if (!c) {
    static thread_local core::RateLimitedLog log(0.5, 3.0);
    log.log(core::LogLevel::kWarn, fmt::format("{}; retrying", c.error().message()));
    scheduleRetry();
    return;
  }
  connection_ = std::move(c).value();
}

void Reconnector::scheduleRetry() {
  std::uniform_real_distribution<double> factor(1.0 - options_.jitter, 1.0 + options_.jitter);
  const double us = std::chrono::duration<double, std::micro>(delay_).count() * factor(rng_);
  retry_timer_.start(std::chrono::microseconds(static_cast<int64_t>(std::max(0.0, us))));
  delay_ = std::min(delay_ * 2, options_.max_delay);
}

}  // namespace metawall::net

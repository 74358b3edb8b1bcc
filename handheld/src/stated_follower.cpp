#include "metawall/handheld/stated_follower.h"

#include <utility>

#include <fmt/format.h>

namespace metawall::handheld {

namespace {

// A StatedStats answer is a few hundred bytes (a handful of drop reasons); anything near this is
// not stated's, and is not buffered.
constexpr uint32_t kMaxResponseBytes = 64 * 1024;
// A restarted stated latches frames as soon as the renderers are back (they dial again within
// 250 ms); each one latched before the window reached it shows the wrong state. So the handheld
// dials again sooner (one small stream, ten attempts a second at most while stated is down).
constexpr std::chrono::milliseconds kRetryFirst{20}, kRetryMax{100};

}  // namespace

StatedFollower::StatedFollower(net::EventLoop& loop, Options options, Callbacks callbacks)
    : options_(std::move(options)),
      callbacks_(std::move(callbacks)),
      poll_timer_(loop, [this] { ask(); }) {
  if (options_.key != nullptr) {
    handshake_.emplace(*options_.key, auth::Party{v1::Hello::TOOL, options_.tool_id},
                       options_.wall_fingerprint, auth::Party{v1::Hello::STATED, 0});
  }
}

core::Result<std::unique_ptr<StatedFollower>> StatedFollower::create(net::EventLoop& loop,
                                                                     Options options,
                                                                     Callbacks callbacks) {
  if (options.interval.count() <= 0) options.interval = std::chrono::milliseconds(1);
  auto f = std::unique_ptr<StatedFollower>(
      new StatedFollower(loop, std::move(options), std::move(callbacks)));
  StatedFollower* self = f.get();
  net::FramedCallbacks cb;
  cb.on_connected = [self] { self->onConnected(); };
  cb.on_message = [self](std::span<const std::byte> d) { self->onMessage(d); };
  cb.on_closed = [self](const net::StreamClosed& closed) { self->onClosed(closed); };
  net::ReconnectOptions reconnect;
  reconnect.framed.max_message_bytes = kMaxResponseBytes;
  reconnect.initial_delay = kRetryFirst;
  reconnect.max_delay = kRetryMax;
  auto r = net::Reconnector::create(loop, self->options_.address, std::move(cb), reconnect);
  if (!r) return r.error().context(fmt::format("stated query '{}'", self->options_.address));
  f->stream_ = std::move(*r);
  return f;
}

void StatedFollower::onConnected() {
  asked_ = false;
  if (!handshake_) {
    becomeUp();
    return;
  }
  v1::QueryRequest request;
  // The transcript binds the frame a Hello names; a handheld has rendered none.
  *request.mutable_hello() = std::move(*handshake_->hello(0).mutable_hello());
  stage_ = stream_->send(request) ? Stage::kHelloSent : Stage::kDown;
}

void StatedFollower::becomeUp() {
  stage_ = Stage::kUp;
  ++counters_.streams;
  MW_INFO("following the wall through stated at {}", options_.address);
  if (callbacks_.on_up) callbacks_.on_up();
  ask();
}

void StatedFollower::ask() {
  if (!isUp()) return;
  // One request at a time: a stated that is slow to answer is not queued up behind.
  if (!asked_) {
    v1::QueryRequest request;
    request.set_stats(true);
    if (!stream_->send(request)) return;
    asked_ = true;
  }
  poll_timer_.start(options_.interval);
}

void StatedFollower::fail(std::string_view label, const std::string& why) {
  ++counters_.problems;
  problem_log_.log(core::LogLevel::kWarn,
                   fmt::format("stated at {}: {}; reconnecting", options_.address, why));
  const bool was_up = stage_ == Stage::kUp;
  stage_ = Stage::kDown;
  asked_ = false;
  poll_timer_.stop();
  stream_->reconnect(label);
  if (was_up && callbacks_.on_down) callbacks_.on_down();
}

void StatedFollower::onHandshakeMessage() {
  if (response_.has_error()) {
    fail("refused", fmt::format("refused us: {}", response_.error().substr(0, 200)));
    return;
  }
  if (stage_ == Stage::kHelloSent && response_.has_challenge()) {
    v1::QueryRequest request;
    if (auto refusal = handshake_->onChallenge(response_.challenge(), *request.mutable_proof())) {
      fail(refusal->label, refusal->message);
      return;
    }
    stage_ = stream_->send(request) ? Stage::kProofSent : Stage::kDown;
    return;
  }
  if (stage_ == Stage::kProofSent && response_.has_authenticated() && response_.authenticated()) {
    becomeUp();
    return;
  }
  fail("protocol", "a response out of turn in the handshake");
}

void StatedFollower::onMessage(std::span<const std::byte> data) {
  if (!response_.ParseFromArray(data.data(), static_cast<int>(data.size()))) {
    fail("unparseable", "a response that does not parse");
    return;
  }
  if (stage_ != Stage::kUp) {
    onHandshakeMessage();
    return;
  }
  if (!asked_) {
    fail("unexpected", "a response nobody asked for");
    return;
  }
  asked_ = false;
  if (!response_.has_stats()) {
    fail("refused", response_.has_error()
                        ? fmt::format("refused the stats: {}", response_.error().substr(0, 200))
                        : std::string("answered the stats with something else"));
    return;
  }
  ++counters_.answers;
  if (callbacks_.on_stats) callbacks_.on_stats(response_.stats());
}

void StatedFollower::onClosed(const net::StreamClosed& closed) {
  // The Reconnector logs the loss and dials again.
  MW_DEBUG("stated stream closed ({})", closed.detail);
  const bool was_up = stage_ == Stage::kUp;
  stage_ = Stage::kDown;
  asked_ = false;
  poll_timer_.stop();
  if (was_up && callbacks_.on_down) callbacks_.on_down();
}

}  // namespace metawall::handheld

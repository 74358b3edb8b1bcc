#include "follower_link.h"

#include <algorithm>
#include <utility>

#include <fmt/format.h>

namespace metawall::compositord {
namespace {

// A refused stream is dropped this long after its Refused was sent: a socket closed at once, with
// the master's input unread, would reset the connection under the Refused.
constexpr std::chrono::milliseconds kRefusedFlush{200};

}  // namespace

FollowerLink::FollowerLink(net::EventLoop& loop, std::string master_address, Identity identity,
                           CompositorMetrics& metrics, Callbacks callbacks)
    : master_address_(std::move(master_address)),
      metrics_(metrics),
      callbacks_(std::move(callbacks)),
      handshake_(*identity.key, auth::Party{v1::Hello::COMPOSITOR, identity.self_id},
                 identity.wall_fingerprint, auth::Party{v1::Hello::COMPOSITOR, 0}),
      drop_timer_(loop, [this] { drop(); }) {}

core::Result<std::unique_ptr<FollowerLink>> FollowerLink::connect(
    net::EventLoop& loop, std::string master_address, Identity identity, CompositorMetrics& metrics,
    Callbacks callbacks, net::FramedOptions framed) {
  std::unique_ptr<FollowerLink> link(
      new FollowerLink(loop, std::move(master_address), identity, metrics, std::move(callbacks)));
  FollowerLink* l = link.get();
  net::FramedCallbacks cb;
  cb.on_connected = [l] { l->onConnected(); };
  cb.on_message = [l](std::span<const std::byte> d) { l->onMessage(d); };
  cb.on_closed = [l](const net::StreamClosed& closed) { l->onClosed(closed); };
  net::ReconnectOptions options;
  options.framed = framed;
  auto r = net::Reconnector::create(loop, l->master_address_, std::move(cb), options);
  if (!r) return r.error();
  link->reconnector_ = std::move(*r);
  return link;
}

bool FollowerLink::isConnected() const {
  return stage_ == Stage::kEstablished && reconnector_ && reconnector_->isConnected();
}

bool FollowerLink::send(const v1::StreamMessage& message) {
  return isConnected() && reconnector_->send(message);
}

size_t FollowerLink::pendingBytes() {
  net::FramedConnection* stream = reconnector_ ? reconnector_->connection() : nullptr;
  return stream != nullptr ? stream->pendingBytes() : 0;
}

void FollowerLink::onConnected() {
  // Every new stream starts with Hello.
  drop_timer_.stop();
  stage_ = Stage::kChallenge;
  reconnector_->send(handshake_.hello(callbacks_.last_frame ? callbacks_.last_frame() : 0));
}

void FollowerLink::onClosed(const net::StreamClosed& closed) {
  metrics_.closed.with(std::string("master_") + std::string(net::closeReasonName(closed.reason)))
      .inc();
  drop_timer_.stop();
  if (stage_ == Stage::kFailed) {  // the master hung up first; the Reconnector dials again
    stage_ = Stage::kConnecting;
    return;
  }
  if (stage_ == Stage::kChallenge) {
    bad_input_log_.log(core::LogLevel::kWarn,
                       fmt::format("the master {} closed the stream before it proved itself: {}",
                                   master_address_, closed.detail));
  } else {
    MW_WARN("lost the master {}: {}; reconnecting", master_address_, closed.detail);
  }
  stage_ = Stage::kConnecting;
}

void FollowerLink::onMessage(std::span<const std::byte> data) {
  metrics_.bytes_received.inc(data.size() + net::kFrameHeaderBytes);
  // A refused stream's input is read and ignored until it is dropped.
  if (stage_ == Stage::kConnecting || stage_ == Stage::kFailed) return;
  if (!scratch_.ParseFromArray(data.data(), static_cast<int>(data.size()))) {
    if (stage_ == Stage::kChallenge) {
      fail("unparseable", "an unparseable message instead of the Challenge", true);
      return;
    }
    metrics_.dropped.with("master_unparseable").inc();
    bad_input_log_.log(core::LogLevel::kWarn, "master: unparseable message dropped");
    return;
  }
  if (stage_ == Stage::kChallenge) {
    if (scratch_.has_refused()) {
      fail("refused",
           fmt::format("the master {} refused us: {}", master_address_,
                       auth::loggableReason(scratch_.refused())),
           false);
      return;
    }
    if (!scratch_.has_challenge()) {
      fail("protocol",
           fmt::format("a {} before the master proved itself", auth::messageKind(scratch_)), true);
      return;
    }
    v1::StreamMessage proof;
    if (auto refusal = handshake_.onChallenge(scratch_.challenge(), *proof.mutable_proof())) {
      fail(refusal->label, refusal->message, true);
      return;
    }
    reconnector_->send(proof);
    stage_ = Stage::kEstablished;
    MW_INFO("the master at {} proved itself", master_address_);
    if (callbacks_.on_established) callbacks_.on_established();
    return;
  }
  if (scratch_.has_grant()) {
    if (callbacks_.on_grant)
      callbacks_.on_grant(scratch_.grant().frame(), scratch_.grant().deadline_us());
  } else if (scratch_.has_swap_release()) {
    const uint64_t receipt = net::wallClockUs();
    if (callbacks_.on_release) {
      callbacks_.on_release(scratch_.swap_release().frame(),
                            scratch_.swap_release().release_time_us(), receipt);
    }
  } else {
    metrics_.dropped.with("master_protocol").inc();
    bad_input_log_.log(core::LogLevel::kWarn, "master: unexpected message dropped");
  }
}

void FollowerLink::fail(std::string_view label, std::string_view message, bool answer) {
  metrics_.auth_failures.with(label).inc();
  if (label == "refused") {
    bad_input_log_.log(core::LogLevel::kWarn, std::string(message));
  } else {
    bad_input_log_.log(
        core::LogLevel::kWarn,
        fmt::format("the master {}: handshake refused ({}): {}", master_address_, label, message));
  }
  if (answer) reconnector_->send(auth::refusedMessage(message));
  stage_ = Stage::kFailed;
  drop_reason_ = label;
  drop_timer_.start(kRefusedFlush);
}

// The next stream comes after the Reconnector's backoff, which keeps doubling while handshakes
// fail.
void FollowerLink::drop() {
  if (stage_ != Stage::kFailed) return;
  stage_ = Stage::kConnecting;
  reconnector_->reconnect(drop_reason_);
}

}  // namespace metawall::compositord

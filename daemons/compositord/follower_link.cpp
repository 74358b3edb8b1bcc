#include "follower_link.h"

#include <utility>

namespace metawall::compositord {

FollowerLink::FollowerLink(std::string master_address, CompositorMetrics& metrics,
                           Callbacks callbacks)
    : master_address_(std::move(master_address)),
      metrics_(metrics),
      callbacks_(std::move(callbacks)) {}

core::Result<std::unique_ptr<FollowerLink>> FollowerLink::connect(net::EventLoop& loop,
                                                                  std::string master_address,
                                                                  CompositorMetrics& metrics,
                                                                  Callbacks callbacks) {
  std::unique_ptr<FollowerLink> link(
      new FollowerLink(std::move(master_address), metrics, std::move(callbacks)));
  FollowerLink* self = link.get();
  net::FramedCallbacks cb;
  cb.on_connected = [self] {
    if (self->callbacks_.on_connected) self->callbacks_.on_connected();
  };
  cb.on_message = [self](std::span<const std::byte> d) { self->onMessage(d); };
  cb.on_closed = [self](const net::StreamClosed& closed) {
    MW_WARN("lost the master {}: {}; reconnecting", self->master_address_, closed.detail);
    self->metrics_.closed
        .with(std::string("master_") + std::string(net::closeReasonName(closed.reason)))
        .inc();
  };
  auto r = net::Reconnector::create(loop, self->master_address_, std::move(cb));
  if (!r) return r.error();
  link->reconnector_ = std::move(*r);
  return link;
}

size_t FollowerLink::pendingBytes() {
  net::FramedConnection* stream = reconnector_->connection();
  return stream != nullptr ? stream->pendingBytes() : 0;
}

void FollowerLink::onMessage(std::span<const std::byte> data) {
  metrics_.bytes_in.inc(data.size() + net::kFrameHeaderBytes);
  if (!scratch_.ParseFromArray(data.data(), static_cast<int>(data.size()))) {
    metrics_.dropped.with("master_unparseable").inc();
    bad_input_log_.log(core::LogLevel::kWarn, "master: unparseable message dropped");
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

}  // namespace metawall::compositord

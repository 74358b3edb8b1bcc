// FollowerLink: a follower compositor's stream to the master (docs/ARCHITECTURE.md data flow
// steps 2 and 8). It keeps one framed stream up with net::Reconnector (backoff after every loss),
// reads the master's Grants and SwapReleases off it, and carries this compositor's Hello and
// SwapReadys the other way. What to say on a new stream and what to do with a grant are the
// daemon's (its Hello) and FollowerPacing's (follower_pacing.h).
//
// Bad input from the master (an unparseable or unexpected message) is dropped, counted in
// fragments_dropped_total ("master_unparseable", "master_protocol") and logged rate-limited; a
// lost stream is counted in streams_closed_total as "master_" + its close label.
//
// Threads: the loop's thread; the callbacks run there.
#pragma once

#include <cstdint>
#include <functional>
#include <memory>
#include <span>
#include <string>

#include "compositor_metrics.h"
#include "metawall/core/log.h"
#include "metawall/core/result.h"
#include "metawall/net/event_loop.h"
#include "metawall/net/framed_stream.h"
#include "metawall/v1/stream.pb.h"

namespace metawall::compositord {

class FollowerLink {
 public:
  struct Callbacks {
    // A (new) stream to the master is up: say Hello, then resend what the master may lack.
    std::function<void()> on_connected;
    // The master granted `frame` with compositing deadline `deadline_us` (its wall clock).
    std::function<void(uint64_t frame, uint64_t deadline_us)> on_grant;
    // The master released `frame` at its `release_time_us`; `receipt_us` is this compositor's
    // wall clock when the release was read.
    std::function<void(uint64_t frame, uint64_t release_time_us, uint64_t receipt_us)> on_release;
  };

  // Starts connecting to `master_address` (the first attempt is made from the loop). Fails only
  // when the address does not parse. `loop` and `metrics` must outlive the link.
  static core::Result<std::unique_ptr<FollowerLink>> connect(net::EventLoop& loop,
                                                             std::string master_address,
                                                             CompositorMetrics& metrics,
                                                             Callbacks callbacks);
  FollowerLink(const FollowerLink&) = delete;
  FollowerLink& operator=(const FollowerLink&) = delete;

  bool isConnected() const { return reconnector_ && reconnector_->isConnected(); }
  // Sends on the established stream; false (nothing queued) while there is none.
  bool send(const v1::StreamMessage& message) { return reconnector_->send(message); }
  // Bytes queued for the master, not yet written (0 without a stream).
  size_t pendingBytes();
  const std::string& masterAddress() const { return master_address_; }

 private:
  FollowerLink(std::string master_address, CompositorMetrics& metrics, Callbacks callbacks);
  void onMessage(std::span<const std::byte> data);

  std::string master_address_;
  CompositorMetrics& metrics_;
  Callbacks callbacks_;
  v1::StreamMessage scratch_;  // parsed input, reused
  core::RateLimitedLog bad_input_log_{5.0, 20.0};
  std::unique_ptr<net::Reconnector> reconnector_;
};

}  // namespace metawall::compositord

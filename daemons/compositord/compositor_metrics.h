// CompositorMetrics: the counters and histograms of metawall-compositord's "/metrics", registered
// in one place so that every part of the daemon (peer table, follower link, frame ring) counts
// into the same ones and the page lists them in one order. The gauges read from a part's state
// (connected renderers and compositors, the newest frame presented) and the master's governor
// metrics are registered by the daemon after these.
//
// Threads: the loop's thread, like the registry.
#pragma once

#include <string_view>

#include "metawall/net/metrics.h"

namespace metawall::compositord {

struct CompositorMetrics {
  // Registers every metric below in `registry`, which must outlive this object.
  explicit CompositorMetrics(net::MetricsRegistry& registry);

  // The frame ring.
  net::Counter& composited;
  net::Counter& degraded;
  net::Counter& presented;
  net::Counter& skipped;
  net::Counter& unpresented;
  // Streams (the peer table's and the link to the master).
  net::Counter& bytes_in;
  net::Counter& fragments;
  net::Counter& sink_errors;
  net::CounterFamily& dropped;  // fragments and master messages dropped, by reason
  net::CounterFamily& closed;   // streams closed, by reason (slow_reader: over the output budget)
  // Incoming connections not taken: by the listener (net::acceptFailureName: connection_cap,
  // no_descriptors, accept_error) or by the peer table (unproven_cap).
  net::CounterFamily& refused;
  // Stream handshakes refused (docs/SECURITY.md), by auth::Refusal::label, on either side:
  // the streams this compositor accepts and its link to the master.
  net::CounterFamily& auth_failures;
  net::Histogram& composite_us;
  net::Histogram& skew_us;
  net::Histogram& present_us;
};

}  // namespace metawall::compositord

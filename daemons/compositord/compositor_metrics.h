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
  net::Counter& bytes_received;
  net::Counter& fragments;
  net::Counter& sink_errors;
  // Fragments and master messages dropped, by reason (metawall_compositor_input_dropped_total).
  net::CounterFamily& dropped;
  // Streams closed, by reason (slow_reader: over the output budget; master_*: the link to the
  // master), under the name every daemon uses (net::shared_metrics::streamsClosed).
  net::CounterFamily& closed;
  // Incoming connections not taken: by the listener (net::acceptFailureName: connection_cap,
  // no_descriptors, accept_error) or by the peer table (unproven_cap); shared name too.
  net::CounterFamily& refused;
  // Stream handshakes refused (docs/SECURITY.md), by auth::Refusal::label, on either side:
  // the streams this compositor accepts and its link to the master.
  net::CounterFamily& auth_failures;
  // Durations in seconds (Prometheus' base unit): observe(us / 1e6).
  net::Histogram& composite_seconds;
  net::Histogram& skew_seconds;
  net::Histogram& present_seconds;
};

}  // namespace metawall::compositord

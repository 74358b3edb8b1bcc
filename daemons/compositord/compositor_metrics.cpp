#include "compositor_metrics.h"

#include <vector>

namespace metawall::compositord {
namespace {

// Swap skew on one host is tens of microseconds; across hosts, NTP's milliseconds.
std::vector<double> skewBucketsUs() {
  return {5, 10, 25, 50, 100, 250, 500, 1000, 2500, 5000, 10000, 25000, 50000, 100000};
}

}  // namespace

CompositorMetrics::CompositorMetrics(net::MetricsRegistry& registry)
    : composited(registry.counter("metawall_compositor_frames_composited_total",
                                  "Frames composited into this compositor's tiles")),
      degraded(registry.counter("metawall_compositor_frames_degraded_total",
                                "Frames composited with some renderer's fragment missing")),
      presented(registry.counter("metawall_compositor_frames_presented_total",
                                 "Frames handed to the sinks after their swap release")),
      skipped(registry.counter("metawall_compositor_frames_skipped_total",
                               "Frames never granted to this compositor (it was away), skipped")),
      unpresented(registry.counter("metawall_compositor_frames_unpresented_total",
                                   "Composited frames released without this compositor")),
      bytes_in(registry.counter("metawall_compositor_bytes_in_total",
                                "Stream bytes received, length prefixes included")),
      fragments(registry.counter("metawall_compositor_fragments_total",
                                 "Fragments accepted into a frame")),
      sink_errors(registry.counter("metawall_compositor_sink_errors_total",
                                   "Failed present() calls of a sink")),
      dropped(registry.counterFamily("metawall_compositor_fragments_dropped_total",
                                     "Fragments dropped, by reason", "reason")),
      closed(registry.counterFamily("metawall_compositor_streams_closed_total",
                                    "Streams closed, by reason", "reason")),
      refused(registry.counterFamily(
          "metawall_compositor_connections_refused_total",
          "Incoming connections closed at their accept (a cap) or not accepted (out of "
          "descriptors), by reason",
          "reason")),
      // Not compositor-specific: every daemon that speaks the handshake counts under this name.
      auth_failures(registry.counterFamily(
          "metawall_auth_failures_total",
          "Stream handshakes refused (bad key, replay, wrong wall or version), by reason",
          "reason")),
      composite_us(registry.histogram("metawall_compositor_composite_us",
                                      "Time to composite one frame's tiles, microseconds",
                                      net::Histogram::latencyBucketsUs())),
      skew_us(registry.histogram(
          "metawall_compositor_swap_skew_us",
          "SwapRelease receipt time minus the master's release time, microseconds",
          skewBucketsUs())),
      present_us(registry.histogram("metawall_compositor_present_us",
                                    "Time the sinks took for one frame, microseconds",
                                    net::Histogram::latencyBucketsUs())) {}

}  // namespace metawall::compositord

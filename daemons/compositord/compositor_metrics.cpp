#include "compositor_metrics.h"

#include <vector>

namespace metawall::compositord {
namespace {

// Swap skew on one host is tens of microseconds; across hosts, NTP's milliseconds. In seconds.
std::vector<double> skewBucketsSeconds() {
  return {0.000005, 0.00001, 0.000025, 0.00005, 0.0001, 0.00025, 0.0005,
          0.001,    0.0025,  0.005,    0.01,    0.025,  0.05,    0.1};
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
      bytes_received(registry.counter("metawall_compositor_bytes_received_total",
                                      "Stream bytes received, length prefixes included")),
      fragments(registry.counter("metawall_compositor_fragments_accepted_total",
                                 "Fragments accepted into a frame")),
      sink_errors(registry.counter("metawall_compositor_sink_errors_total",
                                   "Failed present() calls of a sink")),
      // "input", as the renderer's: what came in (fragments, the master's messages) and was not
      // used.
      dropped(registry.counterFamily("metawall_compositor_input_dropped_total",
                                     "Fragments and master messages received and dropped, by "
                                     "reason",
                                     "reason")),
      // Not compositor-specific: the names every daemon with such streams counts under.
      closed(net::shared_metrics::streamsClosed(registry)),
      refused(net::shared_metrics::connectionsRefused(registry)),
      auth_failures(net::shared_metrics::authFailures(registry)),
      composite_seconds(registry.histogram("metawall_compositor_composite_seconds",
                                           "Time to composite one frame's tiles, seconds",
                                           net::Histogram::latencyBucketsSeconds())),
      skew_seconds(
          registry.histogram("metawall_compositor_swap_skew_seconds",
                             "SwapRelease receipt time minus the master's release time, seconds",
                             skewBucketsSeconds())),
      present_seconds(registry.histogram("metawall_compositor_present_seconds",
                                         "Time the sinks took for one frame, seconds",
                                         net::Histogram::latencyBucketsSeconds())) {}

}  // namespace metawall::compositord

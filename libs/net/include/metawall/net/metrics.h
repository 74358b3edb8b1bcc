// Counters, gauges and histograms of a daemon, rendered in the Prometheus text exposition format
// (version 0.0.4) and served on GET /metrics (docs/ARCHITECTURE.md: bad input is dropped and
// *counted*).
//
// Threads: a registry and its metrics belong to the loop thread; increments are plain,
// unsynchronized adds, cheap enough for the per-packet path. A thread that must count keeps its
// own numbers and hands them to the loop (EventLoop::post).
#pragma once

#include <chrono>
#include <cstddef>
#include <cstdint>
#include <functional>
#include <map>
#include <memory>
#include <string>
#include <string_view>
#include <utility>
#include <vector>

#include "metawall/core/result.h"
#include "metawall/net/accept_limits.h"
#include "metawall/net/event_loop.h"

namespace metawall::net {

class Acceptor;

class Counter {
 public:
  void inc(uint64_t n = 1) { value_ += n; }
  uint64_t value() const { return value_; }

 private:
  uint64_t value_ = 0;
};

class Gauge {
 public:
  void set(double v) { value_ = v; }
  void add(double v) { value_ += v; }
  double value() const { return value_; }

 private:
  double value_ = 0;
};

// Counters of one name told apart by one label, e.g. packets_dropped_total{reason="bad_mac"}.
class CounterFamily {
 public:
  explicit CounterFamily(std::string label) : label_(std::move(label)) {}
  // The counter for `value`, created at 0 on first use. The reference stays valid for the
  // registry's lifetime: hot paths look it up once and keep it.
  Counter& with(std::string_view value);
  const std::string& label() const { return label_; }
  // Label values in sorted order, as rendered.
  const std::map<std::string, Counter, std::less<>>& counters() const { return counters_; }

 private:
  std::string label_;
  std::map<std::string, Counter, std::less<>> counters_;
};

// Observations counted into fixed buckets. Bucket i counts values <= upper_bounds[i] (and above
// the previous bound); values above the last bound count only toward +Inf.
class Histogram {
 public:
  // Precondition: `upper_bounds` is strictly increasing and finite.
  explicit Histogram(std::vector<double> upper_bounds);
  void observe(double value);

  const std::vector<double>& upperBounds() const { return bounds_; }
  // Per-bucket (not cumulative) counts; one more entry than upperBounds(), for +Inf.
  const std::vector<uint64_t>& bucketCounts() const { return counts_; }
  uint64_t count() const { return count_; }
  double sum() const { return sum_; }

  // 50 µs .. 1 s in seconds, roughly 1-2.5-5 per decade: frame, render, composite and latency
  // times. Durations are observed in seconds (Prometheus' base unit), e.g. observe(us / 1e6).
  static std::vector<double> latencyBucketsSeconds();

 private:
  std::vector<double> bounds_;
  std::vector<uint64_t> counts_;
  uint64_t count_ = 0;
  double sum_ = 0;
};

// Owns metrics by name; renders them in registration order. Names must match
// [a-zA-Z_:][a-zA-Z0-9_:]* and label names [a-zA-Z_][a-zA-Z0-9_]*; a bad name, or one name
// registered as two kinds, is a programming error (assert). Registering a name again as the
// same kind returns the existing metric, so two modules may share a counter. Returned
// references live as long as the registry.
class MetricsRegistry {
 public:
  MetricsRegistry();
  ~MetricsRegistry();
  MetricsRegistry(const MetricsRegistry&) = delete;
  MetricsRegistry& operator=(const MetricsRegistry&) = delete;

  Counter& counter(std::string_view name, std::string_view help);
  CounterFamily& counterFamily(std::string_view name, std::string_view help,
                               std::string_view label);
  Gauge& gauge(std::string_view name, std::string_view help);
  // A gauge read when rendered (e.g. a connection's pendingBytes()); `read` runs on the loop
  // thread during render() and must stay callable for the registry's lifetime.
  void gaugeFunction(std::string_view name, std::string_view help, std::function<double()> read);
  // A counter read when rendered, for a count some part keeps on its own (e.g. a listener's
  // accepted connections): TYPE counter, so that rate() over it is right; `read` must never
  // decrease, and must stay callable for the registry's lifetime.
  void counterFunction(std::string_view name, std::string_view help, std::function<double()> read);
  Histogram& histogram(std::string_view name, std::string_view help,
                       std::vector<double> upper_bounds);
  // An info metric: one gauge sample, always 1, that carries `labels` (name, value) in order,
  // e.g. metawall_build_info{version="0.9.0",program="metawall-stated"} 1. Registering it again
  // replaces the labels.
  using Labels = std::vector<std::pair<std::string, std::string>>;
  void info(std::string_view name, std::string_view help, Labels labels);

  // The text exposition format: per metric "# HELP", "# TYPE", then its samples; histograms as
  // cumulative name_bucket{le="..."} lines ending with le="+Inf", then name_sum and name_count.
  std::string render() const;

 private:
  struct Entry;
  // The entry called `name` if it exists (aborting when it is of another kind), else nullptr.
  Entry* find(std::string_view name, int kind);
  Entry& add(std::string_view name, std::string_view help);
  std::vector<std::unique_ptr<Entry>> entries_;
};

// Metrics that more than one daemon exports. Each has one name (no metawall_<daemon>_ prefix) and
// one HELP text everywhere, so that a dashboard sums or compares them across the wall with one
// query and tells the daemons apart by Prometheus' job and instance labels. Registering them
// through these functions, rather than by name in each daemon, keeps the spelling from drifting.
// Label values that mean the same in every daemon are spelled the same too: a stream's own end
// is net::closeReasonName (peer_closed, timeout, slow_reader, ...), prefixed with the peer's
// role for an outgoing link ("master_timeout", "stated_peer_closed"); a connection refused for a
// cap is "connection_cap" whichever cap it was.
namespace shared_metrics {
// metawall_streams_closed_total{reason}: streams between daemons that ended, by reason.
CounterFamily& streamsClosed(MetricsRegistry& registry);
// metawall_connections_refused_total{reason}: incoming connections closed at their accept,
// by reason (net::acceptFailureName, or the daemon's own cap).
CounterFamily& connectionsRefused(MetricsRegistry& registry);
// metawall_connections_accepted_total: incoming stream connections accepted; `read` returns the
// daemon's listeners' FramedListener::accepted() (summed).
void connectionsAccepted(MetricsRegistry& registry, std::function<double()> read);
// metawall_connections_open: accepted stream connections whose sockets are open now.
void connectionsOpen(MetricsRegistry& registry, std::function<double()> read);
// metawall_auth_failures_total{reason}: stream handshakes refused or failed (docs/SECURITY.md),
// by auth::Refusal::label, on either side of a stream.
CounterFamily& authFailures(MetricsRegistry& registry);
}  // namespace shared_metrics

// What a client can make the metrics endpoint hold (MetricsServer::start). A scrape is one short
// request; anything else is closed early, so a client cannot pin descriptors or memory.
struct MetricsServerOptions {
  MetricsServerOptions() { listener.max_connections = 16; }
  // Connections open at once, and the back-off when accept fails for lack of descriptors
  // (accept_limits.h). A wall's scrapers are a Prometheus or two and a person with curl.
  ListenerOptions listener;
  // From the accept to the end of the request's headers, and again for the answer to leave: a
  // client that sends or reads slower than this is dropped (a trickle does not keep it alive).
  std::chrono::milliseconds request_timeout{5000};
  // The request line and headers; a longer request is answered 431 and closed. A request that
  // announces a body (GET and HEAD carry none) is answered 413 and closed.
  size_t max_request_bytes = 8192;
};

// Serves the registry over HTTP/1.1: GET (or HEAD) /metrics answers 200 with
// "Content-Type: text/plain; version=0.0.4" and registry.render(); any other path 404; other
// methods on /metrics 405; a malformed request 400. One request per connection: every answer
// says "Connection: close" (Prometheus and curl take that). The page ends with the server's own
// counters, metawall_metrics_http_requests_total (requests read, whatever their path or answer)
// and metawall_metrics_http_rejected_total{reason=...}: connections and requests it refused
// (the AcceptFailure labels "connection_cap", "no_descriptors", "accept_error"; "timeout",
// "header_too_large", "body", "bad_request"). The registry must outlive the server. Loop thread
// only.
class MetricsServer {
 public:
  // Binds "HOST:PORT" (port 0 lets the kernel pick).
  static core::Result<std::unique_ptr<MetricsServer>> start(EventLoop& loop,
                                                            const MetricsRegistry& registry,
                                                            std::string_view host_port,
                                                            MetricsServerOptions options = {});
  ~MetricsServer();
  MetricsServer(const MetricsServer&) = delete;
  MetricsServer& operator=(const MetricsServer&) = delete;

  uint16_t localPort() const { return port_; }
  uint64_t requests() const { return requests_; }
  // Connections or requests refused under `reason` (the labels above) so far.
  uint64_t rejected(std::string_view reason) const;
  size_t openConnections() const { return connections_.size(); }

 private:
  struct Connection;
  MetricsServer(EventLoop& loop, const MetricsRegistry& registry, MetricsServerOptions options);
  void onAccept(int fd, AcceptSlot slot);
  void onInput(Connection& c);
  // Queues the answer and closes the connection once it has been written.
  void answer(Connection& c, int status, std::string_view reason, std::string_view extra_headers,
              std::string_view body, bool head);
  void reject(Connection& c, std::string_view label, int status, std::string_view reason);
  void drop(uint64_t id);
  std::string render() const;

  EventLoop& loop_;
  const MetricsRegistry& registry_;
  MetricsServerOptions options_;
  std::unique_ptr<Acceptor> acceptor_;
  std::map<uint64_t, std::unique_ptr<Connection>> connections_;
  uint64_t next_id_ = 1;
  std::map<std::string, uint64_t, std::less<>> rejected_;
  uint16_t port_ = 0;
  uint64_t requests_ = 0;
};

}  // namespace metawall::net

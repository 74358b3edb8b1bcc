// Counters, gauges and histograms of a daemon, rendered in the Prometheus text exposition format
// (version 0.0.4) and served on GET /metrics (docs/ARCHITECTURE.md: bad input is dropped and
// *counted*).
//
// Threads: a registry and its metrics belong to the loop thread; increments are plain,
// unsynchronized adds, cheap enough for the per-packet path. A thread that must count keeps its
// own numbers and hands them to the loop (EventLoop::post).
#pragma once

#include <cstdint>
#include <functional>
#include <map>
#include <memory>
#include <string>
#include <string_view>
#include <vector>

#include "metawall/core/result.h"
#include "metawall/net/event_loop.h"

struct evhttp;

namespace metawall::net {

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

  // 50 µs .. 1 s, roughly 1-2.5-5 per decade: frame, render, composite and latency times in µs.
  static std::vector<double> latencyBucketsUs();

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
  Histogram& histogram(std::string_view name, std::string_view help,
                       std::vector<double> upper_bounds);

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

// Serves the registry over HTTP with evhttp: GET (or HEAD) /metrics answers 200 with
// "Content-Type: text/plain; version=0.0.4" and registry.render(); any other path 404; other
// methods on /metrics 405. The registry must outlive the server. Loop thread only.
class MetricsServer {
 public:
  // Binds "HOST:PORT" (port 0 lets the kernel pick).
  static core::Result<std::unique_ptr<MetricsServer>> start(EventLoop& loop,
                                                            const MetricsRegistry& registry,
                                                            std::string_view host_port);
  ~MetricsServer();
  MetricsServer(const MetricsServer&) = delete;
  MetricsServer& operator=(const MetricsServer&) = delete;

  uint16_t localPort() const { return port_; }
  uint64_t requests() const { return requests_; }

 private:
  explicit MetricsServer(const MetricsRegistry& registry) : registry_(registry) {}
  static void onRequest(struct evhttp_request* request, void* self);

  const MetricsRegistry& registry_;
  evhttp* http_ = nullptr;
  uint16_t port_ = 0;
  uint64_t requests_ = 0;
};

}  // namespace metawall::net

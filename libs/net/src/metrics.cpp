#include "metawall/net/metrics.h"

#include <fmt/format.h>
#include <algorithm>
#include <cassert>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <variant>

#include "metawall/core/log.h"

namespace metawall::net {

namespace {

bool validName(std::string_view name, bool allow_colon) {
  if (name.empty()) return false;
  for (size_t i = 0; i < name.size(); ++i) {
    const char c = name[i];
    const bool alpha =
        (c >= 'a' && c <= 'z') || (c >= 'A' && c <= 'Z') || c == '_' || (allow_colon && c == ':');
    const bool digit = c >= '0' && c <= '9';
    if (!alpha && !(digit && i > 0)) return false;
  }
  return true;
}

// Numbers as Prometheus parses them: integers without a fraction, "+Inf", "NaN".
std::string formatNumber(double v) {
  if (std::isnan(v)) return "NaN";
  if (std::isinf(v)) return v > 0 ? "+Inf" : "-Inf";
  if (v == std::floor(v) && std::fabs(v) < 1e15) return fmt::format("{}", static_cast<int64_t>(v));
  return fmt::format("{}", v);
}

std::string escapeHelp(std::string_view text) {
  std::string out;
  for (const char c : text) {
    if (c == '\\') {
      out += "\\\\";
    } else if (c == '\n') {
      out += "\\n";
    } else {
      out += c;
    }
  }
  return out;
}

std::string escapeLabelValue(std::string_view text) {
  std::string out;
  for (const char c : text) {
    if (c == '\\') {
      out += "\\\\";
    } else if (c == '"') {
      out += "\\\"";
    } else if (c == '\n') {
      out += "\\n";
    } else {
      out += c;
    }
  }
  return out;
}

}  // namespace

Counter& CounterFamily::with(std::string_view value) {
  auto it = counters_.find(value);
  if (it == counters_.end()) it = counters_.emplace(std::string(value), Counter{}).first;
  return it->second;
}

Histogram::Histogram(std::vector<double> upper_bounds)
    : bounds_(std::move(upper_bounds)), counts_(bounds_.size() + 1, 0) {
  assert(std::adjacent_find(bounds_.begin(), bounds_.end(), std::greater_equal<>()) ==
         bounds_.end());
}

void Histogram::observe(double value) {
  // le is inclusive: the first bound >= value.
  const auto it = std::lower_bound(bounds_.begin(), bounds_.end(), value);
  ++counts_[static_cast<size_t>(it - bounds_.begin())];
  ++count_;
  sum_ += value;
}

std::vector<double> Histogram::latencyBucketsSeconds() {
  return {0.00005, 0.0001, 0.00025, 0.0005, 0.001, 0.0025, 0.005,
          0.01,    0.025,  0.05,    0.1,    0.25,  0.5,    1};
}

struct MetricsRegistry::Entry {
  std::string name;
  std::string help;
  std::variant<Counter, CounterFamily, Gauge, std::function<double()>, Histogram, Labels,
               std::function<double()>>
      metric;
};

namespace {
enum Kind {
  kCounter = 0,
  kFamily = 1,
  kGauge = 2,
  kGaugeFunction = 3,
  kHistogram = 4,
  kInfo = 5,
  kCounterFunction = 6
};
const char* typeName(size_t kind) {
  switch (kind) {
    case kCounter:
    case kFamily:
    case kCounterFunction:
      return "counter";
    case kGauge:
    case kGaugeFunction:
    case kInfo:
      return "gauge";
    default:
      return "histogram";
  }
}
}  // namespace

MetricsRegistry::MetricsRegistry() = default;
MetricsRegistry::~MetricsRegistry() = default;

MetricsRegistry::Entry* MetricsRegistry::find(std::string_view name, int kind) {
  if (!validName(name, true)) {
    MW_ERROR("metrics: '{}' is not a valid metric name", name);
    std::abort();
  }
  for (auto& e : entries_) {
    if (e->name != name) continue;
    if (static_cast<int>(e->metric.index()) != kind) {
      MW_ERROR("metrics: '{}' is registered as a {} already", name, typeName(e->metric.index()));
      std::abort();
    }
    return e.get();
  }
  return nullptr;
}

MetricsRegistry::Entry& MetricsRegistry::add(std::string_view name, std::string_view help) {
  auto e = std::make_unique<Entry>();
  e->name = std::string(name);
  e->help = std::string(help);
  entries_.push_back(std::move(e));
  return *entries_.back();
}

Counter& MetricsRegistry::counter(std::string_view name, std::string_view help) {
  Entry* e = find(name, kCounter);
  if (e == nullptr) e = &add(name, help);  // a new Entry holds a Counter
  return std::get<kCounter>(e->metric);
}

CounterFamily& MetricsRegistry::counterFamily(std::string_view name, std::string_view help,
                                              std::string_view label) {
  if (!validName(label, false) || label == "le") {
    MW_ERROR("metrics: '{}' is not a valid label name", label);
    std::abort();
  }
  Entry* e = find(name, kFamily);
  if (e == nullptr) {
    e = &add(name, help);
    e->metric.emplace<kFamily>(std::string(label));
  }
  return std::get<kFamily>(e->metric);
}

Gauge& MetricsRegistry::gauge(std::string_view name, std::string_view help) {
  Entry* e = find(name, kGauge);
  if (e == nullptr) {
    e = &add(name, help);
    e->metric.emplace<kGauge>();
  }
  return std::get<kGauge>(e->metric);
}

void MetricsRegistry::gaugeFunction(std::string_view name, std::string_view help,
                                    std::function<double()> read) {
  Entry* e = find(name, kGaugeFunction);
  if (e == nullptr) e = &add(name, help);
  e->metric.emplace<kGaugeFunction>(std::move(read));
}

void MetricsRegistry::counterFunction(std::string_view name, std::string_view help,
                                      std::function<double()> read) {
  Entry* e = find(name, kCounterFunction);
  if (e == nullptr) e = &add(name, help);
  e->metric.emplace<kCounterFunction>(std::move(read));
}

Histogram& MetricsRegistry::histogram(std::string_view name, std::string_view help,
                                      std::vector<double> upper_bounds) {
  Entry* e = find(name, kHistogram);
  if (e == nullptr) {
    e = &add(name, help);
    e->metric.emplace<kHistogram>(std::move(upper_bounds));
  }
  return std::get<kHistogram>(e->metric);
}

void MetricsRegistry::info(std::string_view name, std::string_view help, Labels labels) {
  for ([[maybe_unused]] const auto& [label, value] : labels) assert(validName(label, false));
  Entry* e = find(name, kInfo);
  if (e == nullptr) e = &add(name, help);
  e->metric.emplace<kInfo>(std::move(labels));
}

std::string MetricsRegistry::render() const {
  std::string out;
  for (const auto& e : entries_) {
    fmt::format_to(std::back_inserter(out), "# HELP {} {}\n# TYPE {} {}\n", e->name,
                   escapeHelp(e->help), e->name, typeName(e->metric.index()));
    switch (e->metric.index()) {
      case kCounter:
        fmt::format_to(std::back_inserter(out), "{} {}\n", e->name,
                       std::get<kCounter>(e->metric).value());
        break;
      case kFamily: {
        const auto& family = std::get<kFamily>(e->metric);
        for (const auto& [value, c] : family.counters()) {
          fmt::format_to(std::back_inserter(out), "{}{{{}=\"{}\"}} {}\n", e->name, family.label(),
                         escapeLabelValue(value), c.value());
        }
        break;
      }
      case kGauge:
        fmt::format_to(std::back_inserter(out), "{} {}\n", e->name,
                       formatNumber(std::get<kGauge>(e->metric).value()));
        break;
      case kGaugeFunction:
        fmt::format_to(std::back_inserter(out), "{} {}\n", e->name,
                       formatNumber(std::get<kGaugeFunction>(e->metric)()));
        break;
      case kCounterFunction:
        fmt::format_to(std::back_inserter(out), "{} {}\n", e->name,
                       formatNumber(std::get<kCounterFunction>(e->metric)()));
        break;
      case kInfo: {
        std::string labels;
        for (const auto& [label, value] : std::get<kInfo>(e->metric)) {
          if (!labels.empty()) labels += ',';
          fmt::format_to(std::back_inserter(labels), "{}=\"{}\"", label, escapeLabelValue(value));
        }
        fmt::format_to(std::back_inserter(out), "{}{{{}}} 1\n", e->name, labels);
        break;
      }
      case kHistogram: {
        const auto& h = std::get<kHistogram>(e->metric);
        uint64_t cumulative = 0;
        for (size_t i = 0; i < h.upperBounds().size(); ++i) {
          cumulative += h.bucketCounts()[i];
          fmt::format_to(std::back_inserter(out), "{}_bucket{{le=\"{}\"}} {}\n", e->name,
                         formatNumber(h.upperBounds()[i]), cumulative);
        }
        fmt::format_to(std::back_inserter(out),
                       "{}_bucket{{le=\"+Inf\"}} {}\n{}_sum {}\n{}_count {}\n", e->name, h.count(),
                       e->name, formatNumber(h.sum()), e->name, h.count());
        break;
      }
    }
  }
  return out;
}

namespace shared_metrics {

CounterFamily& streamsClosed(MetricsRegistry& registry) {
  return registry.counterFamily("metawall_streams_closed_total",
                                "Streams between daemons that ended, by reason (the stream's own "
                                "end, or the daemon's limit that closed it)",
                                "reason");
}

CounterFamily& connectionsRefused(MetricsRegistry& registry) {
  return registry.counterFamily(
      "metawall_connections_refused_total",
      "Incoming stream connections closed at their accept (a cap) or not accepted (out of "
      "descriptors), by reason",
      "reason");
}

void connectionsAccepted(MetricsRegistry& registry, std::function<double()> read) {
  registry.counterFunction("metawall_connections_accepted_total",
                           "Incoming stream connections accepted", std::move(read));
}

void connectionsOpen(MetricsRegistry& registry, std::function<double()> read) {
  registry.gaugeFunction("metawall_connections_open",
                         "Accepted stream connections whose sockets are open", std::move(read));
}

CounterFamily& authFailures(MetricsRegistry& registry) {
  return registry.counterFamily(
      "metawall_auth_failures_total",
      "Stream handshakes refused or failed (bad key, replay, wrong wall or version; bad_server: "
      "the other side could not prove the wall's stream key; refused: it refused us), by reason",
      "reason");
}

}  // namespace shared_metrics

}  // namespace metawall::net

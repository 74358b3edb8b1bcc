// deploy/grafana/metawall.json and the daemons' /metrics against a running wall.
//
// The dashboard: every metric a panel's query names must be one that some daemon of the stack
// exports, as the kind the query takes (rate() of a counter, histogram_quantile() of a
// histogram's buckets), or the panel shows "No data" or nonsense on a real wall and nobody
// notices until the night it is needed; and durations are shown in seconds.
//
// The pages: the conventions Prometheus and Grafana users expect
// (https://prometheus.io/docs/practices/naming/): counters end in _total; durations are
// histograms or gauges in seconds, named _seconds, with values and bucket bounds in seconds;
// no name carries another unit (_us, _ms); HELP says the unit; what more than one daemon
// exports (streams, connections, handshakes, the /metrics endpoint itself, the build) has one
// name, type and HELP in every daemon, told apart by Prometheus' job and instance labels,
// while everything else carries its daemon's metawall_<daemon>_ prefix.
//
// The stack runs on loopback (metawall-launch on the paper's wall at a reduced tile size); after
// a few frames the tests scrape each compositor's, renderer's and stated's /metrics, at the ports
// of the launcher's wall copy.
#include <gtest/gtest.h>

#include <chrono>
#include <filesystem>
#include <fstream>
#include <map>
#include <regex>
#include <set>
#include <sstream>
#include <string>
#include <vector>

#include <fmt/format.h>
#include <nlohmann/json.hpp>

#include "compositord_harness.h"
#include "metawall/core/host_port.h"
#include "metawall/wall/wall_file.h"
#include "stack_support.h"

namespace metawall::testing {
namespace {

using namespace std::chrono_literals;
using nlohmann::json;

// Metrics every daemon exports under one name (net::shared_metrics, the metrics server, the
// daemon shell), and those only the daemons that accept streams (compositors and stated) do.
const std::set<std::string> kEveryDaemon = {
    "metawall_build_info",
    "metawall_metrics_http_requests_total",
    "metawall_metrics_http_rejected_total",
    "metawall_auth_failures_total",
    "metawall_streams_closed_total",
};
const std::set<std::string> kListeningDaemons = {
    "metawall_connections_refused_total",
    "metawall_connections_accepted_total",
    "metawall_connections_open",
};

json loadDashboard() {
  std::ifstream in(std::string(METAWALL_SOURCE_DIR) + "/deploy/grafana/metawall.json");
  if (!in) return json();
  return json::parse(in, nullptr, /*allow_exceptions=*/false);
}

// Every "expr" string anywhere under `node` (panels, rows' nested panels, variables).
void collectExpressions(const json& node, std::vector<std::string>& out) {
  if (node.is_object()) {
    for (const auto& [key, value] : node.items()) {
      if (key == "expr" && value.is_string()) {
        out.push_back(value.get<std::string>());
      } else {
        collectExpressions(value, out);
      }
    }
  } else if (node.is_array()) {
    for (const auto& v : node) collectExpressions(v, out);
  }
}

// Every panel with queries, rows' nested panels included.
void collectPanels(const json& node, std::vector<const json*>& out) {
  if (node.is_object()) {
    if (node.contains("targets")) out.push_back(&node);
    for (const auto& [key, value] : node.items()) collectPanels(value, out);
  } else if (node.is_array()) {
    for (const auto& v : node) collectPanels(v, out);
  }
}

std::vector<std::string> metricNamesIn(const std::string& expr) {
  static const std::regex name("metawall_[a-z0-9_]+");
  std::vector<std::string> out;
  for (auto it = std::sregex_iterator(expr.begin(), expr.end(), name); it != std::sregex_iterator();
       ++it) {
    out.push_back(it->str());
  }
  return out;
}

// A histogram's series (_bucket, _sum, _count) name its metric.
std::string baseName(std::string n) {
  for (const std::string suffix : {"_bucket", "_sum", "_count"}) {
    if (n.size() > suffix.size() && n.ends_with(suffix)) {
      n.resize(n.size() - suffix.size());
      break;
    }
  }
  return n;
}

// One metric of a /metrics page: its # TYPE and # HELP, and its sample lines (a counter family
// with no label value yet has none).
struct Sample {
  std::string series;  // the sample's name: the metric's, or a histogram's _bucket, _sum, _count
  std::string labels;  // between the braces, as written
  double value = 0;
};
struct Metric {
  std::string type;
  std::string help;
  std::vector<Sample> samples;
};

std::map<std::string, Metric> parsePage(const std::string& page) {
  std::map<std::string, Metric> out;
  std::istringstream lines(page);
  std::string line;
  while (std::getline(lines, line)) {
    if (line.starts_with("# TYPE ") || line.starts_with("# HELP ")) {
      const std::string rest = line.substr(7);
      const size_t space = rest.find(' ');
      const std::string name = rest.substr(0, space);
      const std::string text = space == std::string::npos ? "" : rest.substr(space + 1);
      (line[2] == 'T' ? out[name].type : out[name].help) = text;
    } else if (!line.empty() && line[0] != '#') {
      Sample s;
      const size_t name_end = line.find_first_of("{ ");
      s.series = line.substr(0, name_end);
      if (name_end != std::string::npos && line[name_end] == '{') {
        const size_t close = line.find('}', name_end);
        s.labels = line.substr(name_end + 1, close - name_end - 1);
      }
      s.value = std::stod(line.substr(line.rfind(' ') + 1));
      const std::string metric = out.count(s.series) ? s.series : baseName(s.series);
      out[metric].samples.push_back(std::move(s));
    }
  }
  return out;
}

uint16_t portOf(const std::string& address) {
  const auto hp = core::parseHostPort(address.rfind("tcp:", 0) == 0 ? address.substr(4) : address);
  return hp ? hp->port : 0;
}

// One daemon's /metrics: `daemon` is its metric prefix's word (compositor, renderer, stated).
struct Page {
  std::string daemon;
  std::string who;  // "compositor 3"
  std::string text;
};

// A stack run's pages: the stack is started once per process, and its daemons are scraped while
// it runs. `skip` when the stack's programs are not built; `error` when the run failed.
struct StackPages {
  std::string skip;
  std::string error;
  std::vector<Page> pages;
  std::vector<std::string> unscraped;
};

const StackPages& scrapeStack() {
  static const StackPages scraped = [] {
    StackPages out;
    if (!haveStackBinaries()) {
      out.skip = "the stack's programs are not all built (build/bin)";
      return out;
    }
    const StackData data = makeStackData(128, 96, 5000);
    if (!data.error.empty()) {
      out.error = data.error;
      return out;
    }
    std::vector<std::vector<double>> rows;
    for (int i = 0; i < 4; ++i) rows.push_back({0.3 + 0.1 * i, 0.5, 1, 0, 0, 1, 0.3, 0.3, 1.0});
    const auto gaze = writeFile(data.dir->file("gaze.csv"), gazeScriptText(rows));
    // Open-ended (the compositors wait for more frames than the test reaches): the daemons must
    // be up when they are scraped.
    LaunchRun run(data, data.dir->path() / "out",
                  {"--gaze", gaze, "--frames", "1000000", "--deadline-ms", "10000"});
    if (!run.waitForFrames(5, 120s)) {
      out.error = "the stack presented no 5 frames within 120 s: " + run.log();
      return out;
    }
    auto wall = wall::loadWallFile((run.out() / "wall.textproto").string());
    if (!wall) {
      out.error = "the launcher's wall copy: " + wall.error().message();
      return out;
    }
    const auto scrape = [&](const std::string& daemon, const std::string& who, uint16_t port) {
      std::string text = port == 0 ? std::string() : fetchMetrics(port);
      if (text.empty()) {
        out.unscraped.push_back(fmt::format("{} (port {})", who, port));
      } else {
        out.pages.push_back({daemon, who, std::move(text)});
      }
    };
    for (const auto& c : wall->compositors()) {
      scrape("compositor", fmt::format("compositor {}", c.id()),
             static_cast<uint16_t>(c.metrics_port()));
    }
    for (const auto& r : wall->renderers()) {
      scrape("renderer", fmt::format("renderer {}", r.id()),
             static_cast<uint16_t>(r.metrics_port()));
    }
    scrape("stated", "stated", portOf(wall->stated().http()));
    if (!run.interrupt(60s).has_value()) out.error = "metawall-launch did not stop on SIGINT";
    return out;
  }();
  return scraped;
}

TEST(DashboardTest, EveryMetricTheDashboardQueriesIsExportedByTheStack) {
  const json dashboard = loadDashboard();
  ASSERT_FALSE(dashboard.is_null() || dashboard.is_discarded())
      << "deploy/grafana/metawall.json is missing or not JSON";
  std::vector<std::string> exprs;
  collectExpressions(dashboard, exprs);
  std::set<std::string> wanted;
  for (const auto& e : exprs) {
    for (const auto& n : metricNamesIn(e)) wanted.insert(baseName(n));
  }
  ASSERT_GE(wanted.size(), 10u) << "the dashboard's queries name almost no metric";

  const StackPages& stack = scrapeStack();
  if (!stack.skip.empty()) GTEST_SKIP() << stack.skip;
  ASSERT_TRUE(stack.error.empty()) << stack.error;
  EXPECT_TRUE(stack.unscraped.empty())
      << "no /metrics from " << fmt::format("{}", fmt::join(stack.unscraped, ", "));
  std::map<std::string, std::string> type_of;
  for (const auto& page : stack.pages) {
    for (const auto& [name, m] : parsePage(page.text)) type_of[name] = m.type;
  }
  for (const auto& name : wanted) {
    EXPECT_TRUE(type_of.count(name))
        << "the dashboard queries " << name << ", which no daemon of the stack exports";
  }
  // Each series as its kind is queried: rate() and increase() of a counter or a histogram's
  // series, histogram_quantile() of a histogram's buckets. rate() of a gauge draws nonsense.
  static const std::regex ranged(R"((rate|increase)\((metawall_[a-z0-9_]+))");
  for (const auto& e : exprs) {
    for (auto it = std::sregex_iterator(e.begin(), e.end(), ranged); it != std::sregex_iterator();
         ++it) {
      const std::string series = (*it)[2].str();
      const std::string name = baseName(series);
      if (!type_of.count(name)) continue;  // reported above
      if (series == name) {
        EXPECT_EQ(type_of[name], "counter") << (*it)[1] << "() of a " << type_of[name] << ": " << e;
      } else {
        EXPECT_EQ(type_of[name], "histogram") << series << " of a " << type_of[name] << ": " << e;
      }
    }
    for (const auto& n : metricNamesIn(e)) {
      if (type_of.count(n) && type_of[n] == "histogram") {
        ADD_FAILURE() << "a histogram is queried by its bare name " << n << ": " << e;
      }
    }
  }
}

// Without a stack: the panels' units and the shape of their duration queries.
TEST(DashboardTest, PanelsShowDurationsInSecondsFromTheirHistogramSeries) {
  const json dashboard = loadDashboard();
  ASSERT_FALSE(dashboard.is_null() || dashboard.is_discarded())
      << "deploy/grafana/metawall.json is missing or not JSON";
  std::vector<const json*> panels;
  collectPanels(dashboard, panels);
  ASSERT_GE(panels.size(), 5u);
  int duration_panels = 0;
  for (const json* panel : panels) {
    const std::string title = panel->value("title", "(untitled)");
    std::string unit;
    if (const json* d = &*panel;
        d->contains("fieldConfig") && d->at("fieldConfig").contains("defaults")) {
      unit = d->at("fieldConfig").at("defaults").value("unit", "");
    }
    EXPECT_TRUE(unit != "µs" && unit != "us" && unit != "ms" && unit != "ns")
        << title << ": unit " << unit << "; durations are exported and shown in seconds";
    std::vector<std::string> exprs;
    collectExpressions(panel->at("targets"), exprs);
    bool seconds = false;
    for (const auto& e : exprs) {
      for (const auto& n : metricNamesIn(e)) {
        EXPECT_FALSE(n.ends_with("_us") || n.ends_with("_ms") || n.find("_us_") != n.npos ||
                     n.find("_ms_") != n.npos)
            << title << " queries " << n << ", a name in microseconds or milliseconds";
        seconds = seconds || baseName(n).ends_with("_seconds");
        // A quantile comes from the buckets; a mean is the sum's rate over the count's.
        if (n.ends_with("_bucket")) {
          EXPECT_NE(e.find("histogram_quantile("), std::string::npos) << title << ": " << e;
        }
        if (n.ends_with("_sum")) {
          EXPECT_NE(e.find(baseName(n) + "_count"), std::string::npos)
              << title << ": " << n << " without its _count: " << e;
        }
      }
      if (e.find("histogram_quantile(") != std::string::npos) {
        EXPECT_NE(e.find("_bucket"), std::string::npos) << title << ": " << e;
      }
    }
    if (seconds) {
      ++duration_panels;
      EXPECT_EQ(unit, "s") << title << " shows metrics in seconds";
    }
  }
  EXPECT_GE(duration_panels, 3) << "the dashboard shows almost no duration";
}

TEST(DashboardTest, EveryDaemonsMetricsFollowThePrometheusConventions) {
  const StackPages& stack = scrapeStack();
  if (!stack.skip.empty()) GTEST_SKIP() << stack.skip;
  ASSERT_TRUE(stack.error.empty()) << stack.error;
  EXPECT_TRUE(stack.unscraped.empty())
      << "no /metrics from " << fmt::format("{}", fmt::join(stack.unscraped, ", "));
  std::map<std::string, std::string> program_of = {{"compositor", "metawall-compositord"},
                                                   {"renderer", "metawall-renderd"},
                                                   {"stated", "metawall-stated"}};
  std::set<std::string> daemons_seen;
  // A shared metric's TYPE and HELP as the first page that had it said them.
  std::map<std::string, std::pair<std::string, Metric>> shared_first;
  int histograms_observed = 0;
  for (const auto& page : stack.pages) {
    SCOPED_TRACE(page.who);
    daemons_seen.insert(page.daemon);
    const auto metrics = parsePage(page.text);
    const std::string own = "metawall_" + page.daemon + "_";
    for (const auto& [name, m] : metrics) {
      EXPECT_FALSE(m.type.empty()) << name << " has samples but no # TYPE";
      EXPECT_FALSE(m.help.empty()) << name << " has no # HELP";
      if (m.type == "counter") {
        EXPECT_TRUE(name.ends_with("_total")) << "counter " << name;
      }
      for (const std::string unit :
           {"_us", "_ms", "_microseconds", "_milliseconds", "_kib", "_kb", "_mb", "_px"}) {
        EXPECT_FALSE(name.ends_with(unit) || name.find(unit + "_") != std::string::npos)
            << name << ": not a base unit (seconds, bytes, ...)";
      }
      // Every histogram of the stack is a duration.
      if (m.type == "histogram") {
        EXPECT_TRUE(name.ends_with("_seconds")) << "histogram " << name;
      }
      if (name.ends_with("_seconds")) {
        EXPECT_NE(m.help.find("seconds"), std::string::npos) << name << ": " << m.help;
      }
      if (name.find("_bytes") != std::string::npos) {
        EXPECT_NE(m.help.find("bytes"), std::string::npos) << name << ": " << m.help;
      }
      // Values in seconds, not microseconds: nothing on a wall takes a minute, and a bucket
      // bound of 1000000 or a mean frame time of hours is a duration observed in µs.
      if (m.type == "histogram") {
        double sum = 0, count = 0;
        for (const auto& s : m.samples) {
          if (s.series == name + "_sum") sum = s.value;
          if (s.series == name + "_count") count = s.value;
          if (s.series == name + "_bucket" && s.labels != "le=\"+Inf\"") {
            const double bound = std::stod(s.labels.substr(4, s.labels.size() - 5));
            EXPECT_LE(bound, 60.0) << name << "{" << s.labels << "}";
          }
        }
        if (count > 0) {
          ++histograms_observed;
          EXPECT_LT(sum / count, 10.0) << name << ": a mean of " << sum / count << " s";
        }
      } else if (name.ends_with("_seconds")) {
        for (const auto& s : m.samples) EXPECT_LT(s.value, 60.0) << name << " " << s.value;
      }
      // Per-daemon names carry the daemon's own prefix; anything else is a shared name.
      const bool shared = kEveryDaemon.count(name) || kListeningDaemons.count(name);
      EXPECT_TRUE(name.starts_with(own) || shared)
          << name << " is neither " << own << "... nor one of the names every daemon shares";
      if (shared) {
        const auto [it, first] = shared_first.try_emplace(name, page.who, m);
        if (!first) {
          EXPECT_EQ(m.type, it->second.second.type) << name << " vs " << it->second.first;
          EXPECT_EQ(m.help, it->second.second.help) << name << " vs " << it->second.first;
        }
      }
    }
    for (const auto& name : kEveryDaemon) {
      EXPECT_TRUE(metrics.count(name)) << "no " << name;
    }
    if (page.daemon != "renderer") {
      for (const auto& name : kListeningDaemons) EXPECT_TRUE(metrics.count(name)) << "no " << name;
    }
    if (const auto it = metrics.find("metawall_build_info"); it != metrics.end()) {
      ASSERT_EQ(it->second.samples.size(), 1u);
      EXPECT_NE(
          it->second.samples[0].labels.find(fmt::format("program=\"{}\"", program_of[page.daemon])),
          std::string::npos)
          << it->second.samples[0].labels;
      EXPECT_NE(it->second.samples[0].labels.find("version=\""), std::string::npos);
      EXPECT_EQ(it->second.samples[0].value, 1);
    }
  }
  EXPECT_EQ(daemons_seen, (std::set<std::string>{"compositor", "renderer", "stated"}));
  // The mean checks above looked at real frames: the compositors' and renderers' histograms
  // have observations after 5 frames.
  EXPECT_GE(histograms_observed, 10);
}

}  // namespace
}  // namespace metawall::testing

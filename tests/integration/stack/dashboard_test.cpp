// deploy/grafana/metawall.json against a running wall: every metric a panel's query names must be
// one that some daemon of the stack exports, or the panel shows "No data" on a real wall and
// nobody notices until the night it is needed. The stack runs on loopback (metawall-launch on the
// paper's wall at a reduced tile size); after a few frames the test scrapes each compositor's,
// renderer's and stated's /metrics, at the ports of the launcher's wall copy.
#include <gtest/gtest.h>

#include <chrono>
#include <filesystem>
#include <fstream>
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

// Every "expr" string anywhere in the dashboard (panels, rows' nested panels, variables).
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

// The metric names the expressions use; a histogram's series name its metric.
std::set<std::string> dashboardMetrics(const json& dashboard) {
  std::vector<std::string> exprs;
  collectExpressions(dashboard, exprs);
  static const std::regex name("metawall_[a-z0-9_]+");
  std::set<std::string> names;
  for (const auto& e : exprs) {
    for (auto it = std::sregex_iterator(e.begin(), e.end(), name); it != std::sregex_iterator();
         ++it) {
      std::string n = it->str();
      for (const std::string suffix : {"_bucket", "_sum", "_count"}) {
        if (n.size() > suffix.size() && n.ends_with(suffix)) {
          n.resize(n.size() - suffix.size());
          break;
        }
      }
      names.insert(n);
    }
  }
  return names;
}

// The metric names of a /metrics page: "# TYPE" lines (a counter family with no sample yet has
// only those) and sample lines.
void addExported(const std::string& page, std::set<std::string>& out) {
  std::istringstream lines(page);
  std::string line;
  while (std::getline(lines, line)) {
    if (line.rfind("# TYPE ", 0) == 0) {
      const std::string rest = line.substr(7);
      out.insert(rest.substr(0, rest.find(' ')));
    } else if (!line.empty() && line[0] != '#') {
      out.insert(line.substr(0, line.find_first_of("{ ")));
    }
  }
}

uint16_t portOf(const std::string& address) {
  const auto hp = core::parseHostPort(address.rfind("tcp:", 0) == 0 ? address.substr(4) : address);
  return hp ? hp->port : 0;
}

TEST(DashboardTest, EveryMetricTheDashboardQueriesIsExportedByTheStack) {
  std::ifstream in(std::string(METAWALL_SOURCE_DIR) + "/deploy/grafana/metawall.json");
  ASSERT_TRUE(in) << "deploy/grafana/metawall.json is missing";
  const json dashboard = json::parse(in, nullptr, /*allow_exceptions=*/false);
  ASSERT_FALSE(dashboard.is_discarded()) << "deploy/grafana/metawall.json is not JSON";
  const std::set<std::string> wanted = dashboardMetrics(dashboard);
  ASSERT_GE(wanted.size(), 10u) << "the dashboard's queries name almost no metric";

  if (!haveStackBinaries()) GTEST_SKIP() << "the stack's programs are not all built (build/bin)";
  const StackData data = makeStackData(128, 96, 5000);
  ASSERT_TRUE(data.error.empty()) << data.error;
  std::vector<std::vector<double>> rows;
  for (int i = 0; i < 4; ++i) rows.push_back({0.3 + 0.1 * i, 0.5, 1, 0, 0, 1, 0.3, 0.3, 1.0});
  const auto gaze = writeFile(data.dir->file("gaze.csv"), gazeScriptText(rows));
  // Open-ended (the compositors wait for more frames than the test reaches): the daemons must be
  // up when they are scraped.
  LaunchRun run(data, data.dir->path() / "out",
                {"--gaze", gaze, "--frames", "1000000", "--deadline-ms", "10000"});
  ASSERT_TRUE(run.waitForFrames(5, 120s)) << run.log();

  auto wall = wall::loadWallFile((run.out() / "wall.textproto").string());
  ASSERT_TRUE(wall) << "the launcher's wall copy: " << wall.error().message();
  std::set<std::string> exported;
  std::vector<std::string> unscraped;
  const auto scrape = [&](const std::string& who, uint16_t port) {
    const std::string page = port == 0 ? std::string() : fetchMetrics(port);
    if (page.empty()) {
      unscraped.push_back(fmt::format("{} (port {})", who, port));
    } else {
      addExported(page, exported);
    }
  };
  for (const auto& c : wall->compositors()) {
    scrape(fmt::format("compositor {}", c.id()), static_cast<uint16_t>(c.metrics_port()));
  }
  for (const auto& r : wall->renderers()) {
    scrape(fmt::format("renderer {}", r.id()), static_cast<uint16_t>(r.metrics_port()));
  }
  scrape("stated", portOf(wall->stated().http()));
  ASSERT_TRUE(run.interrupt(60s).has_value()) << "metawall-launch did not stop on SIGINT";

  EXPECT_TRUE(unscraped.empty()) << "no /metrics from "
                                 << fmt::format("{}", fmt::join(unscraped, ", "));
  for (const auto& name : wanted) {
    EXPECT_TRUE(exported.count(name))
        << "the dashboard queries " << name << ", which no daemon of the stack exports";
  }
}

}  // namespace
}  // namespace metawall::testing

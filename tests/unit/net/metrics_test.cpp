#include "metawall/net/metrics.h"

#include <gtest/gtest.h>
#include <netinet/in.h>
#include <sys/socket.h>
#include <unistd.h>

#include <thread>
#include <vector>

#include "test_util.h"

namespace metawall::net {
namespace {

using namespace std::chrono_literals;

TEST(Metrics, RendersPrometheusTextFormatExactly) {
  MetricsRegistry registry;
  registry.counter("stated_packets_received_total", "Datagrams received.").inc(7);
  auto& dropped = registry.counterFamily("stated_packets_dropped_total",
                                         "Datagrams dropped, by reason.", "reason");
  dropped.with("truncated").inc();
  dropped.with("bad_mac").inc(2);
  dropped.with("say \"hi\"\\");
  registry.gauge("stated_devices_active", "Devices heard from recently.").set(3);
  registry.gauge("compositord_skew_seconds", "Swap skew, seconds.").set(-0.25);
  registry.gaugeFunction("renderd_pending_bytes", "Unsent bytes.", [] { return 4096.0; });
  registry.counterFunction("stated_usb_reports_total", "Reports.", [] { return 12.0; });
  auto& latency =
      registry.histogram("stated_ingest_latency_seconds", "Send to accept, seconds.", {0.25, 1, 4});
  latency.observe(0.125);
  latency.observe(0.25);  // le is inclusive
  latency.observe(0.5);
  latency.observe(8);
  EXPECT_EQ(registry.render(),
            "# HELP stated_packets_received_total Datagrams received.\n"
            "# TYPE stated_packets_received_total counter\n"
            "stated_packets_received_total 7\n"
            "# HELP stated_packets_dropped_total Datagrams dropped, by reason.\n"
            "# TYPE stated_packets_dropped_total counter\n"
            "stated_packets_dropped_total{reason=\"bad_mac\"} 2\n"
            "stated_packets_dropped_total{reason=\"say \\\"hi\\\"\\\\\"} 0\n"
            "stated_packets_dropped_total{reason=\"truncated\"} 1\n"
            "# HELP stated_devices_active Devices heard from recently.\n"
            "# TYPE stated_devices_active gauge\n"
            "stated_devices_active 3\n"
            "# HELP compositord_skew_seconds Swap skew, seconds.\n"
            "# TYPE compositord_skew_seconds gauge\n"
            "compositord_skew_seconds -0.25\n"
            "# HELP renderd_pending_bytes Unsent bytes.\n"
            "# TYPE renderd_pending_bytes gauge\n"
            "renderd_pending_bytes 4096\n"
            "# HELP stated_usb_reports_total Reports.\n"
            "# TYPE stated_usb_reports_total counter\n"
            "stated_usb_reports_total 12\n"
            "# HELP stated_ingest_latency_seconds Send to accept, seconds.\n"
            "# TYPE stated_ingest_latency_seconds histogram\n"
            "stated_ingest_latency_seconds_bucket{le=\"0.25\"} 2\n"
            "stated_ingest_latency_seconds_bucket{le=\"1\"} 3\n"
            "stated_ingest_latency_seconds_bucket{le=\"4\"} 3\n"
            "stated_ingest_latency_seconds_bucket{le=\"+Inf\"} 4\n"
            "stated_ingest_latency_seconds_sum 8.875\n"
            "stated_ingest_latency_seconds_count 4\n");
}

TEST(Metrics, RegisteringANameAgainReturnsTheSameMetric) {
  MetricsRegistry registry;
  Counter& a = registry.counter("x_total", "X.");
  Counter& b = registry.counter("x_total", "X.");
  EXPECT_EQ(&a, &b);
  a.inc();
  EXPECT_EQ(b.value(), 1u);
  EXPECT_EQ(&registry.counterFamily("y_total", "Y.", "reason").with("a"),
            &registry.counterFamily("y_total", "Y.", "reason").with("a"));
}

TEST(Metrics, LatencyBucketsAreSeconds50UsTo1SInOneTwoFiveSteps) {
  const auto b = Histogram::latencyBucketsSeconds();
  const std::vector<double> us = {50,    100,   250,   500,    1000,   2500,   5000,
                                  10000, 25000, 50000, 100000, 250000, 500000, 1000000};
  ASSERT_EQ(b.size(), us.size());
  for (size_t i = 0; i < b.size(); ++i) EXPECT_DOUBLE_EQ(b[i] * 1e6, us[i]) << i;
  for (size_t i = 1; i < b.size(); ++i) EXPECT_LT(b[i - 1], b[i]);
  // A duration observed as us / 1e6 lands in the bucket whose bound it equals (le is inclusive).
  Histogram h(b);
  h.observe(100 / 1e6);
  EXPECT_EQ(h.bucketCounts()[1], 1u);
}

TEST(Metrics, SharedMetricsHaveOneNameAndTypeInEveryRegistry) {
  MetricsRegistry a;
  MetricsRegistry b;
  for (MetricsRegistry* r : {&a, &b}) {
    shared_metrics::streamsClosed(*r).with("slow_reader").inc();
    shared_metrics::connectionsRefused(*r).with("connection_cap").inc();
    shared_metrics::authFailures(*r).with("bad_proof").inc();
    shared_metrics::connectionsAccepted(*r, [] { return 5.0; });
    shared_metrics::connectionsOpen(*r, [] { return 2.0; });
  }
  // Registering again (a second part of the daemon) gives the same family.
  EXPECT_EQ(&shared_metrics::streamsClosed(a), &shared_metrics::streamsClosed(a));
  EXPECT_EQ(a.render(), b.render());
  const std::string page = a.render();
  for (const char* line :
       {"# TYPE metawall_streams_closed_total counter\n",
        "metawall_streams_closed_total{reason=\"slow_reader\"} 1\n",
        "# TYPE metawall_connections_refused_total counter\n",
        "metawall_connections_refused_total{reason=\"connection_cap\"} 1\n",
        "# TYPE metawall_auth_failures_total counter\n",
        "# TYPE metawall_connections_accepted_total counter\n",
        "metawall_connections_accepted_total 5\n", "# TYPE metawall_connections_open gauge\n",
        "metawall_connections_open 2\n"}) {
    EXPECT_NE(page.find(line), std::string::npos) << line << page;
  }
}

std::string httpGet(uint16_t port, const std::string& path) {
  const int fd = ::socket(AF_INET, SOCK_STREAM | SOCK_CLOEXEC, 0);
  sockaddr_in in{};
  in.sin_family = AF_INET;
  in.sin_port = htons(port);
  in.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  if (::connect(fd, reinterpret_cast<sockaddr*>(&in), sizeof(in)) != 0) {
    ::close(fd);
    return "connect failed";
  }
  timeval tv{2, 0};
  setsockopt(fd, SOL_SOCKET, SO_RCVTIMEO, &tv, sizeof(tv));
  const std::string request =
      "GET " + path + " HTTP/1.1\r\nHost: localhost\r\nConnection: close\r\n\r\n";
  ::send(fd, request.data(), request.size(), MSG_NOSIGNAL);
  std::string response;
  char buf[4096];
  for (;;) {
    const ssize_t n = ::recv(fd, buf, sizeof(buf), 0);
    if (n <= 0) break;
    response.append(buf, static_cast<size_t>(n));
  }
  ::close(fd);
  return response;
}

TEST(Metrics, ServesMetricsOverHttpAndAnswers404Otherwise) {
  EventLoop loop;
  MetricsRegistry registry;
  registry.counter("demo_total", "Demo.").inc(42);
  auto server = MetricsServer::start(loop, registry, "127.0.0.1:0");
  ASSERT_TRUE(server) << server.error().message();
  const uint16_t port = (*server)->localPort();
  ASSERT_NE(port, 0);
  std::string metrics;
  std::string other;
  std::string with_query;
  std::thread scraper([&] {
    metrics = httpGet(port, "/metrics");
    other = httpGet(port, "/other");
    with_query = httpGet(port, "/metrics?x=1");
    loop.stopFromAnyThread();
  });
  Timer guard(loop, [&] { loop.stop(); });
  guard.start(4s);
  loop.run();
  scraper.join();
  EXPECT_TRUE(metrics.starts_with("HTTP/1.1 200")) << metrics;
  EXPECT_NE(metrics.find("Content-Type: text/plain; version=0.0.4"), std::string::npos) << metrics;
  // The registry's page, then the server's own counters: this request was its first.
  EXPECT_NE(
      metrics.find("\r\n\r\n" + registry.render() + "# HELP metawall_metrics_http_requests_total "),
      std::string::npos)
      << metrics;
  EXPECT_NE(metrics.find("# TYPE metawall_metrics_http_requests_total counter\n"
                         "metawall_metrics_http_requests_total 1\n"
                         "# HELP metawall_metrics_http_rejected_total "),
            std::string::npos)
      << metrics;
  EXPECT_NE(metrics.find("Connection: close\r\n"), std::string::npos) << metrics;
  EXPECT_TRUE(other.starts_with("HTTP/1.1 404")) << other;
  EXPECT_TRUE(with_query.starts_with("HTTP/1.1 200")) << with_query;
  EXPECT_EQ((*server)->requests(), 3u);
}

TEST(Metrics, ServerBindErrorNamesTheAddress) {
  EventLoop loop;
  MetricsRegistry registry;
  auto a = MetricsServer::start(loop, registry, "127.0.0.1:0");
  ASSERT_TRUE(a);
  const std::string taken = "127.0.0.1:" + std::to_string((*a)->localPort());
  auto b = MetricsServer::start(loop, registry, taken);
  ASSERT_FALSE(b);
  EXPECT_NE(b.error().message().find(taken), std::string::npos) << b.error().message();
}

}  // namespace
}  // namespace metawall::net

#include "metawall/net/metrics.h"

#include <gtest/gtest.h>
#include <netinet/in.h>
#include <sys/socket.h>
#include <unistd.h>

#include <thread>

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
  registry.gauge("compositord_skew_ms", "Swap skew.").set(-0.25);
  registry.gaugeFunction("renderd_pending_bytes", "Unsent bytes.", [] { return 4096.0; });
  auto& latency =
      registry.histogram("stated_ingest_latency_us", "Send to accept, in us.", {100, 1000, 10000});
  latency.observe(50);
  latency.observe(100);  // le is inclusive
  latency.observe(500);
  latency.observe(20000);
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
            "# HELP compositord_skew_ms Swap skew.\n"
            "# TYPE compositord_skew_ms gauge\n"
            "compositord_skew_ms -0.25\n"
            "# HELP renderd_pending_bytes Unsent bytes.\n"
            "# TYPE renderd_pending_bytes gauge\n"
            "renderd_pending_bytes 4096\n"
            "# HELP stated_ingest_latency_us Send to accept, in us.\n"
            "# TYPE stated_ingest_latency_us histogram\n"
            "stated_ingest_latency_us_bucket{le=\"100\"} 2\n"
            "stated_ingest_latency_us_bucket{le=\"1000\"} 3\n"
            "stated_ingest_latency_us_bucket{le=\"10000\"} 3\n"
            "stated_ingest_latency_us_bucket{le=\"+Inf\"} 4\n"
            "stated_ingest_latency_us_sum 20650\n"
            "stated_ingest_latency_us_count 4\n");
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

TEST(Metrics, LatencyBucketsAreIncreasing) {
  const auto b = Histogram::latencyBucketsUs();
  ASSERT_FALSE(b.empty());
  for (size_t i = 1; i < b.size(); ++i) EXPECT_LT(b[i - 1], b[i]);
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
  // The registry's page, then the server's own counter.
  EXPECT_NE(
      metrics.find("\r\n\r\n" + registry.render() + "# HELP metawall_metrics_http_rejected_total "),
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

// The budgets of libs/net against hostile or broken peers: the listener's connection cap, the
// back-off when accept runs out of descriptors (no busy loop: the process's CPU time stays
// small), the output budget against a peer that does not read, the idle timeout, and the same
// bounds on the metrics endpoint.
#include <fcntl.h>
#include <gtest/gtest.h>
#include <netinet/in.h>
#include <poll.h>
#include <sys/resource.h>
#include <sys/socket.h>
#include <unistd.h>

#include <chrono>
#include <memory>
#include <string>
#include <vector>

#include "metawall/net/framed_stream.h"
#include "metawall/net/metrics.h"
#include "metawall/v1/stream.pb.h"
#include "test_util.h"

namespace metawall::net {
namespace {

using namespace std::chrono_literals;
using testing::runUntil;

// A blocking TCP socket connected to 127.0.0.1:port (the kernel completes the connect from
// the listener's backlog, whether or not anyone accepts it yet).
int rawConnect(uint16_t port, int rcvbuf = 0) {
  const int fd = ::socket(AF_INET, SOCK_STREAM | SOCK_CLOEXEC, 0);
  if (rcvbuf > 0) setsockopt(fd, SOL_SOCKET, SO_RCVBUF, &rcvbuf, sizeof(rcvbuf));
  sockaddr_in in{};
  in.sin_family = AF_INET;
  in.sin_port = htons(port);
  in.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  EXPECT_EQ(::connect(fd, reinterpret_cast<sockaddr*>(&in), sizeof(in)), 0);
  return fd;
}

// Whether the peer closed `fd` (read returns 0 or an error) within `timeout`.
bool closedByPeer(int fd, std::chrono::milliseconds timeout) {
  pollfd p{fd, POLLIN, 0};
  if (::poll(&p, 1, static_cast<int>(timeout.count())) != 1) return false;
  char c;
  return ::recv(fd, &c, 1, MSG_DONTWAIT) <= 0;
}

// User plus system CPU time of this process, in seconds.
double cpuSeconds() {
  rusage u{};
  getrusage(RUSAGE_SELF, &u);
  return static_cast<double>(u.ru_utime.tv_sec + u.ru_stime.tv_sec) +
         static_cast<double>(u.ru_utime.tv_usec + u.ru_stime.tv_usec) / 1e6;
}

// Uses up this process's descriptors (under a soft limit lowered for the test), as a daemon
// under a connection flood would, and gives them back when destroyed.
class DescriptorsExhausted {
 public:
  DescriptorsExhausted() {
    getrlimit(RLIMIT_NOFILE, &saved_);
    rlimit low = saved_;
    // Room for what is open now and a little more: a few hundred dups, not a million.
    low.rlim_cur = std::min<rlim_t>(saved_.rlim_cur, 512);
    setrlimit(RLIMIT_NOFILE, &low);
    for (;;) {
      const int fd = ::open("/dev/null", O_RDONLY | O_CLOEXEC);
      if (fd < 0) break;
      held_.push_back(fd);
    }
  }
  ~DescriptorsExhausted() { release(); }
  void release() {
    for (int fd : held_) ::close(fd);
    held_.clear();
    setrlimit(RLIMIT_NOFILE, &saved_);
  }
  size_t held() const { return held_.size(); }

 private:
  rlimit saved_{};
  std::vector<int> held_;
};

std::string readAll(int fd, std::chrono::milliseconds timeout) {
  std::string out;
  const auto end = std::chrono::steady_clock::now() + timeout;
  for (;;) {
    const auto left = std::chrono::duration_cast<std::chrono::milliseconds>(
        end - std::chrono::steady_clock::now());
    if (left.count() <= 0) break;
    pollfd p{fd, POLLIN, 0};
    if (::poll(&p, 1, static_cast<int>(left.count())) != 1) break;
    char buf[4096];
    const ssize_t n = ::recv(fd, buf, sizeof(buf), 0);
    if (n <= 0) break;
    out.append(buf, static_cast<size_t>(n));
  }
  return out;
}

v1::StreamMessage bigMessage(size_t bytes) {
  v1::StreamMessage m;
  m.mutable_fragment()->add_runs()->set_rgba(std::string(bytes, 'x'));
  return m;
}

TEST(StreamLimits, SlowReaderIsTheCloseReasonLabel) {
  EXPECT_EQ(closeReasonName(CloseReason::kSlowReader), "slow_reader");
  EXPECT_EQ(acceptFailureName(AcceptFailure::kConnectionCap), "connection_cap");
  EXPECT_EQ(acceptFailureName(AcceptFailure::kNoDescriptors), "no_descriptors");
  EXPECT_EQ(acceptFailureName(AcceptFailure::kError), "accept_error");
}

TEST(StreamLimits, ListenerClosesConnectionsOverItsCapAtOnceAndCountsThem) {
  EventLoop loop;
  std::vector<std::unique_ptr<FramedConnection>> kept;
  std::vector<AcceptFailure> failures;
  ListenerOptions limits;
  limits.max_connections = 3;
  limits.on_failure = [&](AcceptFailure f) { failures.push_back(f); };
  auto l = FramedListener::listen(
      loop, "tcp:127.0.0.1:0",
      [&](std::unique_ptr<FramedConnection> c) {
        c->setCallbacks({});
        kept.push_back(std::move(c));
      },
      {}, limits);
  ASSERT_TRUE(l) << l.error().message();
  FramedListener& listener = **l;

  std::vector<int> clients;
  for (int i = 0; i < 5; ++i) clients.push_back(rawConnect(listener.localPort()));
  ASSERT_TRUE(runUntil(loop, [&] { return listener.stats().refused_cap == 2; }));
  EXPECT_EQ(kept.size(), 3u);
  EXPECT_EQ(listener.openConnections(), 3u);
  EXPECT_EQ(failures, std::vector<AcceptFailure>(2, AcceptFailure::kConnectionCap));
  // The first three are held; the two over the cap see the end of the stream at once.
  int closed = 0;
  for (int fd : clients) closed += closedByPeer(fd, 200ms) ? 1 : 0;
  EXPECT_EQ(closed, 2);

  // A connection its owner closes gives its place back, though the object lives on.
  kept[0]->close("test");
  EXPECT_EQ(listener.openConnections(), 2u);
  const int again = rawConnect(listener.localPort());
  ASSERT_TRUE(runUntil(loop, [&] { return kept.size() == 4; }));
  EXPECT_EQ(listener.stats().accepted, 4u);
  EXPECT_EQ(listener.stats().refused_cap, 2u);
  // The listener may go first; the connections it handed out live on.
  l->reset();
  kept.clear();
  for (int fd : clients) ::close(fd);
  ::close(again);
}

TEST(StreamLimits, ListenerOutOfDescriptorsBacksOffWithoutSpinningAndAcceptsLater) {
  EventLoop loop;
  std::vector<std::unique_ptr<FramedConnection>> kept;
  uint64_t no_descriptors = 0;
  ListenerOptions limits;
  limits.accept_backoff = 100ms;
  limits.on_failure = [&](AcceptFailure f) {
    if (f == AcceptFailure::kNoDescriptors) ++no_descriptors;
  };
  auto l = FramedListener::listen(
      loop, "tcp:127.0.0.1:0",
      [&](std::unique_ptr<FramedConnection> c) {
        c->setCallbacks({});
        kept.push_back(std::move(c));
      },
      {}, limits);
  ASSERT_TRUE(l) << l.error().message();
  const int client = ::socket(AF_INET, SOCK_STREAM | SOCK_CLOEXEC, 0);
  DescriptorsExhausted exhausted;
  ASSERT_GT(exhausted.held(), 0u);
  sockaddr_in in{};
  in.sin_family = AF_INET;
  in.sin_port = htons((*l)->localPort());
  in.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  ASSERT_EQ(::connect(client, reinterpret_cast<sockaddr*>(&in), sizeof(in)), 0);

  // One second with a connection pending that cannot be accepted.
  const double cpu_before = cpuSeconds();
  loop.runFor(1s);
  const double cpu = cpuSeconds() - cpu_before;
  EXPECT_LT(cpu, 0.25) << "the loop spins on the failing accept";
  EXPECT_TRUE(kept.empty());
  // About one try per back-off.
  EXPECT_GE((*l)->stats().no_descriptors, 3u);
  EXPECT_LE((*l)->stats().no_descriptors, 20u);
  EXPECT_EQ(no_descriptors, (*l)->stats().no_descriptors);

  exhausted.release();
  ASSERT_TRUE(runUntil(
      loop, [&] { return kept.size() == 1; }, 2000ms));
  EXPECT_EQ((*l)->stats().accepted, 1u);
  ::close(client);
}

TEST(StreamLimits, PeerThatDoesNotReadIsClosedAsSlowReaderOnceTheBacklogPassesTheBudget) {
  EventLoop loop;
  std::unique_ptr<FramedConnection> server;
  std::vector<StreamClosed> closed;
  FramedOptions options;
  options.max_pending_bytes = 1u << 20;
  auto l = FramedListener::listen(
      loop, "tcp:127.0.0.1:0",
      [&](std::unique_ptr<FramedConnection> c) {
        FramedCallbacks cb;
        cb.on_closed = [&](const StreamClosed& why) { closed.push_back(why); };
        c->setCallbacks(std::move(cb));
        server = std::move(c);
      },
      options);
  ASSERT_TRUE(l);
  // A client with a small receive buffer that never reads.
  const int client = rawConnect((*l)->localPort(), 16 << 10);
  ASSERT_TRUE(runUntil(loop, [&] { return server != nullptr; }));

  const auto chunk = bigMessage(64 << 10);
  int sent = 0;
  bool refused = false;
  for (; sent < 1000 && !refused; ++sent) {
    if (!server->send(chunk)) {
      refused = true;
      break;
    }
    loop.runFor(1ms);  // what the kernel takes leaves the backlog
    ASSERT_TRUE(closed.empty()) << "closed before the budget: " << closed[0].detail;
  }
  ASSERT_TRUE(refused) << "the kernel took everything";
  // Closed, with the backlog dropped; the report comes from the loop, not from the send.
  EXPECT_FALSE(server->isOpen());
  EXPECT_EQ(server->pendingBytes(), 0u);
  EXPECT_TRUE(closed.empty());
  EXPECT_FALSE(server->send(chunk));
  ASSERT_TRUE(runUntil(loop, [&] { return !closed.empty(); }));
  EXPECT_EQ(closed.size(), 1u);
  EXPECT_EQ(closed[0].reason, CloseReason::kSlowReader);
  EXPECT_NE(closed[0].detail.find("output budget of 1048576 bytes"), std::string::npos)
      << closed[0].detail;
  EXPECT_EQ((*l)->openConnections(), 0u);
  // What the kernel took is still readable; then the stream ends.
  EXPECT_TRUE(readAll(client, 1000ms).size() > 0);
  EXPECT_TRUE(closedByPeer(client, 100ms));
  ::close(client);
}

// A query server: requests of a few bytes, answers of megabytes. The incoming limit closes a
// stream at a larger request's length prefix, and leaves what it sends alone.
TEST(StreamLimits, IncomingLimitRefusesLargeRequestsButNotLargeAnswers) {
  EventLoop loop;
  std::unique_ptr<FramedConnection> server;
  std::vector<StreamClosed> closed;
  size_t requests = 0;
  FramedOptions options;
  options.max_incoming_bytes = 4096;
  auto l = FramedListener::listen(
      loop, "tcp:127.0.0.1:0",
      [&](std::unique_ptr<FramedConnection> c) {
        FramedCallbacks cb;
        cb.on_message = [&](std::span<const std::byte>) { ++requests; };
        cb.on_closed = [&](const StreamClosed& why) { closed.push_back(why); };
        c->setCallbacks(std::move(cb));
        server = std::move(c);
      },
      options);
  ASSERT_TRUE(l);
  const int client = rawConnect((*l)->localPort());
  ASSERT_TRUE(runUntil(loop, [&] { return server != nullptr; }));
  // A small request arrives; a 1 MiB answer goes out.
  const uint8_t small[] = {3, 0, 0, 0, 0x0a, 0x01, 0x41};
  ASSERT_EQ(::write(client, small, sizeof(small)), static_cast<ssize_t>(sizeof(small)));
  ASSERT_TRUE(runUntil(loop, [&] { return requests == 1; }));
  EXPECT_TRUE(server->send(bigMessage(1 << 20)));
  // A request that announces 4097 bytes ends the stream at its prefix.
  const uint8_t large[] = {0x01, 0x10, 0, 0};
  ASSERT_EQ(::write(client, large, sizeof(large)), static_cast<ssize_t>(sizeof(large)));
  ASSERT_TRUE(runUntil(loop, [&] { return !closed.empty(); }));
  EXPECT_EQ(closed[0].reason, CloseReason::kFraming);
  EXPECT_NE(closed[0].detail.find("length prefix of 4097 bytes exceeds the limit of 4096 bytes"),
            std::string::npos)
      << closed[0].detail;
  EXPECT_EQ(requests, 1u);
  ::close(client);
}

TEST(StreamLimits, ReadingPeerIsNeverCutOffByTheOutputBudget) {
  EventLoop loop;
  std::unique_ptr<FramedConnection> server;
  bool server_closed = false;
  FramedOptions options;
  options.max_pending_bytes = 256u << 10;
  auto l = FramedListener::listen(
      loop, "tcp:127.0.0.1:0",
      [&](std::unique_ptr<FramedConnection> c) {
        FramedCallbacks cb;
        cb.on_closed = [&](const StreamClosed&) { server_closed = true; };
        c->setCallbacks(std::move(cb));
        server = std::move(c);
      },
      options);
  ASSERT_TRUE(l);
  size_t received = 0;
  FramedCallbacks cb;
  cb.on_message = [&](std::span<const std::byte>) { ++received; };
  auto client = connectFramed(loop, (*l)->localAddress(), std::move(cb));
  ASSERT_TRUE(client);
  ASSERT_TRUE(runUntil(loop, [&] { return server != nullptr; }));
  // 20 MB in 32 KiB messages, paced by the backlog as a sender with backpressure is.
  const auto chunk = bigMessage(32 << 10);
  size_t sent = 0;
  ASSERT_TRUE(runUntil(
      loop,
      [&] {
        while (sent < 640 && server->pendingBytes() < (128u << 10)) {
          if (!server->send(chunk)) return true;
          ++sent;
        }
        return sent == 640 && received == 640;
      },
      10000ms));
  EXPECT_FALSE(server_closed);
  EXPECT_EQ(received, 640u);
}

TEST(StreamLimits, IdleTimeoutClosesAStreamThatSaysNothingButNotOneThatTalks) {
  EventLoop loop;
  std::vector<std::unique_ptr<FramedConnection>> kept;
  std::vector<std::pair<size_t, StreamClosed>> closed;
  FramedOptions options;
  options.idle_timeout = 300ms;
  const int64_t start_us = nowUs();
  int64_t closed_after_us = 0;
  auto l = FramedListener::listen(
      loop, "tcp:127.0.0.1:0",
      [&](std::unique_ptr<FramedConnection> c) {
        const size_t index = kept.size();
        FramedCallbacks cb;
        cb.on_closed = [&, index](const StreamClosed& why) {
          closed.emplace_back(index, why);
          closed_after_us = nowUs() - start_us;
        };
        c->setCallbacks(std::move(cb));
        kept.push_back(std::move(c));
      },
      options);
  ASSERT_TRUE(l);
  const int silent = rawConnect((*l)->localPort());
  ASSERT_TRUE(runUntil(loop, [&] { return kept.size() == 1; }));
  const int talking = rawConnect((*l)->localPort());
  ASSERT_TRUE(runUntil(loop, [&] { return kept.size() == 2; }));
  // The talking one sends an empty frame every 100 ms for 900 ms.
  const char empty_frame[4] = {0, 0, 0, 0};
  Timer talk(loop, [&] { ::send(talking, empty_frame, sizeof(empty_frame), MSG_NOSIGNAL); });
  talk.startPeriodic(100ms);
  loop.runFor(900ms);
  talk.stop();
  ASSERT_EQ(closed.size(), 1u);
  EXPECT_EQ(closed[0].first, 0u);
  EXPECT_EQ(closed[0].second.reason, CloseReason::kTimeout);
  EXPECT_NE(closed[0].second.detail.find("received nothing for 300 ms"), std::string::npos)
      << closed[0].second.detail;
  EXPECT_GE(closed_after_us, 290'000);
  EXPECT_TRUE(closedByPeer(silent, 200ms));
  EXPECT_TRUE(kept[1]->isOpen());
  EXPECT_GE(kept[1]->stats().messages_received, 5u);
  // Once it falls silent, it goes too.
  ASSERT_TRUE(runUntil(
      loop, [&] { return closed.size() == 2; }, 2000ms));
  EXPECT_EQ(closed[1].second.reason, CloseReason::kTimeout);
  ::close(silent);
  ::close(talking);
}

TEST(StreamLimits, WithoutTheOptionsNothingTimesOutOrIsCutOff) {
  EventLoop loop;
  std::unique_ptr<FramedConnection> server;
  bool server_closed = false;
  auto l =
      FramedListener::listen(loop, "tcp:127.0.0.1:0", [&](std::unique_ptr<FramedConnection> c) {
        FramedCallbacks cb;
        cb.on_closed = [&](const StreamClosed&) { server_closed = true; };
        c->setCallbacks(std::move(cb));
        server = std::move(c);
      });
  ASSERT_TRUE(l);
  const int client = rawConnect((*l)->localPort(), 16 << 10);
  ASSERT_TRUE(runUntil(loop, [&] { return server != nullptr; }));
  const auto chunk = bigMessage(1 << 20);
  for (int i = 0; i < 8; ++i) ASSERT_TRUE(server->send(chunk));
  loop.runFor(300ms);
  EXPECT_FALSE(server_closed);
  EXPECT_TRUE(server->isOpen());
  EXPECT_GT(server->pendingBytes(), 4u << 20);
  ::close(client);
}

// ---------------------------------------------------------------------------------------------
// The metrics endpoint

// Runs the loop while a request goes out on `fd` and its answer comes back.
std::string exchange(EventLoop& loop, int fd, const std::string& request) {
  ::send(fd, request.data(), request.size(), MSG_NOSIGNAL);
  loop.runFor(100ms);
  return readAll(fd, 100ms);
}

TEST(StreamLimits, MetricsServerCapsConnectionsAndDropsSlowAndOversizedRequests) {
  EventLoop loop;
  MetricsRegistry registry;
  registry.counter("demo_total", "Demo.").inc(7);
  MetricsServerOptions options;
  options.listener.max_connections = 2;
  options.request_timeout = 300ms;
  options.max_request_bytes = 1024;
  auto server = MetricsServer::start(loop, registry, "127.0.0.1:0", options);
  ASSERT_TRUE(server) << server.error().message();
  MetricsServer& s = **server;

  const int idle1 = rawConnect(s.localPort());
  const int idle2 = rawConnect(s.localPort());
  ASSERT_TRUE(runUntil(loop, [&] { return s.openConnections() == 2; }));
  const int third = rawConnect(s.localPort());
  ASSERT_TRUE(runUntil(loop, [&] { return s.rejected("connection_cap") == 1; }));
  EXPECT_TRUE(closedByPeer(third, 200ms));
  // The idle ones are dropped at the request timeout, which frees the places.
  ASSERT_TRUE(runUntil(
      loop, [&] { return s.openConnections() == 0; }, 1000ms));
  EXPECT_EQ(s.rejected("timeout"), 2u);
  EXPECT_TRUE(closedByPeer(idle1, 100ms));
  EXPECT_TRUE(closedByPeer(idle2, 100ms));

  // A trickle does not keep a connection alive: the timeout runs from the accept.
  const int trickle = rawConnect(s.localPort());
  Timer drip(loop, [&] { ::send(trickle, "X", 1, MSG_NOSIGNAL); });
  drip.startPeriodic(50ms);
  ASSERT_TRUE(runUntil(
      loop, [&] { return s.rejected("timeout") == 3; }, 1000ms));
  drip.stop();

  const int big = rawConnect(s.localPort());
  const std::string huge = "GET /metrics HTTP/1.1\r\nX: " + std::string(2000, 'a') + "\r\n\r\n";
  const std::string too_large = exchange(loop, big, huge);
  EXPECT_TRUE(too_large.starts_with("HTTP/1.1 431")) << too_large;
  EXPECT_EQ(s.rejected("header_too_large"), 1u);

  const int body = rawConnect(s.localPort());
  const std::string with_body =
      exchange(loop, body, "POST /metrics HTTP/1.1\r\nContent-Length: 5\r\n\r\nhello");
  EXPECT_TRUE(with_body.starts_with("HTTP/1.1 413")) << with_body;

  const int garbage = rawConnect(s.localPort());
  const std::string bad = exchange(loop, garbage, "\x16\x03\x01 nonsense\r\n\r\n");
  EXPECT_TRUE(bad.starts_with("HTTP/1.1 400")) << bad;

  const int good = rawConnect(s.localPort());
  const std::string ok = exchange(loop, good, "GET /metrics HTTP/1.1\r\nHost: x\r\n\r\n");
  EXPECT_TRUE(ok.starts_with("HTTP/1.1 200")) << ok;
  EXPECT_NE(ok.find("demo_total 7\n"), std::string::npos) << ok;
  EXPECT_NE(ok.find("metawall_metrics_http_rejected_total{reason=\"connection_cap\"} 1\n"),
            std::string::npos)
      << ok;
  EXPECT_NE(ok.find("metawall_metrics_http_rejected_total{reason=\"timeout\"} 3\n"),
            std::string::npos)
      << ok;
  const int head = rawConnect(s.localPort());
  const std::string head_answer = exchange(loop, head, "HEAD /metrics HTTP/1.0\r\n\r\n");
  EXPECT_TRUE(head_answer.starts_with("HTTP/1.1 200")) << head_answer;
  EXPECT_TRUE(head_answer.ends_with("\r\n\r\n")) << head_answer;
  const int post = rawConnect(s.localPort());
  const std::string not_allowed = exchange(loop, post, "DELETE /metrics HTTP/1.1\r\n\r\n");
  EXPECT_TRUE(not_allowed.starts_with("HTTP/1.1 405")) << not_allowed;
  EXPECT_NE(not_allowed.find("Allow: GET, HEAD\r\n"), std::string::npos) << not_allowed;
  for (int fd : {idle1, idle2, third, trickle, big, body, garbage, good, head, post}) ::close(fd);
}

TEST(StreamLimits, MetricsServerOutOfDescriptorsNeitherSpinsNorFloodsTheLog) {
  EventLoop loop;
  MetricsRegistry registry;
  auto server = MetricsServer::start(loop, registry, "127.0.0.1:0");
  ASSERT_TRUE(server) << server.error().message();
  MetricsServer& s = **server;
  const int client = ::socket(AF_INET, SOCK_STREAM | SOCK_CLOEXEC, 0);
  DescriptorsExhausted exhausted;
  ASSERT_GT(exhausted.held(), 0u);
  sockaddr_in in{};
  in.sin_family = AF_INET;
  in.sin_port = htons(s.localPort());
  in.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  ASSERT_EQ(::connect(client, reinterpret_cast<sockaddr*>(&in), sizeof(in)), 0);
  const std::string request = "GET /metrics HTTP/1.1\r\n\r\n";
  ::send(client, request.data(), request.size(), MSG_NOSIGNAL);

  const double cpu_before = cpuSeconds();
  loop.runFor(1s);
  const double cpu = cpuSeconds() - cpu_before;
  EXPECT_LT(cpu, 0.25) << "the loop spins on the failing accept";
  EXPECT_GE(s.rejected("no_descriptors"), 3u);
  EXPECT_LE(s.rejected("no_descriptors"), 20u);

  // Once descriptors are back, the waiting scrape is answered.
  exhausted.release();
  loop.runFor(300ms);
  const std::string answer = readAll(client, 200ms);
  EXPECT_TRUE(answer.starts_with("HTTP/1.1 200")) << answer;
  EXPECT_NE(answer.find("metawall_metrics_http_rejected_total{reason=\"no_descriptors\"}"),
            std::string::npos)
      << answer;
  ::close(client);
}

}  // namespace
}  // namespace metawall::net

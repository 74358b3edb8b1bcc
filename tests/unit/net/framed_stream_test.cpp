#include "metawall/net/framed_stream.h"

#include <gtest/gtest.h>
#include <netinet/in.h>
#include <sys/socket.h>
#include <sys/stat.h>
#include <unistd.h>

#include <fstream>
#include <memory>
#include <string>
#include <vector>

#include <event2/event.h>

#include "metawall/net/udp_socket.h"
#include "metawall/v1/stream.pb.h"
#include "test_util.h"

namespace metawall::net {
namespace {

using namespace std::chrono_literals;
using testing::runUntil;
using testing::TempDir;

v1::StreamMessage grant(uint64_t frame) {
  v1::StreamMessage m;
  m.mutable_grant()->set_frame(frame);
  m.mutable_grant()->set_deadline_us(frame * 1000);
  return m;
}

v1::StreamMessage fragment(uint64_t frame, size_t rgba_bytes) {
  v1::StreamMessage m;
  auto* f = m.mutable_fragment();
  f->set_frame(frame);
  std::string rgba(rgba_bytes, '\0');
  for (size_t i = 0; i < rgba.size(); ++i) rgba[i] = static_cast<char>(i * 31 + frame);
  f->add_runs()->set_rgba(std::move(rgba));
  return m;
}

v1::StreamMessage parse(std::span<const std::byte> bytes) {
  v1::StreamMessage m;
  EXPECT_TRUE(m.ParseFromArray(bytes.data(), static_cast<int>(bytes.size())));
  return m;
}

// A listener that keeps every accepted connection, records what arrives, and optionally echoes.
struct Server {
  EventLoop& loop;
  std::unique_ptr<FramedListener> listener;
  std::vector<std::unique_ptr<FramedConnection>> connections;
  std::vector<v1::StreamMessage> received;
  std::vector<StreamClosed> closed;
  bool echo = false;

  explicit Server(EventLoop& l) : loop(l) {}

  core::Status listen(const std::string& address, FramedOptions options = {}) {
    auto l = FramedListener::listen(
        loop, address,
        [this](std::unique_ptr<FramedConnection> c) {
          FramedConnection* raw = c.get();
          connections.push_back(std::move(c));
          FramedCallbacks cbs;
          cbs.on_message = [this, raw](std::span<const std::byte> bytes) {
            received.push_back(parse(bytes));
            if (echo) raw->sendBytes(bytes);
          };
          cbs.on_closed = [this](const StreamClosed& why) { closed.push_back(why); };
          raw->setCallbacks(std::move(cbs));
        },
        options);
    if (!l) return l.error();
    listener = std::move(l).value();
    return {};
  }
};

// A client side that records messages and the close reason.
struct Client {
  std::vector<v1::StreamMessage> received;
  std::vector<StreamClosed> closed;
  bool connected = false;
  std::unique_ptr<FramedConnection> connection;

  core::Status connect(EventLoop& loop, const std::string& address, FramedOptions options = {}) {
    FramedCallbacks cbs;
    cbs.on_message = [this](std::span<const std::byte> b) { received.push_back(parse(b)); };
    cbs.on_closed = [this](const StreamClosed& why) { closed.push_back(why); };
    cbs.on_connected = [this] { connected = true; };
    auto c = connectFramed(loop, address, std::move(cbs), options);
    if (!c) return c.error();
    connection = std::move(c).value();
    return {};
  }
};

// A raw blocking TCP socket, for peers that break the protocol.
int rawConnect(uint16_t port) {
  const int fd = ::socket(AF_INET, SOCK_STREAM | SOCK_CLOEXEC, 0);
  sockaddr_in in{};
  in.sin_family = AF_INET;
  in.sin_port = htons(port);
  in.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  EXPECT_EQ(::connect(fd, reinterpret_cast<sockaddr*>(&in), sizeof(in)), 0);
  return fd;
}

void rawSend(int fd, const void* data, size_t size) {
  EXPECT_EQ(::send(fd, data, size, MSG_NOSIGNAL), static_cast<ssize_t>(size));
}

TEST(FramedStream, CloseReasonNamesAreTheMetricLabels) {
  // Daemons count closed streams under these labels; dashboards know them by name.
  EXPECT_EQ(closeReasonName(CloseReason::kPeerClosed), "peer_closed");
  EXPECT_EQ(closeReasonName(CloseReason::kTruncated), "truncated");
  EXPECT_EQ(closeReasonName(CloseReason::kFraming), "framing");
  EXPECT_EQ(closeReasonName(CloseReason::kTimeout), "timeout");
  EXPECT_EQ(closeReasonName(CloseReason::kError), "error");
}

TEST(FramedStream, RoundTripsManyMessagesBothWays) {
  EventLoop loop;
  Server server(loop);
  server.echo = true;
  ASSERT_TRUE(server.listen("tcp:127.0.0.1:0"));
  ASSERT_NE(server.listener->localPort(), 0);
  Client client;
  ASSERT_TRUE(client.connect(loop, server.listener->localAddress()));
  constexpr int kMessages = 2000;
  // Queued before the connection is even established.
  for (int i = 1; i <= kMessages; ++i) {
    ASSERT_TRUE(client.connection->send(i % 2 ? grant(i) : fragment(i, i % 300)));
  }
  EXPECT_TRUE(runUntil(loop, [&] { return client.received.size() == kMessages; }));
  EXPECT_TRUE(client.connected);
  ASSERT_EQ(server.received.size(), static_cast<size_t>(kMessages));
  ASSERT_EQ(client.received.size(), static_cast<size_t>(kMessages));
  for (int i = 1; i <= kMessages; ++i) {
    const auto expected = (i % 2 ? grant(i) : fragment(i, i % 300)).SerializeAsString();
    EXPECT_EQ(server.received[i - 1].SerializeAsString(), expected) << i;
    EXPECT_EQ(client.received[i - 1].SerializeAsString(), expected) << i;
  }
  EXPECT_EQ(client.connection->stats().messages_sent, static_cast<uint64_t>(kMessages));
  EXPECT_EQ(client.connection->stats().messages_received, static_cast<uint64_t>(kMessages));
  EXPECT_TRUE(client.closed.empty());
  EXPECT_TRUE(server.closed.empty());
}

TEST(FramedStream, DeliversTenMebibyteMessageSplitAcrossReads) {
  EventLoop loop;
  Server server(loop);
  server.echo = true;
  ASSERT_TRUE(server.listen("tcp:127.0.0.1:0"));
  Client client;
  ASSERT_TRUE(client.connect(loop, server.listener->localAddress()));
  const auto big = fragment(7, 10u << 20);
  ASSERT_TRUE(client.connection->send(big));
  ASSERT_TRUE(client.connection->send(grant(8)));  // right behind it
  EXPECT_TRUE(runUntil(
      loop, [&] { return client.received.size() == 2; }, 4000ms));
  ASSERT_EQ(client.received.size(), 2u);
  EXPECT_EQ(client.received[0].fragment().runs(0).rgba(), big.fragment().runs(0).rgba());
  EXPECT_EQ(client.received[1].grant().frame(), 8u);
  EXPECT_EQ(server.received.size(), 2u);
}

TEST(FramedStream, SendSharedWritesWithoutCopyAndLetsGoOfTheOwnerOnceWritten) {
  EventLoop loop;
  Server server(loop);
  ASSERT_TRUE(server.listen("tcp:127.0.0.1:0"));
  Client client;
  ASSERT_TRUE(client.connect(loop, server.listener->localAddress()));
  // 1 MiB: more than one write, so the buffer refers to the bytes across several passes.
  auto bytes = std::make_shared<const std::string>(fragment(3, 1u << 20).SerializeAsString());
  ASSERT_TRUE(
      client.connection->sendShared(std::as_bytes(std::span(bytes->data(), bytes->size())), bytes));
  EXPECT_GT(bytes.use_count(), 1);  // held by the output buffer
  EXPECT_TRUE(runUntil(
      loop, [&] { return server.received.size() == 1; }, 4000ms));
  ASSERT_EQ(server.received.size(), 1u);
  EXPECT_EQ(server.received[0].SerializeAsString(), *bytes);
  EXPECT_TRUE(runUntil(loop, [&] { return bytes.use_count() == 1; }));
}

TEST(FramedStream, ClosingAConnectionReleasesSharedBytesNotYetWritten) {
  EventLoop loop;
  Server server(loop);
  ASSERT_TRUE(server.listen("tcp:127.0.0.1:0"));
  Client client;
  ASSERT_TRUE(client.connect(loop, server.listener->localAddress()));
  auto bytes = std::make_shared<const std::string>(64u << 20, 'x');
  ASSERT_TRUE(
      client.connection->sendShared(std::as_bytes(std::span(bytes->data(), bytes->size())), bytes));
  loop.runFor(std::chrono::milliseconds(5));
  client.connection.reset();
  // libevent frees the bufferevent, and with it the buffer's reference, on its next pass.
  EXPECT_TRUE(runUntil(loop, [&] { return bytes.use_count() == 1; }));
}

// A client connected to a server whose accepted side (`answer`, from which the tests send) has
// write_at_once set as asked.
struct AnsweringPair {
  EventLoop loop;
  Server server{loop};
  Client client;
  FramedConnection* answer = nullptr;

  bool start(bool write_at_once) {
    FramedOptions options;
    options.write_at_once = write_at_once;
    if (!server.listen("tcp:127.0.0.1:0", options) ||
        !client.connect(loop, server.listener->localAddress()) ||
        !runUntil(loop, [&] { return client.connected && server.connections.size() == 1; })) {
      return false;
    }
    answer = server.connections[0].get();
    return true;
  }
};

TEST(FramedStream, WriteAtOnceWritesAnIdleConnectionsFrameBeforeSendReturns) {
  for (const bool at_once : {true, false}) {
    SCOPED_TRACE(at_once ? "write_at_once" : "queued");
    AnsweringPair pair;
    ASSERT_TRUE(pair.start(at_once));
    auto& [loop, server, client, answer_ptr] = pair;
    FramedConnection& answer = *answer_ptr;
    auto bytes = std::make_shared<const std::string>(grant(7).SerializeAsString());
    ASSERT_TRUE(answer.sendShared(std::as_bytes(std::span(bytes->data(), bytes->size())), bytes));
    // In the socket already, owner let go of; or queued until the loop's next pass.
    EXPECT_EQ(answer.pendingBytes(), at_once ? 0u : bytes->size() + 4);
    EXPECT_EQ(bytes.use_count(), at_once ? 1 : 2);
    EXPECT_EQ(answer.stats().bytes_sent, bytes->size() + 4);
    ASSERT_TRUE(runUntil(loop, [&] { return client.received.size() == 1; }));
    EXPECT_EQ(client.received[0].grant().frame(), 7u);
  }
}

TEST(FramedStream, WriteAtOnceQueuesWhatTheSocketDidNotTakeAndKeepsTheOrder) {
  AnsweringPair pair;
  ASSERT_TRUE(pair.start(true));
  auto& [loop, server, client, answer_ptr] = pair;
  FramedConnection& answer = *answer_ptr;
  // 32 MiB: more than the socket buffers of both ends take at once.
  auto big = std::make_shared<const std::string>(fragment(1, 32u << 20).SerializeAsString());
  ASSERT_TRUE(answer.sendShared(std::as_bytes(std::span(big->data(), big->size())), big));
  const size_t queued = answer.pendingBytes();
  EXPECT_GT(queued, 0u);
  EXPECT_LT(queued, big->size() + 4);  // part of it went out at once
  EXPECT_EQ(big.use_count(), 2);       // the rest refers to the owner's bytes
  // Behind a queue the next frame waits its turn, whole.
  const std::string small = grant(2).SerializeAsString();
  ASSERT_TRUE(answer.sendBytes(std::as_bytes(std::span(small.data(), small.size()))));
  EXPECT_EQ(answer.pendingBytes(), queued + small.size() + 4);
  ASSERT_TRUE(runUntil(
      loop, [&] { return client.received.size() == 2; }, 10000ms));
  EXPECT_EQ(client.received[0].SerializeAsString(), *big);
  EXPECT_EQ(client.received[1].grant().frame(), 2u);
  EXPECT_EQ(big.use_count(), 1);
  EXPECT_EQ(answer.stats().bytes_sent, big->size() + small.size() + 8);
}

TEST(FramedStream, WriteAtOnceToAPeerThatIsGoneReportsTheCloseAsAQueuedWriteWould) {
  AnsweringPair pair;
  ASSERT_TRUE(pair.start(true));
  auto& [loop, server, client, answer_ptr] = pair;
  client.connection.reset();
  const std::string bytes = grant(3).SerializeAsString();
  // The first write may still go out (the peer answers it with a reset); later ones fail, are
  // queued, and the bufferevent's write reports the error.
  for (int i = 0; i < 3; ++i) {
    answer_ptr->sendBytes(std::as_bytes(std::span(bytes.data(), bytes.size())));
    loop.runFor(2ms);
  }
  EXPECT_TRUE(runUntil(loop, [&] { return server.closed.size() == 1; }));
}

// stated's situation: a loop with a UDP socket and a framed listener of some priority, a client
// connected to the listener, and a socket to send datagrams from. `order` records what the loop
// served, "datagram" or "query"; the hooks run after each is recorded.
struct PriorityRig {
  EventLoop loop;
  std::vector<std::string> order;
  std::vector<std::unique_ptr<FramedConnection>> kept;  // accepted connections, by id
  std::function<void(uint64_t id)> on_query = [](uint64_t) {};
  std::function<void()> on_datagram = [] {};
  std::unique_ptr<UdpSocket> udp;
  std::unique_ptr<FramedListener> listener;
  int tcp = -1;
  int out = ::socket(AF_INET, SOCK_DGRAM | SOCK_CLOEXEC, 0);

  ~PriorityRig() {
    ::close(out);
    if (tcp >= 0) ::close(tcp);
  }
  // Binds, listens, connects and lets the connection start reading; false if any of it fails.
  bool start(Priority priority) {
    auto u = UdpSocket::bind(loop, "127.0.0.1:0", [this](const Datagram&) {
      order.push_back("datagram");
      on_datagram();
    });
    if (!u) return false;
    udp = std::move(*u);
    FramedOptions options;
    options.priority = priority;
    auto l = FramedListener::listen(
        loop, "tcp:127.0.0.1:0",
        [this](std::unique_ptr<FramedConnection> c) {
          const uint64_t id = kept.size();
          c->setCallbacks(FramedCallbacks{
              .on_message =
                  [this, id](std::span<const std::byte>) {
                    order.push_back("query");
                    on_query(id);
                  },
              .on_closed = {},
              .on_connected = {},
              .on_drained = {},
          });
          kept.push_back(std::move(c));
        },
        options);
    if (!l) return false;
    listener = std::move(*l);
    tcp = rawConnect(listener->localPort());
    if (!runUntil(loop, [&] { return listener->accepted() == 1; })) return false;
    loop.runFor(std::chrono::milliseconds(5));  // the connection reads from here on
    return true;
  }
  bool sendDatagram() {
    sockaddr_in to{};
    to.sin_family = AF_INET;
    to.sin_port = htons(udp->localPort());
    to.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
    return ::sendto(out, "x", 1, 0, reinterpret_cast<sockaddr*>(&to), sizeof(to)) == 1;
  }
  // `n` requests (grants), pipelined in one send.
  void sendRequests(int n) {
    const std::string body = grant(1).SerializeAsString();
    std::string frames;
    for (int i = 0; i < n; ++i) {
      frames += static_cast<char>(body.size());
      frames += std::string(3, '\0');
      frames += body;
    }
    rawSend(tcp, frames.data(), frames.size());
  }
};

TEST(FramedStream, HighPriorityStreamIsServedBeforeDatagramsThatWereReadyFirst) {
  // stated's case: a datagram is waiting (normal priority) when a query arrives on a
  // high-priority stream. Without priorities the loop serves them in the order they became
  // ready, the datagram first; with them the query goes first.
  for (const Priority priority : {Priority::kNormal, Priority::kHigh}) {
    PriorityRig rig;
    ASSERT_TRUE(rig.start(priority));
    ASSERT_TRUE(rig.sendDatagram());
    rig.sendRequests(1);
    ::usleep(20000);  // both are in the kernel's queues, the datagram first
    while (rig.order.size() < 2) {
      event_base_loop(rig.loop.base(), EVLOOP_ONCE | EVLOOP_NONBLOCK);
    }
    EXPECT_EQ(rig.order[0], priority == Priority::kHigh ? "query" : "datagram")
        << "priority " << static_cast<int>(priority);
  }
}

TEST(FramedStream, PriorityBudgetLetsDatagramsInBetweenAFloodOfHighPriorityMessages) {
  // A client pipelines 100 requests on a high-priority stream while a datagram waits. Without a
  // budget all 100 are served in one go before the datagram; with a budget of 4 the datagram
  // gets its turn after at most 4, and every request is still served.
  for (const bool with_budget : {false, true}) {
    PriorityRig rig;
    PriorityBudget budget(rig.loop, 4, [&](uint64_t id) {
      return id < rig.kept.size() ? rig.kept[id].get() : nullptr;
    });
    rig.on_datagram = [&] { budget.normalWorkRan(); };
    rig.on_query = [&](uint64_t id) {
      if (with_budget) budget.served(id);
    };
    ASSERT_TRUE(rig.start(Priority::kHigh));
    ASSERT_TRUE(rig.sendDatagram());
    rig.sendRequests(100);
    ::usleep(20000);
    ASSERT_TRUE(runUntil(rig.loop, [&] { return rig.order.size() == 101; }));
    const auto datagram_at =
        std::find(rig.order.begin(), rig.order.end(), "datagram") - rig.order.begin();
    if (with_budget) {
      EXPECT_LE(datagram_at, 4) << "served after " << datagram_at << " queries";
      EXPECT_GE(budget.pauses(), 1u);
    } else {
      EXPECT_EQ(datagram_at, 100);
    }
  }
}

TEST(FramedStream, ZeroLengthFrameIsAnEmptyMessage) {
  EventLoop loop;
  Server server(loop);
  ASSERT_TRUE(server.listen("tcp:127.0.0.1:0"));
  Client client;
  ASSERT_TRUE(client.connect(loop, server.listener->localAddress()));
  ASSERT_TRUE(client.connection->send(v1::StreamMessage()));  // serializes to 0 bytes
  ASSERT_TRUE(client.connection->send(grant(1)));
  EXPECT_TRUE(runUntil(loop, [&] { return server.received.size() == 2; }));
  EXPECT_EQ(server.received[0].message_case(), v1::StreamMessage::MESSAGE_NOT_SET);
  EXPECT_EQ(server.received[1].grant().frame(), 1u);
  EXPECT_TRUE(server.closed.empty());
}

TEST(FramedStream, OversizedLengthPrefixClosesStreamAndListenerKeepsAccepting) {
  EventLoop loop;
  Server server(loop);
  FramedOptions options;
  options.max_message_bytes = 1 << 20;
  ASSERT_TRUE(server.listen("tcp:127.0.0.1:0", options));
  const int fd = rawConnect(server.listener->localPort());
  const uint32_t too_big = (1u << 20) + 1;  // little-endian on the wire, as on x86
  const uint8_t prefix[4] = {static_cast<uint8_t>(too_big), static_cast<uint8_t>(too_big >> 8),
                             static_cast<uint8_t>(too_big >> 16),
                             static_cast<uint8_t>(too_big >> 24)};
  rawSend(fd, prefix, sizeof(prefix));
  EXPECT_TRUE(runUntil(loop, [&] { return server.closed.size() == 1; }));
  ASSERT_EQ(server.closed.size(), 1u);
  EXPECT_EQ(server.closed[0].reason, CloseReason::kFraming);
  EXPECT_NE(server.closed[0].detail.find("1048577"), std::string::npos) << server.closed[0].detail;
  EXPECT_NE(server.closed[0].detail.find("limit"), std::string::npos) << server.closed[0].detail;
  EXPECT_FALSE(server.connections[0]->isOpen());
  // The offender sees the stream end.
  char byte = 0;
  EXPECT_EQ(::recv(fd, &byte, 1, 0), 0);
  ::close(fd);

  Client good;
  ASSERT_TRUE(good.connect(loop, server.listener->localAddress(), options));
  ASSERT_TRUE(good.connection->send(grant(5)));
  EXPECT_TRUE(runUntil(loop, [&] { return server.received.size() == 1; }));
  EXPECT_EQ(server.received[0].grant().frame(), 5u);
  EXPECT_EQ(server.listener->accepted(), 2u);
}

TEST(FramedStream, GarbageBytesCloseTheStream) {
  EventLoop loop;
  Server server(loop);
  ASSERT_TRUE(server.listen("tcp:127.0.0.1:0"));
  const int fd = rawConnect(server.listener->localPort());
  const std::string http = "GET /metrics HTTP/1.1\r\nHost: x\r\n\r\n";
  rawSend(fd, http.data(), http.size());
  EXPECT_TRUE(runUntil(loop, [&] { return server.closed.size() == 1; }));
  ASSERT_EQ(server.closed.size(), 1u);
  EXPECT_EQ(server.closed[0].reason, CloseReason::kFraming) << server.closed[0].detail;
  EXPECT_TRUE(server.received.empty());
  ::close(fd);
}

TEST(FramedStream, CallerClosesStreamWhosePayloadDoesNotParse) {
  EventLoop loop;
  std::unique_ptr<FramedConnection> accepted;
  int bad = 0;
  auto listener =
      FramedListener::listen(loop, "tcp:127.0.0.1:0", [&](std::unique_ptr<FramedConnection> c) {
        accepted = std::move(c);
        FramedCallbacks cbs;
        cbs.on_message = [&](std::span<const std::byte> b) {
          v1::StreamMessage m;
          if (!m.ParseFromArray(b.data(), static_cast<int>(b.size()))) {
            ++bad;
            accepted->close("bad message");
          }
        };
        accepted->setCallbacks(std::move(cbs));
      });
  ASSERT_TRUE(listener);
  const int fd = rawConnect((*listener)->localPort());
  const uint8_t frame[] = {3, 0, 0, 0, 0xff, 0xff, 0xff};  // a valid prefix, invalid protobuf
  rawSend(fd, frame, sizeof(frame));
  EXPECT_TRUE(runUntil(loop, [&] { return bad == 1; }));
  EXPECT_FALSE(accepted->isOpen());
  ::close(fd);
}

TEST(FramedStream, PeerDisconnectingMidMessageIsReported) {
  EventLoop loop;
  Server server(loop);
  ASSERT_TRUE(server.listen("tcp:127.0.0.1:0"));
  const int fd = rawConnect(server.listener->localPort());
  const uint8_t partial[] = {100, 0, 0, 0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10};
  rawSend(fd, partial, sizeof(partial));
  ::close(fd);
  EXPECT_TRUE(runUntil(loop, [&] { return server.closed.size() == 1; }));
  ASSERT_EQ(server.closed.size(), 1u);
  EXPECT_EQ(server.closed[0].reason, CloseReason::kTruncated);
  EXPECT_NE(server.closed[0].detail.find("middle of a frame (14 of 104 bytes)"), std::string::npos)
      << server.closed[0].detail;
  EXPECT_TRUE(server.received.empty());
}

TEST(FramedStream, OrderlyCloseIsReportedToThePeer) {
  EventLoop loop;
  Server server(loop);
  ASSERT_TRUE(server.listen("tcp:127.0.0.1:0"));
  Client client;
  ASSERT_TRUE(client.connect(loop, server.listener->localAddress()));
  ASSERT_TRUE(runUntil(loop, [&] { return client.connected && !server.connections.empty(); }));
  client.connection->close("done");
  EXPECT_FALSE(client.connection->send(grant(1)));
  EXPECT_TRUE(runUntil(loop, [&] { return server.closed.size() == 1; }));
  EXPECT_EQ(server.closed[0].reason, CloseReason::kPeerClosed);
  EXPECT_EQ(server.closed[0].detail, "peer closed the stream");
  EXPECT_TRUE(client.closed.empty());  // close() does not call on_closed
}

TEST(FramedStream, ConnectToPortWithoutListenerFailsWithReason) {
  EventLoop loop;
  uint16_t port = 0;
  {
    Server probe(loop);
    ASSERT_TRUE(probe.listen("tcp:127.0.0.1:0"));
    port = probe.listener->localPort();
  }  // closed again: nothing listens on `port` now
  Client client;
  ASSERT_TRUE(client.connect(loop, "127.0.0.1:" + std::to_string(port)));
  EXPECT_TRUE(client.closed.empty());  // never from inside connectFramed
  EXPECT_TRUE(runUntil(loop, [&] { return client.closed.size() == 1; }));
  EXPECT_EQ(client.closed[0].reason, CloseReason::kError);
  EXPECT_NE(client.closed[0].detail.find("refused"), std::string::npos) << client.closed[0].detail;
  EXPECT_FALSE(client.connected);
  EXPECT_FALSE(client.connection->isOpen());
}

TEST(FramedStream, RoundTripsOverUnixSocketAndRemovesItsFile) {
  TempDir dir;
  const std::string path = dir.file("stated.sock");
  EventLoop loop;
  {
    Server server(loop);
    server.echo = true;
    ASSERT_TRUE(server.listen("unix:" + path));
    EXPECT_EQ(server.listener->localAddress(), "unix:" + path);
    EXPECT_EQ(server.listener->localPort(), 0);
    Client client;
    ASSERT_TRUE(client.connect(loop, "unix:" + path));
    for (int i = 1; i <= 100; ++i) ASSERT_TRUE(client.connection->send(grant(i)));
    EXPECT_TRUE(runUntil(loop, [&] { return client.received.size() == 100; }));
    EXPECT_TRUE(client.connected);
    EXPECT_EQ(client.received.back().grant().frame(), 100u);
  }
  struct stat st {};
  EXPECT_NE(lstat(path.c_str(), &st), 0) << "socket file left behind";
}

TEST(FramedStream, ReplacesStaleUnixSocketButRefusesLiveOneOrRegularFile) {
  TempDir dir;
  const std::string path = dir.file("s.sock");
  // A stale socket: bound, then its owner died without unlinking.
  {
    const int fd = ::socket(AF_UNIX, SOCK_STREAM, 0);
    auto addr = unixSocketAddress(path);
    ASSERT_EQ(::bind(fd, addr->get(), addr->length()), 0);
    ::close(fd);
  }
  EventLoop loop;
  Server first(loop);
  ASSERT_TRUE(first.listen("unix:" + path));
  Server second(loop);
  auto live = second.listen("unix:" + path);
  ASSERT_FALSE(live);
  EXPECT_NE(live.error().message().find("another process"), std::string::npos);

  const std::string regular = dir.file("not-a-socket");
  std::ofstream(regular) << "keep me";
  Server third(loop);
  EXPECT_FALSE(third.listen("unix:" + regular));
  struct stat st {};
  EXPECT_EQ(stat(regular.c_str(), &st), 0);
}

TEST(FramedStream, RoundTripsOverIpv6Loopback) {
  EventLoop loop;
  Server server(loop);
  server.echo = true;
  if (auto s = server.listen("tcp:[::1]:0"); !s) GTEST_SKIP() << s.error().message();
  EXPECT_EQ(server.listener->localAddress(),
            "tcp:[::1]:" + std::to_string(server.listener->localPort()));
  Client client;
  ASSERT_TRUE(client.connect(loop, server.listener->localAddress()));
  ASSERT_TRUE(client.connection->send(grant(3)));
  EXPECT_TRUE(runUntil(loop, [&] { return client.received.size() == 1; }));
}

TEST(FramedStream, BackpressureAccountsPendingBytesAndReportsDrain) {
  EventLoop loop;
  Server server(loop);
  ASSERT_TRUE(server.listen("tcp:127.0.0.1:0"));
  FramedOptions options;
  options.high_water_bytes = 4u << 20;
  bool drained = false;
  FramedCallbacks cbs;
  bool connected = false;
  cbs.on_connected = [&] { connected = true; };
  cbs.on_drained = [&] { drained = true; };
  auto c = connectFramed(loop, server.listener->localAddress(), std::move(cbs), options);
  ASSERT_TRUE(c);
  FramedConnection& client = **c;
  ASSERT_TRUE(runUntil(loop, [&] { return connected && !server.connections.empty(); }));
  server.connections[0]->pauseReading();  // the compositor stops reading

  // Queue until the backlog is above the mark although the kernel buffers take their share,
  // then some more, as the kernel may still grow its buffers a little.
  const auto chunk = fragment(1, 1u << 20);
  const size_t frame_bytes = chunk.ByteSizeLong() + kFrameHeaderBytes;
  int sent = 0;
  int extra = 4;
  for (; sent < 64 && extra > 0; ++sent) {
    ASSERT_TRUE(client.send(chunk));
    loop.runFor(2ms);  // let it write what the socket takes
    if (client.aboveHighWater()) --extra;
  }
  ASSERT_TRUE(client.aboveHighWater()) << "the kernel took everything";
  EXPECT_GT(client.pendingBytes(), options.high_water_bytes);
  EXPECT_LE(client.pendingBytes(), static_cast<size_t>(sent) * frame_bytes);
  EXPECT_EQ(client.stats().bytes_sent, static_cast<uint64_t>(sent) * frame_bytes);
  loop.runFor(30ms);
  EXPECT_TRUE(client.aboveHighWater()) << "nobody reads, so the backlog stays";
  EXPECT_FALSE(drained);

  server.connections[0]->resumeReading();
  EXPECT_TRUE(runUntil(loop, [&] { return server.received.size() == static_cast<size_t>(sent); }));
  EXPECT_TRUE(drained);
  EXPECT_EQ(client.pendingBytes(), 0u);
  EXPECT_FALSE(client.aboveHighWater());
}

TEST(FramedStream, RefusesToSendMessageOverTheLimit) {
  EventLoop loop;
  Server server(loop);
  ASSERT_TRUE(server.listen("tcp:127.0.0.1:0"));
  FramedOptions options;
  options.max_message_bytes = 1000;
  Client client;
  ASSERT_TRUE(client.connect(loop, server.listener->localAddress(), options));
  EXPECT_FALSE(client.connection->send(fragment(1, 2000)));
  EXPECT_EQ(client.connection->pendingBytes(), 0u);
  EXPECT_TRUE(client.connection->send(fragment(1, 10)));
}

TEST(FramedStream, ConnectionMayBeDestroyedFromItsOwnCallbacks) {
  EventLoop loop;
  Server server(loop);
  server.echo = true;
  ASSERT_TRUE(server.listen("tcp:127.0.0.1:0"));
  std::unique_ptr<FramedConnection> c;
  int messages = 0;
  FramedCallbacks cbs;
  cbs.on_message = [&](std::span<const std::byte>) {
    ++messages;
    c.reset();  // with more frames still buffered behind this one
  };
  auto made = connectFramed(loop, server.listener->localAddress(), std::move(cbs));
  ASSERT_TRUE(made);
  c = std::move(made).value();
  for (int i = 0; i < 10; ++i) c->send(grant(i));
  EXPECT_TRUE(runUntil(loop, [&] { return c == nullptr; }));
  loop.runFor(10ms);
  EXPECT_EQ(messages, 1);
}

TEST(FramedStream, ReconnectorReconnectsAfterListenerRestartsOnSamePort) {
  EventLoop loop;
  auto server = std::make_unique<Server>(loop);
  server->echo = true;
  ASSERT_TRUE(server->listen("tcp:127.0.0.1:0"));
  const std::string address = server->listener->localAddress();

  int connected = 0;
  std::vector<StreamClosed> lost;
  std::vector<uint64_t> echoed;
  Reconnector* self = nullptr;
  FramedCallbacks cbs;
  cbs.on_connected = [&] {
    ++connected;
    self->send(grant(100 + connected));  // e.g. Hello after every (re)connect
  };
  cbs.on_closed = [&](const StreamClosed& why) { lost.push_back(why); };
  cbs.on_message = [&](std::span<const std::byte> b) {
    echoed.push_back(parse(b).grant().frame());
  };
  auto r = Reconnector::create(loop, address, std::move(cbs));
  ASSERT_TRUE(r) << r.error().message();
  self = r->get();
  EXPECT_EQ((*r)->connection(), nullptr);
  EXPECT_TRUE(runUntil(loop, [&] { return echoed.size() == 1; }));
  EXPECT_TRUE((*r)->isConnected());

  server.reset();  // the compositor goes away, with its connections
  EXPECT_TRUE(runUntil(loop, [&] { return lost.size() == 1; }));
  EXPECT_FALSE((*r)->isConnected());
  EXPECT_FALSE((*r)->send(grant(1)));
  loop.runFor(120ms);  // a few failed attempts against the closed port

  server = std::make_unique<Server>(loop);  // restarted on the same port
  server->echo = true;
  ASSERT_TRUE(server->listen(address)) << address;
  EXPECT_TRUE(runUntil(
      loop, [&] { return echoed.size() == 2; }, 4000ms));
  EXPECT_EQ(connected, 2);
  EXPECT_EQ((*r)->connects(), 2u);
  EXPECT_EQ(echoed, (std::vector<uint64_t>{101, 102}));
  EXPECT_EQ(lost[0].reason, CloseReason::kPeerClosed) << lost[0].detail;
  EXPECT_NE(lost[0].detail.find("peer closed"), std::string::npos) << lost[0].detail;
}

TEST(FramedStream, ReconnectorBacksOffExponentiallyUpToTheMaximum) {
  EventLoop loop;
  uint16_t port = 0;
  {
    Server probe(loop);
    ASSERT_TRUE(probe.listen("tcp:127.0.0.1:0"));
    port = probe.listener->localPort();
  }
  ReconnectOptions options;
  options.initial_delay = 5ms;
  options.max_delay = 40ms;
  auto r = Reconnector::create(loop, "tcp:127.0.0.1:" + std::to_string(port), {}, options);
  ASSERT_TRUE(r);
  EXPECT_EQ((*r)->nextDelay(), 5ms);
  EXPECT_TRUE(runUntil(loop, [&] { return (*r)->nextDelay() == 40ms; }));
  loop.runFor(100ms);
  EXPECT_EQ((*r)->nextDelay(), 40ms);
  EXPECT_EQ((*r)->connects(), 0u);
  EXPECT_FALSE(Reconnector::create(loop, "tcp:nope", {}));
}

TEST(FramedStream, ReconnectorDropsAStreamItsOwnerRefusesAndDialsAgainAfterTheBackoff) {
  EventLoop loop;
  Server server(loop);
  server.echo = true;
  ASSERT_TRUE(server.listen("tcp:127.0.0.1:0"));
  ReconnectOptions options;
  options.initial_delay = 20ms;
  Reconnector* self = nullptr;
  int connected = 0, lost = 0;
  std::vector<int64_t> connected_at;
  FramedCallbacks cbs;
  cbs.on_connected = [&] {
    ++connected;
    connected_at.push_back(nowUs());
    self->send(grant(1));
  };
  cbs.on_closed = [&](const StreamClosed&) { ++lost; };
  // The owner refuses the peer's answer, from inside the stream's own callback.
  cbs.on_message = [&](std::span<const std::byte>) { self->reconnect("refused"); };
  auto r = Reconnector::create(loop, server.listener->localAddress(), std::move(cbs), options);
  ASSERT_TRUE(r);
  self = r->get();
  ASSERT_TRUE(runUntil(loop, [&] { return connected == 1 && !(*r)->isConnected(); }));
  EXPECT_EQ((*r)->connection(), nullptr);
  EXPECT_FALSE((*r)->send(grant(2)));
  (*r)->reconnect("again");  // nothing to drop: the retry already due stays as it is
  EXPECT_TRUE(runUntil(loop, [&] { return connected == 3; }));
  EXPECT_EQ(lost, 0);  // the owner dropped it: not a loss to report
  // Each drop waits out the backoff, which grows as after failed attempts.
  ASSERT_EQ(connected_at.size(), 3u);
  EXPECT_GE(connected_at[1] - connected_at[0], 15'000);  // 20 ms, less the jitter
  EXPECT_GE(connected_at[2] - connected_at[1], 30'000);  // 40 ms, less the jitter
}

}  // namespace
}  // namespace metawall::net

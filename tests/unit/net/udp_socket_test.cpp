#include "metawall/net/udp_socket.h"

#include <event2/event.h>
#include <gtest/gtest.h>
#include <sys/socket.h>
#include <unistd.h>

#include <atomic>
#include <cstring>
#include <thread>
#include <vector>

#include "test_util.h"

namespace metawall::net {
namespace {

using namespace std::chrono_literals;
using testing::runUntil;

// A plain blocking UDP socket for the sending side, as a handheld would have.
class RawUdp {
 public:
  explicit RawUdp(int family) : fd_(::socket(family, SOCK_DGRAM | SOCK_CLOEXEC, 0)) {}
  ~RawUdp() { ::close(fd_); }
  bool sendTo(const void* data, size_t size, const SocketAddress& to) {
    return ::sendto(fd_, data, size, 0, to.get(), to.length()) == static_cast<ssize_t>(size);
  }
  int fd() const { return fd_; }

 private:
  int fd_;
};

TEST(UdpSocket, BurstOfTenThousandDatagramsFromAnotherThreadAllArriveInBatches) {
  EventLoop loop;
  constexpr uint32_t kCount = 10'000;
  std::atomic<uint32_t> received{0};
  std::vector<uint8_t> seen(kCount, 0);
  bool corrupt = false;
  auto socket = UdpSocket::bind(loop, "127.0.0.1:0", [&](const Datagram& d) {
    uint32_t seq = 0;
    if (d.truncated || d.data.size() != 64) {
      corrupt = true;
      return;
    }
    std::memcpy(&seq, d.data.data(), sizeof(seq));
    if (seq >= kCount || seen[seq]++ != 0) corrupt = true;
    received.fetch_add(1, std::memory_order_relaxed);
  });
  ASSERT_TRUE(socket) << socket.error().message();
  ASSERT_NE((*socket)->localPort(), 0);
  auto to = resolveHost("127.0.0.1", (*socket)->localPort());
  ASSERT_TRUE(to);

  std::thread sender([&] {
    RawUdp raw(AF_INET);
    uint8_t payload[64] = {};
    for (uint32_t seq = 0; seq < kCount; ++seq) {
      // The kernel drops UDP silently when the receive buffer is full, and an unprivileged
      // process may only get net.core.rmem_max of it: keep at most 1000 in flight, which is
      // still a burst far larger than one recvmmsg batch.
      while (seq - received.load(std::memory_order_relaxed) > 1000) std::this_thread::yield();
      std::memcpy(payload, &seq, sizeof(seq));
      raw.sendTo(payload, sizeof(payload), *to);
    }
  });
  const bool all = runUntil(
      loop, [&] { return received.load() == kCount; }, 4000ms);
  sender.join();
  EXPECT_TRUE(all) << received.load() << " of " << kCount;
  EXPECT_FALSE(corrupt);
  const auto& stats = (*socket)->stats();
  EXPECT_EQ(stats.datagrams, kCount);
  EXPECT_GT(stats.largest_batch, 1u) << "recvmmsg never returned more than one datagram";
  EXPECT_LT(stats.batches, kCount);
}

TEST(UdpSocket, OneWakeupDrainsAtMostItsBatchesAndTheRestComesOnLaterPasses) {
  EventLoop loop;
  size_t got = 0;
  UdpOptions options;
  options.batch_size = 4;
  options.max_batches_per_wakeup = 2;
  auto socket = UdpSocket::bind(
      loop, "127.0.0.1:0", [&](const Datagram&) { ++got; }, options);
  ASSERT_TRUE(socket);
  auto to = resolveHost("127.0.0.1", (*socket)->localPort());
  RawUdp raw(AF_INET);
  for (int i = 0; i < 40; ++i) ASSERT_TRUE(raw.sendTo("d", 1, *to));
  ::usleep(20000);
  event_base_loop(loop.base(), EVLOOP_ONCE | EVLOOP_NONBLOCK);
  EXPECT_EQ(got, 8u);  // 2 batches of 4
  EXPECT_TRUE(runUntil(loop, [&] { return got == 40; }));
  EXPECT_EQ(got, 40u);
}

TEST(UdpSocket, OversizedDatagramIsDeliveredCutAndFlaggedTruncated) {
  EventLoop loop;
  std::vector<std::pair<size_t, size_t>> got;  // (delivered bytes, original size)
  std::vector<bool> truncated;
  UdpOptions options;
  options.max_datagram_bytes = 512;
  auto socket = UdpSocket::bind(
      loop, "127.0.0.1:0",
      [&](const Datagram& d) {
        got.emplace_back(d.data.size(), d.original_size);
        truncated.push_back(d.truncated);
      },
      options);
  ASSERT_TRUE(socket);
  auto to = resolveHost("127.0.0.1", (*socket)->localPort());
  RawUdp raw(AF_INET);
  std::vector<uint8_t> big(1500, 0xab);
  ASSERT_TRUE(raw.sendTo(big.data(), big.size(), *to));
  ASSERT_TRUE(raw.sendTo(big.data(), 512, *to));  // exactly fits
  EXPECT_TRUE(runUntil(loop, [&] { return got.size() == 2; }));
  ASSERT_EQ(got.size(), 2u);
  EXPECT_EQ(got[0], (std::pair<size_t, size_t>{512, 1500}));
  EXPECT_TRUE(truncated[0]);
  EXPECT_EQ(got[1], (std::pair<size_t, size_t>{512, 512}));
  EXPECT_FALSE(truncated[1]);
  EXPECT_EQ((*socket)->stats().truncated, 1u);
}

TEST(UdpSocket, SendToReachesPeerAndReportsSourceOverIpv6) {
  EventLoop loop;
  std::string payload;
  std::string source;
  auto a = UdpSocket::bind(loop, "[::1]:0", [&](const Datagram& d) {
    payload.assign(reinterpret_cast<const char*>(d.data.data()), d.data.size());
    source = d.source.toString();
  });
  if (!a) GTEST_SKIP() << "no IPv6 loopback: " << a.error().message();
  auto b = UdpSocket::bind(loop, "[::1]:0", [](const Datagram&) {});
  ASSERT_TRUE(b);
  const std::string hello = "hello";
  auto s = (*b)->sendTo(std::as_bytes(std::span(hello)), (*a)->localAddress());
  ASSERT_TRUE(s) << s.error().message();
  EXPECT_TRUE(runUntil(loop, [&] { return !payload.empty(); }));
  EXPECT_EQ(payload, "hello");
  EXPECT_EQ(source, "[::1]:" + std::to_string((*b)->localPort()));
}

TEST(UdpSocket, BindErrorNamesTheAddress) {
  EventLoop loop;
  auto first = UdpSocket::bind(loop, "127.0.0.1:0", [](const Datagram&) {});
  ASSERT_TRUE(first);
  const std::string taken = "127.0.0.1:" + std::to_string((*first)->localPort());
  auto second = UdpSocket::bind(loop, taken, [](const Datagram&) {});
  ASSERT_FALSE(second);
  EXPECT_NE(second.error().message().find(taken), std::string::npos) << second.error().message();
  EXPECT_FALSE(UdpSocket::bind(loop, "nonsense", [](const Datagram&) {}));
}

TEST(UdpSocket, AsksForALargeReceiveBuffer) {
  EventLoop loop;
  auto socket = UdpSocket::bind(loop, "127.0.0.1:0", [](const Datagram&) {});
  ASSERT_TRUE(socket);
  // Above the usual 208 KiB default even where rmem_max caps the request.
  EXPECT_GT((*socket)->receiveBufferBytes(), 212992);
}

}  // namespace
}  // namespace metawall::net

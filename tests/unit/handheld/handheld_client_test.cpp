// HandheldClient over real UDP on loopback: a receiver socket on the same loop opens what arrives
// with state::openPacket, as stated does.
#include "metawall/handheld/handheld_client.h"

#include <gtest/gtest.h>

#include <algorithm>

#include <chrono>
#include <vector>

#include "metawall/handheld/orbit.h"
#include "metawall/state/packet_codec.h"

namespace metawall::handheld {
namespace {

using std::chrono::milliseconds;

struct Receiver {
  explicit Receiver(net::EventLoop& loop, const state::KeyTable* keys) {
    auto bound = net::UdpSocket::bind(loop, "127.0.0.1:0", [this, keys](const net::Datagram& d) {
      v1::HandheldPacket packet;
      const state::DropReason reason = state::openPacket(d.data, keys, packet);
      if (reason == state::DropReason::kNone) {
        packets.push_back(packet);
      } else {
        ++dropped;
      }
    });
    EXPECT_TRUE(bound) << bound.error().message();
    socket = std::move(*bound);
  }
  std::string address() const { return "127.0.0.1:" + std::to_string(socket->localPort()); }

  std::unique_ptr<net::UdpSocket> socket;
  std::vector<v1::HandheldPacket> packets;
  int dropped = 0;
};

// Runs the loop until `done` or 10 s.
template <class F>
void runUntil(net::EventLoop& loop, F done) {
  const int64_t deadline = net::nowUs() + 10'000'000;
  while (!done() && net::nowUs() < deadline) loop.runFor(milliseconds(5));
}

TEST(HandheldClient, SendsSignedNumberedPacketsAtItsRate) {
  net::EventLoop loop;
  const std::vector<uint8_t> key(20, 0x42);
  const state::KeyTable keys{{9, key}};
  Receiver receiver(loop, &keys);
  HandheldClientOptions options;
  options.server = receiver.address();
  options.device_id = 9;
  options.key = key;
  options.rate_hz = 200;
  auto client = HandheldClient::create(loop, options);
  ASSERT_TRUE(client) << client.error().message();
  (*client)->start([](uint64_t tick, double) { return orbitStep(tick, 0, true); });
  runUntil(loop, [&] { return receiver.packets.size() >= 40; });
  ASSERT_GE(receiver.packets.size(), 40u);
  EXPECT_EQ(receiver.dropped, 0);
  const uint64_t boot = receiver.packets[0].boot_id();
  EXPECT_NE(boot, 0u);
  for (size_t i = 0; i < 40; ++i) {
    const v1::HandheldPacket& p = receiver.packets[i];
    EXPECT_EQ(p.device_id(), 9u);
    EXPECT_EQ(p.boot_id(), boot);
    EXPECT_EQ(p.sequence(), i + 1);  // loopback keeps order
    EXPECT_EQ(p.frame(), i + 1);
    EXPECT_FLOAT_EQ(p.gaze_x(), static_cast<float>(orbitState(static_cast<int>(i)).gaze_x));
  }
  // 39 periods of 5 ms: generous bounds for a loaded machine, but not a burst and not stalled.
  const double span_s = static_cast<double>(receiver.packets[39].send_time_us() -
                                            receiver.packets[0].send_time_us()) *
                        1e-6;
  EXPECT_GT(span_s, 0.15);
  EXPECT_LT(span_s, 2.0);
  EXPECT_GE((*client)->counters().sent, 40u);
}

TEST(HandheldClient, SendNowGoesOutBetweenTicksWithTheNextSequence) {
  net::EventLoop loop;
  Receiver receiver(loop, nullptr);
  HandheldClientOptions options;
  options.server = receiver.address();
  options.device_id = 1;
  options.rate_hz = 1;
  options.boot_id = 77;
  auto client = HandheldClient::create(loop, options);
  ASSERT_TRUE(client) << client.error().message();
  (*client)->start([](uint64_t, double) { return PathStep{}; });
  runUntil(loop, [&] { return receiver.packets.size() >= 1; });
  HandheldState touched;
  touched.gaze_x = 0.9;
  (*client)->sendNow(touched);
  runUntil(loop, [&] { return receiver.packets.size() >= 2; });
  ASSERT_EQ(receiver.packets.size(), 2u);  // the 1 Hz timer has not fired again yet
  EXPECT_EQ(receiver.packets[1].sequence(), 2u);
  EXPECT_EQ(receiver.packets[1].boot_id(), 77u);
  EXPECT_FLOAT_EQ(receiver.packets[1].gaze_x(), 0.9f);
}

// A following handheld's tick sends what its frame window says: several packets, in order, each
// numbered, and the SentCallback sees each.
TEST(HandheldClient, ABatchTickSendsEveryStepInOrder) {
  net::EventLoop loop;
  Receiver receiver(loop, nullptr);
  HandheldClientOptions options;
  options.server = receiver.address();
  options.device_id = 3;
  options.rate_hz = 100;
  auto client = HandheldClient::create(loop, options);
  ASSERT_TRUE(client) << client.error().message();
  std::vector<uint64_t> seen;
  (*client)->startBatch(
      [](uint64_t tick, double, std::vector<PathStep>& out) {
        // Tick 0: frames 1..3; later ticks: frame 3 again.
        for (uint64_t f = tick == 0 ? 1 : 3; f <= 3; ++f) out.push_back(orbitStep(f - 1, 3, true));
      },
      [&](const PathStep& step, uint64_t sequence) {
        seen.push_back(step.frame);
        EXPECT_EQ(sequence, seen.size());
      });
  runUntil(loop, [&] { return receiver.packets.size() >= 5; });
  ASSERT_GE(receiver.packets.size(), 5u);
  for (size_t i = 0; i < 5; ++i) {
    EXPECT_EQ(receiver.packets[i].sequence(), i + 1);
    EXPECT_EQ(receiver.packets[i].frame(), i < 3 ? i + 1 : 3u);
  }
  EXPECT_EQ(std::vector<uint64_t>(seen.begin(), seen.begin() + 5),
            (std::vector<uint64_t>{1, 2, 3, 3, 3}));
}

// A trace played in real time: each row goes out at its own time after the start (a 250 Hz
// eye tracker's rows, with a blink's gap), measured by the packets' own send times; after the
// last row the client re-sends it at its rate.
TEST(HandheldClient, AScheduledStartSendsEachTickAtItsOwnTime) {
  net::EventLoop loop;
  Receiver receiver(loop, nullptr);
  HandheldClientOptions options;
  options.server = receiver.address();
  options.device_id = 4;
  options.rate_hz = 50;
  auto client = HandheldClient::create(loop, options);
  ASSERT_TRUE(client) << client.error().message();
  std::vector<ScriptRow> rows;
  for (int i = 0; i < 100; ++i) {
    ScriptRow row;
    row.t_s = 0.1 + i * 0.004 + (i >= 50 ? 0.2 : 0.0);  // 200 ms without samples after row 49
    row.state.gaze_x = i / 100.0;
    rows.push_back(row);
  }
  const int64_t started = net::wallClockUs();
  (*client)->startScheduled([&](uint64_t tick) { return realtimeDue(rows, tick, 0); },
                            [&](uint64_t tick, double) { return realtimeStep(rows, tick, 0); });
  runUntil(loop, [&] { return receiver.packets.size() >= 103; });
  ASSERT_GE(receiver.packets.size(), 103u);
  std::vector<double> late_ms;
  for (size_t i = 0; i < rows.size(); ++i) {
    const v1::HandheldPacket& p = receiver.packets[i];
    EXPECT_FLOAT_EQ(p.gaze_x(), static_cast<float>(rows[i].state.gaze_x));
    const double at_s = static_cast<double>(p.send_time_us() - started) * 1e-6;
    EXPECT_GE(at_s, rows[i].t_s - 0.001) << i;  // never early
    late_ms.push_back((at_s - rows[i].t_s) * 1e3);
  }
  std::sort(late_ms.begin(), late_ms.end());
  // At their own times, and never drifting: the lateness does not add up. A sender that waited
  // for its 50 Hz tick would be some 10 ms late at the median; the scheduler of a busy machine
  // (ctest -j on two cores, a sanitizer build) holds rows back by a few milliseconds; the figure
  // of a quiet machine (a p99 well under a millisecond) is for the benchmarks.
  EXPECT_LT(late_ms[late_ms.size() / 2], 5.0)
      << "p50 " << late_ms[late_ms.size() / 2] << " ms, p90 " << late_ms[late_ms.size() * 9 / 10];
  EXPECT_LT(late_ms.back(), 50.0);
  // Then the last row again, at 50 Hz.
  EXPECT_FLOAT_EQ(receiver.packets[101].gaze_x(), static_cast<float>(rows.back().state.gaze_x));
  const int64_t gap = receiver.packets[102].send_time_us() - receiver.packets[101].send_time_us();
  EXPECT_NEAR(static_cast<double>(gap), 20'000.0, 8'000.0);
}

TEST(HandheldClient, RejectsBadOptionsClearly) {
  net::EventLoop loop;
  HandheldClientOptions options;
  options.server = "127.0.0.1:9";
  options.rate_hz = 0;
  auto bad_rate = HandheldClient::create(loop, options);
  ASSERT_FALSE(bad_rate);
  EXPECT_EQ(bad_rate.error().message(), "rate 0 Hz: must be in (0, 10000]");
  options.server = "nohost:port";
  options.rate_hz = 60;
  auto bad_server = HandheldClient::create(loop, options);
  ASSERT_FALSE(bad_server);
  EXPECT_EQ(bad_server.error().message().rfind("server 'nohost:port': ", 0), 0u)
      << bad_server.error().message();
}

}  // namespace
}  // namespace metawall::handheld

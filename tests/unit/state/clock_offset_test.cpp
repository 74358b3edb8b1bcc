#include "metawall/state/clock_offset.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cstdint>
#include <deque>
#include <limits>
#include <random>
#include <vector>

namespace metawall::state {
namespace {

constexpr uint64_t kMax = std::numeric_limits<uint64_t>::max();
constexpr int64_t kMaxDiff = std::numeric_limits<int64_t>::max();
// stated's clock at the start of each test: 2026, µs since the Unix epoch.
constexpr uint64_t kStart = 1'780'000'000'000'000;

struct Packet {
  uint64_t send;     // the device's clock
  uint64_t arrival;  // stated's
  int64_t offset;    // the truth: stated's clock - the device's when it was sent
  int64_t delay;
};

// A device sending every 1 ms for `count` packets, each taking 50..5000 µs, its clock
// `offset(i)` behind stated's (stated - device) at packet i: the packets in the order they
// arrive (a slow one is overtaken), as stated feeds them.
template <class Offset>
std::vector<Packet> stream(int count, uint32_t seed, Offset offset) {
  std::mt19937 rng(seed);
  std::uniform_int_distribution<int64_t> delay(50, 5000);
  std::vector<Packet> packets;
  for (int i = 0; i < count; ++i) {
    const uint64_t stated_send = kStart + static_cast<uint64_t>(i) * 1000;
    const int64_t d = delay(rng);
    const int64_t o = offset(i);
    packets.push_back(Packet{static_cast<uint64_t>(static_cast<int64_t>(stated_send) - o),
                             stated_send + static_cast<uint64_t>(d), o, d});
  }
  std::stable_sort(packets.begin(), packets.end(),
                   [](const Packet& a, const Packet& b) { return a.arrival < b.arrival; });
  return packets;
}

// The estimate is the true offset plus the smallest delay of the window's packets (so within
// that delay of the offset), and no packet of the window placed on stated's clock lies after its
// arrival.
void checkTracksOffset(int64_t offset_us, uint32_t seed) {
  ClockOffsetEstimator clock;
  std::deque<Packet> window;  // the packets that arrived within the last 2 s
  for (const Packet& p : stream(5000, seed, [&](int) { return offset_us; })) {
    ASSERT_TRUE(clock.add(p.send, p.arrival));
    ASSERT_TRUE(clock.known());
    window.push_back(p);
    while (p.arrival - window.front().arrival > static_cast<uint64_t>(kDefaultClockWindowUs)) {
      window.pop_front();
    }
    int64_t smallest = std::numeric_limits<int64_t>::max();
    for (const Packet& w : window) {
      smallest = std::min(smallest, w.delay);
      ASSERT_LE(clock.toLocalUs(w.send), w.arrival);
    }
    ASSERT_EQ(clock.offsetUs(), offset_us + smallest);
    ASSERT_GE(smallest, 50);
    ASSERT_LE(clock.size(), clock.maxSamples());
  }
  EXPECT_LE(clock.offsetUs() - offset_us, 5000);
}

TEST(ClockOffset, UnknownUntilASampleAndThenTheSampleItself) {
  ClockOffsetEstimator clock;
  EXPECT_FALSE(clock.known());
  EXPECT_EQ(clock.offsetUs(), 0);
  EXPECT_EQ(clock.toLocalUs(1234), 1234u);
  EXPECT_TRUE(clock.add(kStart - 5'000'000, kStart + 300));
  EXPECT_TRUE(clock.known());
  EXPECT_EQ(clock.offsetUs(), 5'000'300);
  EXPECT_EQ(clock.toLocalUs(kStart - 5'000'000), kStart + 300);
  clock.reset();
  EXPECT_FALSE(clock.known());
  EXPECT_EQ(clock.size(), 0u);
}

TEST(ClockOffset, ADeviceFiveSecondsBehindIsPlacedWithinTheSmallestDelay) {
  checkTracksOffset(5'000'000, 1);
}

TEST(ClockOffset, ADeviceThreeSecondsAheadIsPlacedWithinTheSmallestDelay) {
  checkTracksOffset(-3'000'000, 2);
}

TEST(ClockOffset, TheEstimateIsTheMinimumOfTheWindow) {
  ClockOffsetEstimator clock(/*window_us=*/1000, /*max_samples=*/4);
  // Offsets (arrival - send) 30, 10, 20, 40 at arrivals 100 apart: the minimum is 10.
  const int64_t diffs[] = {30, 10, 20, 40};
  for (int i = 0; i < 4; ++i) {
    const uint64_t arrival = kStart + static_cast<uint64_t>(i) * 100;
    clock.add(arrival - static_cast<uint64_t>(diffs[i]), arrival);
  }
  EXPECT_EQ(clock.offsetUs(), 10);
  EXPECT_EQ(clock.size(), 3u);  // 30 was undercut by 10
  // A fifth candidate (50): the deque holds 10, 20, 40, 50, its cap.
  clock.add(kStart + 400 - 50, kStart + 400);
  EXPECT_EQ(clock.offsetUs(), 10);
  EXPECT_EQ(clock.size(), 4u);
  // A sixth (60) finds it full: the oldest, 10, goes, and the estimate is the minimum since it.
  clock.add(kStart + 500 - 60, kStart + 500);
  EXPECT_EQ(clock.offsetUs(), 20);
  EXPECT_EQ(clock.size(), 4u);
  // The time window: at 1,250 the 20 (arrival 200) is more than 1,000 old.
  clock.add(kStart + 1250 - 45, kStart + 1250);
  EXPECT_EQ(clock.offsetUs(), 40);  // 40 (300), then 45 undercut 50 and 60
  EXPECT_EQ(clock.size(), 2u);
  // Far later: the time window leaves only the newest sample.
  clock.add(kStart + 10'000 - 70, kStart + 10'000);
  EXPECT_EQ(clock.offsetUs(), 70);
  EXPECT_EQ(clock.size(), 1u);
}

// An NTP step of the device's clock: forward is followed at once, back once the window (2 s,
// 2,000 packets at 1 kHz) has passed.
TEST(ClockOffset, AStepOfTheDeviceClockConvergesWithinTheWindow) {
  for (const int64_t step : {int64_t{-7'000'000}, int64_t{9'000'000}}) {
    // The device's clock jumps by `step` at packet 1000.
    const int64_t before = 2'000'000;
    const int64_t after = before - step;
    const auto packets = stream(5000, 3, [&](int i) { return i < 1000 ? before : after; });
    ClockOffsetEstimator clock;
    int first_after = -1;  // feed index of the first packet sent after the step
    int settled = -1;      // from this feed index on the estimate is the new offset's
    for (int i = 0; i < static_cast<int>(packets.size()); ++i) {
      const Packet& p = packets[static_cast<size_t>(i)];
      clock.add(p.send, p.arrival);
      ASSERT_LE(clock.toLocalUs(p.send), p.arrival);
      if (p.offset == after && first_after < 0) first_after = i;
      const bool near = clock.offsetUs() >= after && clock.offsetUs() - after <= 5000;
      if (!near) {
        settled = -1;
      } else if (settled < 0) {
        settled = i;
      }
    }
    ASSERT_GE(first_after, 0);
    ASSERT_GE(settled, first_after) << step;
    // One window at most (2,000 packets), and the few packets sent before the step that arrive
    // after its first.
    EXPECT_LE(settled - first_after, 2000 + 12) << step;
    if (step < 0) {
      EXPECT_GE(settled - first_after, 1985) << "a back step waits for the window";
    }
    if (step > 0) {
      EXPECT_EQ(settled, first_after) << "a forward step is a new minimum";
    }
  }
}

TEST(ClockOffset, TheTimeWindowForgetsOldMinimaAtLowRates) {
  // 10 packets a second: 2 s is 20 packets, well under the count cap.
  ClockOffsetEstimator clock;
  clock.add(kStart - 100, kStart);  // offset 100: a fast packet
  for (int i = 1; i <= 25; ++i) {
    const uint64_t arrival = kStart + static_cast<uint64_t>(i) * 100'000;
    clock.add(arrival - 900, arrival);
    if (i <= 20) {
      EXPECT_EQ(clock.offsetUs(), 100) << i;
    }
  }
  EXPECT_EQ(clock.offsetUs(), 900);
}

TEST(ClockOffset, StatedsClockSteppingBackStartsAnew) {
  ClockOffsetEstimator clock;
  clock.add(kStart - 100, kStart);
  EXPECT_EQ(clock.offsetUs(), 100);
  // stated's clock is 10 s back: the device's send times have not moved.
  clock.add(kStart + 1000, kStart - 10'000'000 + 1500);
  EXPECT_EQ(clock.offsetUs(), -10'000'000 + 500);
  EXPECT_EQ(clock.size(), 1u);
}

TEST(ClockOffset, HostileValuesSaturateAndNeverOverflow) {
  EXPECT_EQ(ClockOffsetEstimator::saturatedDiff(kMax, 1), kMaxDiff);
  EXPECT_EQ(ClockOffsetEstimator::saturatedDiff(1, kMax), -kMaxDiff);
  EXPECT_EQ(ClockOffsetEstimator::saturatedDiff(0, kMax), -kMaxDiff);
  EXPECT_EQ(ClockOffsetEstimator::saturatedDiff(kMax, kMax), 0);
  EXPECT_EQ(ClockOffsetEstimator::saturatedDiff(uint64_t{1} << 63, 0), kMaxDiff);
  EXPECT_EQ(ClockOffsetEstimator::saturatedDiff(0, uint64_t{1} << 63), -kMaxDiff);

  ClockOffsetEstimator clock;
  // A send time of 0 is no send time.
  EXPECT_FALSE(clock.add(0, kStart));
  EXPECT_FALSE(clock.known());
  // UINT64_MAX: the device is as far ahead as can be.
  EXPECT_TRUE(clock.add(kMax, kStart));
  EXPECT_EQ(clock.offsetUs(), -kMaxDiff);
  EXPECT_EQ(clock.toLocalUs(kMax), kMax - static_cast<uint64_t>(kMaxDiff));
  EXPECT_EQ(clock.toLocalUs(1), 0u);  // clamped at 0
  EXPECT_EQ(clock.toLocalUs(0), 0u);
  // The other extreme: a device at 1 µs past the epoch, stated at UINT64_MAX.
  clock.reset();
  EXPECT_TRUE(clock.add(1, kMax));
  EXPECT_EQ(clock.offsetUs(), kMaxDiff);
  EXPECT_EQ(clock.toLocalUs(kMax), kMax);  // clamped at UINT64_MAX
  EXPECT_EQ(clock.toLocalUs(1), 1 + static_cast<uint64_t>(kMaxDiff));
  // Huge jumps either way, stated's clock at 0 and at UINT64_MAX, arrivals going back.
  clock.reset();
  const uint64_t values[] = {
      1, kMax, 2, kMax - 1, uint64_t{1} << 63, (uint64_t{1} << 63) - 1, kStart, 0, kMax / 3};
  for (const uint64_t send : values) {
    for (const uint64_t arrival : values) {
      clock.add(send, arrival);
      EXPECT_LE(clock.size(), clock.maxSamples());
      EXPECT_GE(clock.offsetUs(), -kMaxDiff);
      (void)clock.toLocalUs(send);
      (void)clock.toLocalUs(kMax);
      (void)clock.toLocalUs(0);
    }
  }
  // A non-positive window or sample cap is taken as 1.
  ClockOffsetEstimator tiny(-5, 0);
  EXPECT_EQ(tiny.windowUs(), 1);
  EXPECT_EQ(tiny.maxSamples(), 1u);
  tiny.add(kMax, 0);
  tiny.add(1, kMax);
  EXPECT_EQ(tiny.size(), 1u);
  EXPECT_EQ(tiny.offsetUs(), kMaxDiff);
}

// The deque is bounded whatever the input: 1e6 samples a microsecond apart (all within the 2 s
// window) whose arrival - send only grows (the worst case for a monotone deque: nothing is ever
// undercut).
TEST(ClockOffset, MemoryIsBoundedByTheSampleCap) {
  ClockOffsetEstimator clock;
  size_t largest = 0;
  for (uint64_t i = 0; i < 1'000'000; ++i) {
    clock.add(kStart - i, kStart + i);  // diff 2i: ascending
    largest = std::max(largest, clock.size());
    ASSERT_LE(clock.toLocalUs(kStart - i), kStart + i);
  }
  EXPECT_EQ(largest, kDefaultClockWindowSamples);
  EXPECT_EQ(clock.size(), kDefaultClockWindowSamples);
  // The oldest of the newest 64 candidates: diff 2 * (1e6 - 64).
  EXPECT_EQ(clock.offsetUs(), 2 * (1'000'000 - static_cast<int64_t>(kDefaultClockWindowSamples)));
  // Random input, same bound.
  std::mt19937_64 rng(4);
  for (int i = 0; i < 1'000'000; ++i) {
    clock.add(rng(), kStart + 1'000'000 + static_cast<uint64_t>(i));
    ASSERT_LE(clock.size(), kDefaultClockWindowSamples);
  }
  // Honest jittered packets keep a handful.
  ClockOffsetEstimator honest;
  size_t honest_largest = 0;
  for (const Packet& p : stream(5000, 5, [](int) { return int64_t{1'000'000}; })) {
    honest.add(p.send, p.arrival);
    honest_largest = std::max(honest_largest, honest.size());
  }
  EXPECT_LT(honest_largest, 32u);
}

}  // namespace
}  // namespace metawall::state

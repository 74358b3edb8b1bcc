#include "metawall/state/device_table.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <limits>
#include <map>
#include <random>
#include <string>
#include <vector>

#include "metawall/v1/snapshot.pb.h"

namespace metawall::state {
namespace {

v1::HandheldPacket packet(uint32_t device, uint64_t boot, uint64_t sequence, float gaze_x = 0.5f,
                          uint64_t frame = 0) {
  v1::HandheldPacket p;
  p.set_version(kWireVersion);
  p.set_device_id(device);
  p.set_boot_id(boot);
  p.set_sequence(sequence);
  p.set_gaze_x(gaze_x);
  p.set_gaze_y(0.25f);
  p.set_zoom(1);
  p.set_frame(frame);
  return p;
}

// Offers `p` with its own serialization as the body, as stated does with the datagram's body.
DropReason offer(DeviceTable& table, const v1::HandheldPacket& p, int64_t now_us = 0,
                 uint64_t wall_us = 1000) {
  const std::string body = p.SerializeAsString();
  return table.offer(p, std::as_bytes(std::span(body.data(), body.size())), Source::kUdp, now_us,
                     wall_us);
}

v1::Snapshot snapshot(const DeviceTable& table, int64_t now_us, uint64_t frame = 0) {
  std::string bytes;
  table.writeSnapshot(frame, 123, now_us, bytes);
  v1::Snapshot s;
  EXPECT_TRUE(s.ParseFromString(bytes));
  // Written by hand, byte for byte what protobuf writes.
  EXPECT_EQ(bytes, s.SerializeAsString());
  return s;
}

float gazeOf(const DeviceTable& table, uint32_t device) {
  v1::HandheldPacket p;
  EXPECT_TRUE(p.ParseFromString(std::string(table.find(device)->body())));
  return p.gaze_x();
}

TEST(DeviceTable, KeepsNewestStatePerDevice) {
  DeviceTable table;
  EXPECT_EQ(offer(table, packet(1, 9, 1, 0.1f)), DropReason::kNone);
  EXPECT_EQ(offer(table, packet(1, 9, 2, 0.2f)), DropReason::kNone);
  EXPECT_EQ(offer(table, packet(2, 5, 1, 0.9f)), DropReason::kNone);
  EXPECT_FLOAT_EQ(gazeOf(table, 1), 0.2f);
  EXPECT_FLOAT_EQ(gazeOf(table, 2), 0.9f);
  EXPECT_EQ(table.find(1)->sequence, 2u);
}

TEST(DeviceTable, DropsReplayedAndStaleReorderedPackets) {
  DeviceTable table;
  ASSERT_EQ(offer(table, packet(1, 9, 10, 0.1f)), DropReason::kNone);
  EXPECT_EQ(offer(table, packet(1, 9, 10, 0.3f)), DropReason::kReplayed);
  EXPECT_EQ(offer(table, packet(1, 9, 7, 0.4f)), DropReason::kReplayed);
  EXPECT_FLOAT_EQ(gazeOf(table, 1), 0.1f);
  // Gaps are fine (lost packets).
  EXPECT_EQ(offer(table, packet(1, 9, 15, 0.5f)), DropReason::kNone);
}

TEST(DeviceTable, AcceptsRestartedHandheldWithNewBootId) {
  DeviceTable table;
  ASSERT_EQ(offer(table, packet(1, 9, 1000)), DropReason::kNone);
  EXPECT_EQ(offer(table, packet(1, 10, 1, 0.7f)), DropReason::kNone);
  EXPECT_FLOAT_EQ(gazeOf(table, 1), 0.7f);
  EXPECT_EQ(offer(table, packet(1, 10, 1)), DropReason::kReplayed);
}

// The time rules (signed packets): stated's clock is `kNow` microseconds since the epoch.
constexpr uint64_t kNow = 1'765'000'000'000'000ull;
constexpr int64_t kSkew = 30'000'000;

DeviceTableOptions signedOptions() {
  DeviceTableOptions options;
  options.signed_times = true;
  options.max_clock_skew_us = kSkew;
  return options;
}

v1::HandheldPacket sent(v1::HandheldPacket p, uint64_t send_time_us) {
  p.set_send_time_us(send_time_us);
  return p;
}

// A recorded packet of boot 1, replayed after 9 restarts of the handheld (more boots than any
// list of left boots would hold), is refused; the live boot goes on being accepted.
TEST(DeviceTable, ABootTheDeviceLeftIsRefusedWhateverTheRebootsSince) {
  DeviceTable table(signedOptions());
  uint64_t t = kNow - 20'000'000;
  const v1::HandheldPacket recorded = sent(packet(1, 1, 5, 0.1f), t);
  ASSERT_EQ(offer(table, recorded, 0, kNow), DropReason::kNone);
  for (uint64_t boot = 2; boot <= 10; ++boot) {
    t += 1'000'000;
    ASSERT_EQ(offer(table, sent(packet(1, boot, 1, 0.5f), t), 0, kNow), DropReason::kNone) << boot;
  }
  EXPECT_EQ(offer(table, recorded, 0, kNow), DropReason::kOldBoot);
  // A packet of an older boot numbered far ahead, or one of a boot between: refused too.
  EXPECT_EQ(offer(table, sent(packet(1, 1, 9000, 0.2f), t - 15'000'000), 0, kNow),
            DropReason::kOldBoot);
  EXPECT_EQ(offer(table, sent(packet(1, 5, 9000, 0.2f), t - 5'000'000), 0, kNow),
            DropReason::kOldBoot);
  EXPECT_FLOAT_EQ(gazeOf(table, 1), 0.5f);
  EXPECT_EQ(offer(table, sent(packet(1, 10, 2, 0.9f), t + 10'000), 0, kNow), DropReason::kNone);
  EXPECT_FLOAT_EQ(gazeOf(table, 1), 0.9f);
  EXPECT_EQ(table.find(1)->boot_id, 10u);
  // Another restart, sent later than anything so far: accepted.
  EXPECT_EQ(offer(table, sent(packet(1, 11, 1, 0.3f), t + 20'000), 0, kNow), DropReason::kNone);
  // The same boot at the same send time as the newest packet is no restart.
  EXPECT_EQ(offer(table, sent(packet(1, 12, 1, 0.3f), t + 20'000), 0, kNow), DropReason::kOldBoot);
}

// After stated restarts (a new table) a replay within the skew is accepted, but it cannot keep
// the device: the live handheld's next packet, sent later, is accepted as its newest boot.
TEST(DeviceTable, AReplayNeverLocksTheLiveHandheldOut) {
  DeviceTable table(signedOptions());
  const v1::HandheldPacket recorded = sent(packet(1, 1, 50, 0.1f), kNow - 10'000'000);
  ASSERT_EQ(offer(table, recorded, 0, kNow), DropReason::kNone);
  EXPECT_EQ(offer(table, sent(packet(1, 7, 300, 0.6f), kNow), 0, kNow), DropReason::kNone);
  EXPECT_FLOAT_EQ(gazeOf(table, 1), 0.6f);
  EXPECT_EQ(offer(table, recorded, 0, kNow), DropReason::kOldBoot);
  EXPECT_EQ(offer(table, sent(packet(1, 7, 301, 0.7f), kNow + 1000), 0, kNow), DropReason::kNone);
}

TEST(DeviceTable, SignedPacketsMustBeStampedWithinTheSkewOfStatedsClock) {
  DeviceTable table(signedOptions());
  EXPECT_EQ(offer(table, sent(packet(1, 1, 1), kNow - kSkew - 1), 0, kNow), DropReason::kClockSkew);
  EXPECT_EQ(offer(table, sent(packet(1, 1, 2), kNow + kSkew + 1), 0, kNow), DropReason::kClockSkew);
  EXPECT_EQ(offer(table, sent(packet(1, 1, 3), 0), 0, kNow), DropReason::kClockSkew);
  EXPECT_EQ(offer(table, sent(packet(1, 1, 4), UINT64_MAX), 0, kNow), DropReason::kClockSkew);
  EXPECT_EQ(table.find(1), nullptr);  // a packet out of time costs no entry
  EXPECT_EQ(offer(table, sent(packet(1, 1, 5), kNow - kSkew), 0, kNow), DropReason::kNone);
  EXPECT_EQ(offer(table, sent(packet(1, 1, 6), kNow + kSkew), 0, kNow), DropReason::kNone);
  // Skew 0 leaves the clock unchecked; the boots are still ordered by their stamps.
  DeviceTableOptions unchecked = signedOptions();
  unchecked.max_clock_skew_us = 0;
  DeviceTable any(unchecked);
  EXPECT_EQ(offer(any, sent(packet(1, 1, 1), 5), 0, kNow), DropReason::kNone);
  EXPECT_EQ(offer(any, sent(packet(1, 2, 1), 4), 0, kNow), DropReason::kOldBoot);
  // Unsigned (no time rules): any stamp, any boot.
  DeviceTable open;
  EXPECT_EQ(offer(open, sent(packet(1, 1, 1), 0), 0, kNow), DropReason::kNone);
  EXPECT_EQ(offer(open, sent(packet(1, 2, 1), 0), 0, kNow), DropReason::kNone);
  EXPECT_EQ(offer(open, sent(packet(1, 1, 1), 0), 0, kNow), DropReason::kNone);
}

TEST(DeviceTable, DeviceGoesStaleAfterTimeoutAndKeepsLastState) {
  DeviceTable table(DeviceTableOptions{.stale_after_us = 2'000'000});
  ASSERT_EQ(offer(table, packet(1, 9, 1, 0.6f), /*now_us=*/0), DropReason::kNone);
  ASSERT_EQ(offer(table, packet(2, 9, 1, 0.1f), /*now_us=*/1'500'000), DropReason::kNone);
  auto s = snapshot(table, 1'000'000);
  ASSERT_EQ(s.devices_size(), 2);
  EXPECT_FALSE(s.devices(0).stale());
  s = snapshot(table, 2'500'000);
  EXPECT_TRUE(s.devices(0).stale());
  EXPECT_FLOAT_EQ(s.devices(0).packet().gaze_x(), 0.6f);
  EXPECT_FALSE(s.devices(1).stale());
  EXPECT_EQ(table.counts(2'500'000).stale, 1u);
  EXPECT_EQ(table.counts(2'500'000).active, 1u);
}

TEST(DeviceTable, PrimaryIsLowestFreshDeviceElseLowestStale) {
  DeviceTable table(DeviceTableOptions{.stale_after_us = 1000});
  EXPECT_EQ(snapshot(table, 0).primary_device_id(), 0u);
  ASSERT_EQ(offer(table, packet(5, 1, 1), 0), DropReason::kNone);
  ASSERT_EQ(offer(table, packet(3, 1, 1), 0), DropReason::kNone);
  ASSERT_EQ(offer(table, packet(8, 1, 1), 5000), DropReason::kNone);
  EXPECT_EQ(snapshot(table, 500).primary_device_id(), 3u);
  EXPECT_EQ(snapshot(table, 5500).primary_device_id(), 8u);    // 3 and 5 stale
  EXPECT_EQ(snapshot(table, 99'000).primary_device_id(), 3u);  // all stale
  const auto s = snapshot(table, 500);
  ASSERT_EQ(s.devices_size(), 3);
  EXPECT_EQ(s.devices(0).device_id(), 3u);
  EXPECT_EQ(s.devices(1).device_id(), 5u);
  EXPECT_EQ(s.devices(2).device_id(), 8u);
  EXPECT_EQ(s.devices(0).source(), "udp");
  EXPECT_EQ(s.devices(0).arrival_time_us(), 1000u);
}

TEST(DeviceTable, FrameLockedPacketsApplyAtTheirFrame) {
  DeviceTable table;
  for (uint64_t f = 1; f <= 5; ++f) {
    ASSERT_EQ(offer(table, packet(1, 9, f, 0.1f * static_cast<float>(f), f)), DropReason::kNone);
  }
  // Pending packets are not the state yet.
  EXPECT_EQ(snapshot(table, 0).devices_size(), 0);
  EXPECT_EQ(table.counts(0).pending, 5u);
  table.applyPending(3, 3);
  EXPECT_FLOAT_EQ(gazeOf(table, 1), 0.3f);
  // Frames 1 and 2 can no longer be latched: their packets are gone; frame 3's stays, since
  // frame 3 is still latchable.
  EXPECT_EQ(table.counts(0).pending, 3u);
  table.applyPending(3, 3);  // nothing new for frame 3
  EXPECT_FLOAT_EQ(gazeOf(table, 1), 0.3f);
  table.applyPending(100, 100);
  EXPECT_FLOAT_EQ(gazeOf(table, 1), 0.5f);
  EXPECT_EQ(table.counts(0).pending, 1u);
}

// A latch far ahead of the renderers (here frame 8 first) takes no packet from the frames
// between: each frame still gets the newest packet at or below it, as in a run latched in order.
TEST(DeviceTable, LatchingAheadLeavesTheFramesBetweenTheirPackets) {
  DeviceTable table;
  for (uint64_t f = 2; f <= 10; f += 2) {
    ASSERT_EQ(offer(table, packet(1, 9, f, 0.1f * static_cast<float>(f), f)), DropReason::kNone);
  }
  table.applyPending(8, 1);
  EXPECT_FLOAT_EQ(gazeOf(table, 1), 0.8f);
  table.applyPending(3, 1);
  EXPECT_FLOAT_EQ(gazeOf(table, 1), 0.2f);
  table.applyPending(5, 1);
  EXPECT_FLOAT_EQ(gazeOf(table, 1), 0.4f);
  table.applyPending(1, 1);  // nothing at or below frame 1: the state stays
  EXPECT_FLOAT_EQ(gazeOf(table, 1), 0.4f);
  EXPECT_EQ(table.counts(0).pending, 5u);
  // Once the floor passes frame 7, frames 2-6's packets are of no frame that can be latched.
  table.applyPending(9, 7);
  EXPECT_FLOAT_EQ(gazeOf(table, 1), 0.8f);
  EXPECT_EQ(table.counts(0).pending, 3u);  // frames 6 (for frame 7), 8 and 10
  table.applyPending(7, 7);
  EXPECT_FLOAT_EQ(gazeOf(table, 1), 0.6f);
}

TEST(DeviceTable, FrameLockedResendOfSameFrameReplacesAndOutOfOrderFramesSort) {
  DeviceTable table;
  ASSERT_EQ(offer(table, packet(1, 9, 1, 0.1f, 4)), DropReason::kNone);
  ASSERT_EQ(offer(table, packet(1, 9, 2, 0.2f, 2)), DropReason::kNone);
  ASSERT_EQ(offer(table, packet(1, 9, 3, 0.4f, 4)), DropReason::kNone);
  EXPECT_EQ(table.counts(0).pending, 2u);
  table.applyPending(2, 2);
  EXPECT_FLOAT_EQ(gazeOf(table, 1), 0.2f);
  table.applyPending(4, 4);
  EXPECT_FLOAT_EQ(gazeOf(table, 1), 0.4f);
}

// The frames a device's packets are for, in order.
std::vector<uint64_t> pendingFrames(const DeviceTable& table, uint32_t device) {
  std::vector<uint64_t> frames;
  for (const auto& p : table.find(device)->pending) frames.push_back(p.frame);
  return frames;
}

// A device's cap keeps the frames the wall reaches first: what goes is the packet furthest
// ahead, the newest one itself when it is the furthest.
TEST(DeviceTable, PendingPacketsPerDeviceAreBoundedFurthestAheadDroppedFirst) {
  DeviceTable table(DeviceTableOptions{.max_pending_per_device = 4});
  for (uint64_t f = 1; f <= 10; ++f) {
    ASSERT_EQ(offer(table, packet(1, 9, f, 0.01f * static_cast<float>(f), f + 10)),
              DropReason::kNone);
  }
  EXPECT_EQ(pendingFrames(table, 1), (std::vector<uint64_t>{11, 12, 13, 14}));
  EXPECT_EQ(table.pendingDropped(PendingDrop::kDeviceCap), 6u);
  // One for an earlier frame still gets in, at the cost of the furthest.
  ASSERT_EQ(offer(table, packet(1, 9, 11, 0.5f, 5)), DropReason::kNone);
  EXPECT_EQ(pendingFrames(table, 1), (std::vector<uint64_t>{5, 11, 12, 13}));
  EXPECT_EQ(table.pendingDropped(PendingDrop::kDeviceCap), 7u);
  EXPECT_EQ(table.counts(0).pending, 4u);
  table.applyPending(12, 12);
  EXPECT_FLOAT_EQ(gazeOf(table, 1), 0.02f);
}

TEST(DeviceTable, NewBootDropsPendingPacketsOfTheOldOne) {
  DeviceTable table;
  ASSERT_EQ(offer(table, packet(1, 9, 1, 0.1f, 10)), DropReason::kNone);
  ASSERT_EQ(offer(table, packet(1, 10, 1, 0.2f, 0)), DropReason::kNone);
  EXPECT_EQ(table.counts(0).pending, 0u);
  EXPECT_EQ(table.pendingBytes(), 0u);
  EXPECT_EQ(table.pendingDropped(PendingDrop::kNewBoot), 1u);
  table.applyPending(20, 20);
  EXPECT_FLOAT_EQ(gazeOf(table, 1), 0.2f);
}

TEST(DeviceTable, BoundsTheNumberOfDevices) {
  DeviceTable table(DeviceTableOptions{.max_devices = 2});
  EXPECT_EQ(offer(table, packet(1, 1, 1)), DropReason::kNone);
  EXPECT_EQ(offer(table, packet(2, 1, 1)), DropReason::kNone);
  // Both are fresh: neither is evicted for a newcomer.
  EXPECT_EQ(offer(table, packet(3, 1, 1)), DropReason::kTooManyDevices);
  EXPECT_EQ(table.find(3), nullptr);
  EXPECT_EQ(table.evicted(), 0u);
  EXPECT_EQ(offer(table, packet(1, 1, 2)), DropReason::kNone);
  EXPECT_FALSE(table.set(packet(4, 0, 0), Source::kUsb, 0, 1000));
  EXPECT_EQ(table.size(), 2u);
}

// A full table makes room by evicting the stale device seen longest ago, with its pending
// packets; a fresh device is never evicted.
TEST(DeviceTable, ANewDeviceEvictsTheStaleDeviceSeenLongestAgo) {
  DeviceTable table(DeviceTableOptions{.stale_after_us = 100, .max_devices = 3});
  ASSERT_EQ(offer(table, packet(1, 1, 1), 0), DropReason::kNone);
  ASSERT_EQ(offer(table, packet(2, 1, 1, 0.5f, /*frame=*/7), 10), DropReason::kNone);
  ASSERT_EQ(offer(table, packet(2, 1, 2, 0.5f, /*frame=*/8), 15), DropReason::kNone);
  ASSERT_EQ(offer(table, packet(3, 1, 1), 20), DropReason::kNone);
  ASSERT_EQ(offer(table, packet(1, 1, 2), 30), DropReason::kNone);  // 1 seen again: 2 is oldest
  const size_t bytes_of_2 = table.pendingBytes();
  ASSERT_GT(bytes_of_2, 0u);
  // Only a replay of device 3 later: a dropped packet does not count as seeing the device.
  ASSERT_EQ(offer(table, packet(3, 1, 1), 110), DropReason::kReplayed);
  EXPECT_EQ(offer(table, packet(4, 1, 1), 114), DropReason::kTooManyDevices);  // 2 is not stale
  ASSERT_EQ(offer(table, packet(4, 1, 1), 200), DropReason::kNone);            // now everyone is
  EXPECT_EQ(table.find(2), nullptr);
  EXPECT_EQ(table.evicted(), 1u);
  EXPECT_EQ(table.pendingDropped(PendingDrop::kEvicted), 2u);
  EXPECT_EQ(table.counts(200).pending, 0u);
  EXPECT_EQ(table.pendingBytes(), 0u);
  ASSERT_EQ(offer(table, packet(5, 1, 1), 201), DropReason::kNone);  // 3 (seen at 20) goes
  EXPECT_EQ(table.find(3), nullptr);
  EXPECT_NE(table.find(1), nullptr);
  EXPECT_EQ(offer(table, packet(6, 1, 1), 202), DropReason::kNone);  // then 1 (seen at 30)
  EXPECT_EQ(table.find(1), nullptr);
  EXPECT_EQ(offer(table, packet(7, 1, 1), 203), DropReason::kTooManyDevices);  // 4, 5, 6 fresh
  EXPECT_EQ(table.evicted(), 3u);
  const auto s = snapshot(table, 203);
  ASSERT_EQ(s.devices_size(), 3);
  EXPECT_EQ(s.devices(0).device_id(), 4u);
  EXPECT_EQ(s.devices(2).device_id(), 6u);
  EXPECT_EQ(s.primary_device_id(), 4u);
  // An evicted device that comes back is a new device.
  ASSERT_EQ(offer(table, packet(2, 1, 1), 400), DropReason::kNone);
  EXPECT_EQ(table.find(2)->sequence, 1u);
}

// The total cap: stale devices' packets go first, then the packets furthest ahead of any device;
// every drop is counted, and the bodies held never exceed the cap's worth of datagrams.
TEST(DeviceTable, TotalPendingCapDropsStaleDevicesPacketsFirstThenTheFurthestAhead) {
  DeviceTable table(DeviceTableOptions{.stale_after_us = 100, .max_pending_total = 8});
  ASSERT_EQ(offer(table, packet(1, 1, 1, 0.5f, 1), 0), DropReason::kNone);
  ASSERT_EQ(offer(table, packet(1, 1, 2, 0.5f, 2), 0), DropReason::kNone);
  for (uint64_t f = 1; f <= 6; ++f) {
    ASSERT_EQ(offer(table, packet(2, 1, f, 0.5f, f), 500), DropReason::kNone);
  }
  EXPECT_EQ(table.counts(500).pending, 8u);
  // The ninth: over the cap, which frees an eighth of itself, from the stale device 1 first.
  ASSERT_EQ(offer(table, packet(3, 1, 1, 0.5f, 50), 500), DropReason::kNone);
  EXPECT_EQ(table.pendingDropped(PendingDrop::kTotalCapStale), 2u);
  EXPECT_TRUE(table.find(1)->pending.empty());
  EXPECT_EQ(table.counts(500).pending, 7u);
  ASSERT_EQ(offer(table, packet(3, 1, 2, 0.5f, 51), 500), DropReason::kNone);
  EXPECT_EQ(table.counts(500).pending, 8u);
  // No stale device holds any: the furthest ahead of all go, device 3's frames 51 and 50.
  ASSERT_EQ(offer(table, packet(2, 1, 7, 0.5f, 7), 500), DropReason::kNone);
  EXPECT_EQ(table.pendingDropped(PendingDrop::kTotalCapAhead), 2u);
  EXPECT_TRUE(table.find(3)->pending.empty());
  EXPECT_EQ(pendingFrames(table, 2), (std::vector<uint64_t>{1, 2, 3, 4, 5, 6, 7}));
  EXPECT_EQ(table.counts(500).pending, 7u);
  EXPECT_EQ(table.pendingDropped(PendingDrop::kDeviceCap), 0u);
}

TEST(DeviceTable, TotalPendingCapBreaksTiesAtTheThresholdFrame) {
  DeviceTable table(DeviceTableOptions{.max_pending_total = 4});
  ASSERT_EQ(offer(table, packet(1, 1, 1, 0.5f, 1)), DropReason::kNone);
  ASSERT_EQ(offer(table, packet(1, 1, 2, 0.5f, 5)), DropReason::kNone);
  ASSERT_EQ(offer(table, packet(2, 1, 1, 0.5f, 1)), DropReason::kNone);
  ASSERT_EQ(offer(table, packet(2, 1, 2, 0.5f, 5)), DropReason::kNone);
  ASSERT_EQ(offer(table, packet(1, 1, 3, 0.5f, 3)), DropReason::kNone);
  // One of the two packets of frame 5 went, no more.
  EXPECT_EQ(table.counts(0).pending, 4u);
  EXPECT_EQ(table.pendingDropped(PendingDrop::kTotalCapAhead), 1u);
  EXPECT_EQ(table.find(1)->pending.size() + table.find(2)->pending.size(), 4u);
  EXPECT_EQ(table.find(1)->pending.front().frame, 1u);
  EXPECT_EQ(table.find(2)->pending.front().frame, 1u);
}

// Once a frame is latched, a packet for a frame more than max_frames_ahead beyond the newest
// latched one is refused (costing no table entry), and those kept from before are forgotten.
TEST(DeviceTable, FramesFarAheadOfTheNewestLatchedOneAreRefusedOnceAFrameIsLatched) {
  DeviceTable table(DeviceTableOptions{.max_frames_ahead = 100});
  constexpr uint64_t kFar = 1'000'000'000'000'000;
  ASSERT_EQ(offer(table, packet(1, 1, 1, 0.5f, kFar)), DropReason::kNone);  // nothing latched
  ASSERT_EQ(offer(table, packet(1, 1, 2, 0.5f, 150)), DropReason::kNone);
  ASSERT_EQ(offer(table, packet(1, 1, 3, 0.5f, 40)), DropReason::kNone);
  table.applyPending(50, 50);
  table.setNewestLatched(50);
  EXPECT_EQ(pendingFrames(table, 1), (std::vector<uint64_t>{40, 150}));
  EXPECT_EQ(table.pendingDropped(PendingDrop::kTooFarAhead), 1u);
  EXPECT_EQ(offer(table, packet(1, 1, 4, 0.5f, 151)), DropReason::kFrameTooFarAhead);
  EXPECT_EQ(offer(table, packet(9, 1, 1, 0.5f, kFar)), DropReason::kFrameTooFarAhead);
  EXPECT_EQ(table.find(9), nullptr);
  EXPECT_EQ(offer(table, packet(1, 1, 5, 0.5f, 149)), DropReason::kNone);
  EXPECT_EQ(offer(table, packet(1, 1, 6, 0.5f, 3)), DropReason::kNone);  // behind: kept
  // A new run (nothing latched) takes any frame again.
  table.setNewestLatched(0);
  EXPECT_EQ(offer(table, packet(1, 1, 7, 0.5f, kFar)), DropReason::kNone);
  table.setNewestLatched(1);
  EXPECT_EQ(table.pendingDropped(PendingDrop::kTooFarAhead), 4u);  // kFar twice, 150, 149
  EXPECT_EQ(pendingFrames(table, 1), (std::vector<uint64_t>{3, 40}));
}

// A flood of made-up devices with padded bodies and frames far ahead: the table holds at most
// max_devices devices and max_pending_total bodies of at most a datagram each.
TEST(DeviceTable, PendingBodiesStayWithinTheTotalCapTimesTheDatagramSize) {
  constexpr size_t kCap = 256;
  DeviceTable table(DeviceTableOptions{.max_pending_total = kCap, .max_devices = 100});
  std::mt19937 rng(3);
  const std::string padding(kMaxDatagramBytes, 'p');
  uint64_t offered = 0;
  for (uint32_t round = 1; round <= 30; ++round) {
    for (uint32_t id = 1; id <= 150; ++id) {
      const auto p = packet(id, 1, round, 0.5f, 999'999'999'999'000 + rng() % 1000);
      const std::string body = padding.substr(0, kMaxDatagramBytes - rng() % 100);
      const auto reason = table.offer(p, std::as_bytes(std::span(body.data(), body.size())),
                                      Source::kUdp, round, 1000);
      ASSERT_TRUE(reason == DropReason::kNone || reason == DropReason::kTooManyDevices);
      offered += reason == DropReason::kNone;
      ASSERT_LE(table.counts(round).pending, kCap);
      ASSERT_LE(table.pendingBytes(), kCap * kMaxDatagramBytes);
    }
  }
  EXPECT_EQ(table.size(), 100u);
  uint64_t dropped = 0;
  for (size_t i = 0; i < kPendingDropCount; ++i) {
    dropped += table.pendingDropped(static_cast<PendingDrop>(i));
  }
  // Every packet is either still pending, replaced one for its frame, or counted as dropped.
  EXPECT_LE(table.counts(30).pending + dropped, offered);
  EXPECT_GT(dropped, offered / 2);
  size_t bytes = 0;
  for (uint32_t id = 1; id <= 150; ++id) {
    if (const auto* d = table.find(id)) {
      for (const auto& p : d->pending) bytes += p.body.size();
    }
  }
  EXPECT_EQ(table.pendingBytes(), bytes);
  const std::string big(kMaxDatagramBytes + 1, 'b');
  EXPECT_EQ(table.offer(packet(1, 1, 100, 0.5f, 5),
                        std::as_bytes(std::span(big.data(), big.size())), Source::kUdp, 31, 1000),
            DropReason::kOversized);
}

// maxSnapshotBytes bounds a snapshot of devices at their largest, and closely.
TEST(DeviceTable, TheLargestSnapshotIsWithinMaxSnapshotBytes) {
  constexpr size_t kDevices = 50;
  DeviceTable table(DeviceTableOptions{.stale_after_us = 10, .max_devices = kDevices});
  const std::string body(kMaxDatagramBytes, 'b');
  for (uint32_t i = 0; i < kDevices; ++i) {
    auto p = packet(std::numeric_limits<uint32_t>::max() - i, 1, 1);
    p.set_send_time_us(1);  // the largest clock offset (saturated): a 10-byte varint
    ASSERT_EQ(table.offer(p, std::as_bytes(std::span(body.data(), body.size())), Source::kUdp, 0,
                          std::numeric_limits<uint64_t>::max()),
              DropReason::kNone);
  }
  // With the predicted gaze of as many devices as a snapshot carries, at their largest.
  v1::Snapshot predicted;
  for (size_t i = 0; i < kMaxPredictedDevices; ++i) {
    auto* e = predicted.add_predicted();
    e->set_device_id(std::numeric_limits<uint32_t>::max());
    e->set_gaze_x(0.5f);
    e->set_gaze_y(0.5f);
    e->set_movement("fixation");
    e->set_ahead_ms(1e300);
  }
  const std::string extra = predicted.SerializeAsString();
  EXPECT_EQ(extra.size(), kMaxPredictedDevices * maxPredictedEntryBytes());
  std::string bytes;
  table.writeSnapshot(std::numeric_limits<uint64_t>::max(), std::numeric_limits<uint64_t>::max(),
                      100, bytes, /*wrap_field=*/1, extra);
  EXPECT_LE(bytes.size(), maxSnapshotBytes(kDevices));
  EXPECT_GE(bytes.size() + 8, maxSnapshotBytes(kDevices));
  EXPECT_EQ(maxSnapshotBytes(kDevices) - maxSnapshotBytes(kDevices - 1), maxSnapshotEntryBytes());
}

TEST(DeviceTable, UsbStatesNeedNoSequence) {
  DeviceTable table;
  auto p = packet(4, 0, 0, 0.8f);
  table.set(p, Source::kUsb, 0, 77);
  p.set_gaze_x(0.9f);
  table.set(p, Source::kUsb, 10, 78);
  const auto s = snapshot(table, 10);
  ASSERT_EQ(s.devices_size(), 1);
  EXPECT_EQ(s.devices(0).source(), "usb");
  EXPECT_FLOAT_EQ(s.devices(0).packet().gaze_x(), 0.9f);
  EXPECT_EQ(s.devices(0).arrival_time_us(), 78u);
  // Its send time is stated's own clock: no device clock to place.
  EXPECT_EQ(s.devices(0).clock_offset_us(), 0);
  EXPECT_FALSE(table.find(4)->clock.known());
}

// A device whose clock is 7 s behind stated's: every snapshot carries stated's estimate of the
// offset (plus the smallest delay), and the device's send times placed on stated's clock by it
// lie at or before their arrivals.
TEST(DeviceTable, SnapshotCarriesEachDevicesClockOffset) {
  DeviceTable table;
  constexpr uint64_t kWall = 1'780'000'000'000'000;
  constexpr int64_t kBehind = 7'000'000;
  const uint64_t delays[] = {900, 300, 2500, 450};
  for (uint64_t i = 0; i < 4; ++i) {
    auto p = packet(3, 1, i + 1);
    const uint64_t stated_send = kWall + i * 10'000;
    p.set_send_time_us(stated_send - kBehind);
    ASSERT_EQ(offer(table, p, static_cast<int64_t>(i) * 10'000, stated_send + delays[i]),
              DropReason::kNone);
  }
  // Another device, 3 s ahead, one packet of 120 µs; a third with no send time at all.
  auto ahead = packet(5, 1, 1);
  ahead.set_send_time_us(kWall + 3'000'000);
  ASSERT_EQ(offer(table, ahead, 40'000, kWall + 120), DropReason::kNone);
  ASSERT_EQ(offer(table, packet(6, 1, 1), 40'000, kWall + 130), DropReason::kNone);

  std::string bytes;
  table.writeSnapshot(0, kWall, 40'000, bytes, /*wrap_field=*/1);
  v1::QueryResponse response;
  ASSERT_TRUE(response.ParseFromString(bytes));
  ASSERT_TRUE(response.has_snapshot());
  EXPECT_EQ(bytes, response.SerializeAsString());  // byte for byte protobuf's
  const auto& devices = response.snapshot().devices();
  ASSERT_EQ(devices.size(), 3);
  EXPECT_EQ(devices[0].device_id(), 3u);
  EXPECT_EQ(devices[0].clock_offset_us(), kBehind + 300);  // the smallest delay: 300 µs
  const auto& last = devices[0].packet();
  EXPECT_EQ(table.find(3)->clock.toLocalUs(last.send_time_us()), kWall + 30'000 + 300);
  EXPECT_LE(table.find(3)->clock.toLocalUs(last.send_time_us()), devices[0].arrival_time_us());
  EXPECT_EQ(devices[1].device_id(), 5u);
  EXPECT_EQ(devices[1].clock_offset_us(), -3'000'000 + 120);
  EXPECT_EQ(devices[2].device_id(), 6u);
  EXPECT_EQ(devices[2].clock_offset_us(), 0);
  EXPECT_FALSE(table.find(6)->clock.known());

  // A frame-locked packet moves the offset too, before its frame's state is applied.
  auto locked = packet(3, 1, 10, 0.5f, /*frame=*/5);
  locked.set_send_time_us(kWall + 50'000 - kBehind);
  ASSERT_EQ(offer(table, locked, 50'000, kWall + 50'000 + 100), DropReason::kNone);
  EXPECT_EQ(snapshot(table, 50'000).devices(0).clock_offset_us(), kBehind + 100);

  // A restart (new boot id) forgets the old boot's clock: now 1 s ahead.
  auto restarted = packet(3, 2, 1);
  restarted.set_send_time_us(kWall + 60'000 + 1'000'000);
  ASSERT_EQ(offer(table, restarted, 60'000, kWall + 60'000 + 700), DropReason::kNone);
  EXPECT_EQ(snapshot(table, 60'000).devices(0).clock_offset_us(), -1'000'000 + 700);
}

// What a snapshot must hold, built by protobuf from the table's devices (ids 0..max_id).
std::string referenceSnapshot(const DeviceTable& table, uint32_t max_id, uint64_t frame,
                              int64_t now_us) {
  v1::Snapshot s;
  s.set_frame(frame);
  s.set_latched_time_us(123);
  const DeviceTable::Device* primary = nullptr;
  const DeviceTable::Device* primary_stale = nullptr;
  for (uint32_t id = 0; id <= max_id; ++id) {
    const DeviceTable::Device* d = table.find(id);
    if (d == nullptr || !d->has_state) continue;
    const bool stale = table.isStale(*d, now_us);
    auto* ds = s.add_devices();
    ds->set_device_id(id);
    EXPECT_TRUE(ds->mutable_packet()->ParseFromString(std::string(d->body())));
    ds->set_arrival_time_us(d->arrival_wall_us);
    ds->set_stale(stale);
    ds->set_source(std::string(sourceName(d->source)));
    ds->set_clock_offset_us(d->clock.offsetUs());
    if (stale && primary_stale == nullptr) primary_stale = d;
    if (!stale && primary == nullptr) primary = d;
  }
  if (primary == nullptr) primary = primary_stale;
  if (primary != nullptr) s.set_primary_device_id(primary->id);
  return s.SerializeAsString();
}

// The table keeps the snapshot's entries in one block and writes a state over its old entry.
// Through every kind of change -- first states, states of another size (a gaze of 0 leaves its
// field out, a sequence number grows a byte), frame-locked packets applied later, devices going
// stale and coming back, USB states and a device changing source, clock offsets moving (varints
// of another length among them), restarts resetting them -- every snapshot is byte for byte the
// one protobuf writes from the devices.
// Returns the devices evicted meanwhile.
uint64_t checkSnapshotBlockThroughEveryKindOfChange(DeviceTableOptions options) {
  DeviceTable table(options);
  std::mt19937 rng(7);
  std::map<uint32_t, uint64_t> sequence;
  int64_t now = 0;
  uint64_t frame = 0;
  constexpr uint32_t kMaxId = 40;
  for (int step = 0; step < 6000; ++step) {
    const uint32_t id = static_cast<uint32_t>(rng() % (kMaxId + 1));
    const unsigned kind = rng() % 40;
    now += static_cast<int64_t>(rng() % 10);
    if (kind == 0) now += 1500;  // everyone not heard from since goes stale
    uint64_t& seq = sequence[id];
    seq += kind == 1 ? 200 : 1;
    // kind 6: another boot id, a restart (and the next packet of boot 1 another).
    auto p = packet(id, kind == 6 ? 2 : 1, seq, static_cast<float>(rng() % 3) / 2.0f);
    if (kind == 2) p.set_frame(frame + 1 + rng() % 3);
    // 1 ms a step: the clock offsets' 2 s window moves on every 2,000 steps.
    const uint64_t wall = 10'000'000'000 + static_cast<uint64_t>(step) * 1000;
    // Offsets from -50 to 150 µs (1- and 2-byte varints), now and then 10^9 µs off either way
    // (5 bytes), or no send time at all.
    uint64_t send = wall + 50 - rng() % 200;
    if (kind == 7) send -= 1'000'000'000;
    if (kind == 9) send += 1'000'000'000;
    p.set_send_time_us(kind == 8 ? 0 : send);
    if (kind == 3) {
      table.set(p, Source::kUsb, now, wall);
    } else {
      offer(table, p, now, wall);
    }
    if (kind == 4) {
      ++frame;
      table.applyPending(frame, frame > 8 ? frame - 8 : 1);
    }
    if (step % 5 == 0) {
      std::string bytes;
      table.writeSnapshot(frame, 123, now, bytes);
      if (bytes != referenceSnapshot(table, kMaxId, frame, now)) {
        ADD_FAILURE() << "step " << step << ": the snapshot is not protobuf's";
        return table.evicted();
      }
    }
  }
  // Time alone makes every device stale, and the block follows.
  std::string bytes;
  table.writeSnapshot(frame, 123, now + 5000, bytes);
  EXPECT_EQ(bytes, referenceSnapshot(table, kMaxId, frame, now + 5000));
  v1::Snapshot s;
  EXPECT_TRUE(s.ParseFromString(bytes));
  EXPECT_GT(s.devices_size(), static_cast<int>(std::min<size_t>(30, options.max_devices - 8)));
  for (const auto& d : s.devices()) EXPECT_TRUE(d.stale());
  return table.evicted();
}

TEST(DeviceTable, SnapshotBlockStaysExactThroughEveryKindOfChange) {
  checkSnapshotBlockThroughEveryKindOfChange(DeviceTableOptions{.stale_after_us = 1000});
}

// The same with devices evicted and pending packets shed all along.
TEST(DeviceTable, SnapshotBlockStaysExactWhileDevicesAreEvicted) {
  EXPECT_GT(checkSnapshotBlockThroughEveryKindOfChange(DeviceTableOptions{
                .stale_after_us = 1000, .max_pending_total = 6, .max_devices = 32}),
            10u);
}

}  // namespace
}  // namespace metawall::state

#include "metawall/state/device_table.h"

#include <gtest/gtest.h>

#include <string>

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
  // A recorded packet of the boot it left cannot reset its sequence.
  EXPECT_EQ(offer(table, packet(1, 9, 5000)), DropReason::kReplayed);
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
  table.applyPending(3);
  EXPECT_FLOAT_EQ(gazeOf(table, 1), 0.3f);
  EXPECT_EQ(table.counts(0).pending, 2u);
  table.applyPending(3);  // nothing new for frame 3
  EXPECT_FLOAT_EQ(gazeOf(table, 1), 0.3f);
  table.applyPending(100);
  EXPECT_FLOAT_EQ(gazeOf(table, 1), 0.5f);
  EXPECT_EQ(table.counts(0).pending, 0u);
}

TEST(DeviceTable, FrameLockedResendOfSameFrameReplacesAndOutOfOrderFramesSort) {
  DeviceTable table;
  ASSERT_EQ(offer(table, packet(1, 9, 1, 0.1f, 4)), DropReason::kNone);
  ASSERT_EQ(offer(table, packet(1, 9, 2, 0.2f, 2)), DropReason::kNone);
  ASSERT_EQ(offer(table, packet(1, 9, 3, 0.4f, 4)), DropReason::kNone);
  EXPECT_EQ(table.counts(0).pending, 2u);
  table.applyPending(2);
  EXPECT_FLOAT_EQ(gazeOf(table, 1), 0.2f);
  table.applyPending(4);
  EXPECT_FLOAT_EQ(gazeOf(table, 1), 0.4f);
}

TEST(DeviceTable, PendingPacketsAreBoundedOldestDroppedFirst) {
  DeviceTable table(DeviceTableOptions{.max_pending_per_device = 4});
  for (uint64_t f = 1; f <= 10; ++f) {
    ASSERT_EQ(offer(table, packet(1, 9, f, 0.01f * static_cast<float>(f), f)), DropReason::kNone);
  }
  EXPECT_EQ(table.counts(0).pending, 4u);
  table.applyPending(6);
  EXPECT_FALSE(table.find(1)->has_state);  // frames 1..6 were dropped
  table.applyPending(7);
  EXPECT_FLOAT_EQ(gazeOf(table, 1), 0.07f);
}

TEST(DeviceTable, NewBootDropsPendingPacketsOfTheOldOne) {
  DeviceTable table;
  ASSERT_EQ(offer(table, packet(1, 9, 1, 0.1f, 10)), DropReason::kNone);
  ASSERT_EQ(offer(table, packet(1, 10, 1, 0.2f, 0)), DropReason::kNone);
  EXPECT_EQ(table.counts(0).pending, 0u);
  table.applyPending(20);
  EXPECT_FLOAT_EQ(gazeOf(table, 1), 0.2f);
}

TEST(DeviceTable, BoundsTheNumberOfDevices) {
  DeviceTable table(DeviceTableOptions{.max_devices = 2});
  EXPECT_EQ(offer(table, packet(1, 1, 1)), DropReason::kNone);
  EXPECT_EQ(offer(table, packet(2, 1, 1)), DropReason::kNone);
  EXPECT_EQ(offer(table, packet(3, 1, 1)), DropReason::kUnknownDevice);
  EXPECT_EQ(offer(table, packet(1, 1, 2)), DropReason::kNone);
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
}

}  // namespace
}  // namespace metawall::state

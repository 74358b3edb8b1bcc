#include "metawall/handheld/packet_sequencer.h"

#include <gtest/gtest.h>

#include <set>

#include "metawall/handheld/orbit.h"
#include "metawall/state/packet_codec.h"

namespace metawall::handheld {
namespace {

std::span<const std::byte> bytesOf(const std::string& s) {
  return std::as_bytes(std::span(s.data(), s.size()));
}

TEST(PacketSequencer, NumbersPacketsFromOneAndCarriesTheState) {
  PacketSequencer sequencer(7, 0xABCDEF0123456789ULL);
  const HandheldState state = orbitState(100);
  v1::HandheldPacket packet;
  for (uint64_t i = 1; i <= 5; ++i) {
    EXPECT_EQ(sequencer.nextSequence(), i);
    sequencer.next(state, i == 5 ? 42 : 0, 1'000'000 + i, packet);
    EXPECT_EQ(packet.sequence(), i);
  }
  EXPECT_EQ(packet.version(), 1u);
  EXPECT_EQ(packet.device_id(), 7u);
  EXPECT_EQ(packet.boot_id(), 0xABCDEF0123456789ULL);
  EXPECT_EQ(packet.send_time_us(), 1'000'005u);
  EXPECT_EQ(packet.frame(), 42u);
  EXPECT_FLOAT_EQ(packet.gaze_x(), static_cast<float>(state.gaze_x));
  EXPECT_FLOAT_EQ(packet.gaze_y(), static_cast<float>(state.gaze_y));
  ASSERT_EQ(packet.axes_size(), 3);
  for (int i = 0; i < 3; ++i) {
    EXPECT_FLOAT_EQ(packet.axes(i).x(), static_cast<float>(state.axes[static_cast<size_t>(i)].x));
    EXPECT_FLOAT_EQ(packet.axes(i).y(), static_cast<float>(state.axes[static_cast<size_t>(i)].y));
  }
  EXPECT_FLOAT_EQ(packet.zoom(), static_cast<float>(state.zoom));
}

TEST(PacketSequencer, BootIdsAreRandomAndNonZero) {
  std::set<uint64_t> ids;
  for (int i = 0; i < 100; ++i) ids.insert(randomBootId());
  EXPECT_EQ(ids.size(), 100u);
  EXPECT_EQ(ids.count(0), 0u);
}

TEST(PacketSequencer, SealedPacketOpensUnderTheDeviceKeyOnly) {
  PacketSequencer sequencer(3, 99);
  v1::HandheldPacket packet;
  sequencer.next(orbitState(5), 0, 123, packet);
  const std::vector<uint8_t> key(32, 0x5a), other(32, 0x11);
  const std::string sealed = state::sealPacket(packet, key);

  state::KeyTable keys{{3, key}};
  v1::HandheldPacket opened;
  ASSERT_EQ(state::openPacket(bytesOf(sealed), &keys, opened), state::DropReason::kNone);
  EXPECT_EQ(opened.SerializeAsString(), packet.SerializeAsString());

  state::KeyTable wrong{{3, other}};
  EXPECT_EQ(state::openPacket(bytesOf(sealed), &wrong, opened), state::DropReason::kBadMac);
  const std::string unsigned_packet = state::sealPacket(packet, {});
  EXPECT_EQ(state::openPacket(bytesOf(unsigned_packet), &keys, opened),
            state::DropReason::kUnsigned);
  EXPECT_EQ(state::openPacket(bytesOf(unsigned_packet), nullptr, opened), state::DropReason::kNone);
}

}  // namespace
}  // namespace metawall::handheld

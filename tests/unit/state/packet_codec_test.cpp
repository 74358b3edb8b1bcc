#include "metawall/state/packet_codec.h"

#include <gtest/gtest.h>

#include <string>
#include <vector>

#include "temp_dir.h"

namespace metawall::state {
namespace {

std::span<const std::byte> bytes(const std::string& s) {
  return {reinterpret_cast<const std::byte*>(s.data()), s.size()};
}

v1::HandheldPacket samplePacket(uint32_t device = 7) {
  v1::HandheldPacket p;
  p.set_version(kWireVersion);
  p.set_device_id(device);
  p.set_boot_id(0x1122334455667788ull);
  p.set_sequence(42);
  p.set_send_time_us(1'700'000'000'000'000ull);
  p.set_gaze_x(0.25f);
  p.set_gaze_y(0.75f);
  for (int i = 0; i < 3; ++i) {
    auto* a = p.add_axes();
    a->set_x(i == 0 ? 1.f : 0.f);
    a->set_y(i == 1 ? 1.f : 0.f);
  }
  p.set_zoom(1.5f);
  p.set_buttons(5);
  return p;
}

const std::vector<uint8_t> kKey(32, 0x5a);

KeyTable keysFor(uint32_t device) {
  return KeyTable{{device, kKey}};
}

TEST(PacketCodec, SealedPacketIsASignedPacketWithHmacOfBody) {
  const auto packet = samplePacket();
  const std::string sealed = sealPacket(packet, kKey);
  v1::SignedPacket signed_packet;
  ASSERT_TRUE(signed_packet.ParseFromString(sealed));
  EXPECT_EQ(signed_packet.body(), packet.SerializeAsString());
  const Mac mac = HmacSha256(kKey).compute(bytes(signed_packet.body()));
  EXPECT_EQ(signed_packet.mac(), std::string(mac.begin(), mac.end()));
  // Byte for byte what protobuf writes.
  EXPECT_EQ(sealed, signed_packet.SerializeAsString());
}

TEST(PacketCodec, UnsignedSealHasNoMac) {
  v1::SignedPacket signed_packet;
  ASSERT_TRUE(signed_packet.ParseFromString(sealPacket(samplePacket(), {})));
  EXPECT_TRUE(signed_packet.mac().empty());
}

TEST(PacketCodec, OpensSignedPacketWithItsKey) {
  const auto keys = keysFor(7);
  v1::HandheldPacket out;
  ASSERT_EQ(openPacket(bytes(sealPacket(samplePacket(), kKey)), &keys, out), DropReason::kNone);
  EXPECT_EQ(out.SerializeAsString(), samplePacket().SerializeAsString());
  const PacketOpener opener(keys);
  out.Clear();
  std::span<const std::byte> body;
  const std::string sealed = sealPacket(samplePacket(), kKey);
  ASSERT_EQ(opener.open(bytes(sealed), out, &body), DropReason::kNone);
  EXPECT_EQ(std::string(reinterpret_cast<const char*>(body.data()), body.size()),
            samplePacket().SerializeAsString());
}

TEST(PacketCodec, WithoutKeysAcceptsUnsignedAndIgnoresMac) {
  v1::HandheldPacket out;
  EXPECT_EQ(openPacket(bytes(sealPacket(samplePacket(), {})), nullptr, out), DropReason::kNone);
  const KeyTable none;
  EXPECT_EQ(openPacket(bytes(sealPacket(samplePacket(), kKey)), &none, out), DropReason::kNone);
}

TEST(PacketCodec, RejectsUnsignedPacketWhenKeysConfigured) {
  const auto keys = keysFor(7);
  v1::HandheldPacket out;
  EXPECT_EQ(openPacket(bytes(sealPacket(samplePacket(), {})), &keys, out), DropReason::kUnsigned);
}

TEST(PacketCodec, RejectsWrongKeyAndTamperedBody) {
  const auto keys = keysFor(7);
  const std::vector<uint8_t> other(32, 0x11);
  v1::HandheldPacket out;
  EXPECT_EQ(openPacket(bytes(sealPacket(samplePacket(), other)), &keys, out), DropReason::kBadMac);
  std::string sealed = sealPacket(samplePacket(), kKey);
  // Flip a bit of the gaze inside the body: still a valid packet, but no longer the signed one.
  v1::SignedPacket sp;
  ASSERT_TRUE(sp.ParseFromString(sealed));
  v1::HandheldPacket changed = samplePacket();
  changed.set_gaze_x(0.5f);
  sp.set_body(changed.SerializeAsString());
  EXPECT_EQ(openPacket(bytes(sp.SerializeAsString()), &keys, out), DropReason::kBadMac);
  sp.set_mac("short");
  EXPECT_EQ(openPacket(bytes(sp.SerializeAsString()), &keys, out), DropReason::kBadMac);
}

TEST(PacketCodec, RejectsDeviceWithoutKey) {
  const auto keys = keysFor(7);
  v1::HandheldPacket out;
  EXPECT_EQ(openPacket(bytes(sealPacket(samplePacket(8), kKey)), &keys, out),
            DropReason::kUnknownDevice);
}

TEST(PacketCodec, RejectsOtherWireVersions) {
  auto packet = samplePacket();
  for (uint32_t version : {0u, 2u, 1000u}) {
    packet.set_version(version);
    v1::HandheldPacket out;
    EXPECT_EQ(openPacket(bytes(sealPacket(packet, {})), nullptr, out), DropReason::kBadVersion)
        << version;
  }
}

TEST(PacketCodec, RejectsEveryTruncationOfASignedPacket) {
  const auto keys = keysFor(7);
  const std::string sealed = sealPacket(samplePacket(), kKey);
  for (size_t n = 0; n < sealed.size(); ++n) {
    const std::string cut = sealed.substr(0, n);
    v1::HandheldPacket out;
    const DropReason with_keys = openPacket(bytes(cut), &keys, out);
    EXPECT_NE(with_keys, DropReason::kNone) << "cut at " << n;
    const DropReason without = openPacket(bytes(cut), nullptr, out);
    // Only a cut that removes exactly the mac leaves a whole unsigned packet.
    if (n == sealed.size() - kMacBytes - 2) {
      EXPECT_EQ(without, DropReason::kNone);
    } else {
      EXPECT_NE(without, DropReason::kNone) << "cut at " << n;
    }
  }
  v1::HandheldPacket out;
  EXPECT_EQ(openPacket(bytes(sealed.substr(0, 5)), &keys, out), DropReason::kTruncated);
  EXPECT_EQ(openPacket({}, &keys, out), DropReason::kTruncated);
}

TEST(PacketCodec, RejectsOversizedDatagram) {
  const std::string big(kMaxDatagramBytes + 1, '\0');
  v1::HandheldPacket out;
  EXPECT_EQ(openPacket(bytes(big), nullptr, out), DropReason::kOversized);
}

TEST(PacketCodec, RejectsGarbageAndNonFiniteNumbers) {
  v1::HandheldPacket out;
  EXPECT_EQ(openPacket(bytes(std::string("\x0b\x00", 2)), nullptr, out),
            DropReason::kMalformed);  // group wire type
  EXPECT_EQ(openPacket(bytes(std::string("\x08\x01", 2)), nullptr, out),
            DropReason::kMalformed);  // body as a varint
  v1::SignedPacket sp;
  sp.set_body("\xff\xff\xff");
  EXPECT_EQ(openPacket(bytes(sp.SerializeAsString()), nullptr, out), DropReason::kMalformed);
  auto packet = samplePacket();
  packet.set_gaze_x(std::numeric_limits<float>::quiet_NaN());
  EXPECT_EQ(openPacket(bytes(sealPacket(packet, {})), nullptr, out), DropReason::kMalformed);
  packet = samplePacket();
  packet.mutable_axes(2)->set_y(std::numeric_limits<float>::infinity());
  EXPECT_EQ(openPacket(bytes(sealPacket(packet, {})), nullptr, out), DropReason::kMalformed);
  // A head tracker's pose, as a bridge sends it: finite passes, NaN anywhere in it is dropped.
  packet = samplePacket();
  packet.set_carries(v1::CARRIES_HEAD);
  packet.mutable_head()->set_z_m(2.0f);
  EXPECT_EQ(openPacket(bytes(sealPacket(packet, {})), nullptr, out), DropReason::kNone);
  EXPECT_FLOAT_EQ(out.head().z_m(), 2.0f);
  packet.mutable_head()->set_roll_deg(std::numeric_limits<float>::quiet_NaN());
  EXPECT_EQ(openPacket(bytes(sealPacket(packet, {})), nullptr, out), DropReason::kMalformed);
}

TEST(PacketCodec, DropReasonsHaveMetricLabels) {
  EXPECT_EQ(dropReasonName(DropReason::kBadMac), "bad_mac");
  EXPECT_EQ(dropReasonName(DropReason::kBadVersion), "bad_version");
  EXPECT_EQ(dropReasonName(DropReason::kRateLimited), "rate_limited");
  EXPECT_EQ(dropReasonName(DropReason::kUnknownDevice), "unknown_device");
}

TEST(KeysFile, ParsesDevicesCommentsAndBlankLines) {
  auto keys = parseKeys(
      "# wall keys\n\n1 000102030405060708090a0b0c0d0e0f\n  2\tAABBCCDDEEFF00112233445566778899  "
      "# pad 2\n",
      "keys.txt");
  ASSERT_TRUE(keys) << keys.error().message();
  ASSERT_EQ(keys->size(), 2u);
  EXPECT_EQ(keys->at(1).size(), 16u);
  EXPECT_EQ(keys->at(1)[15], 0x0f);
  EXPECT_EQ(keys->at(2)[0], 0xaa);
}

TEST(KeysFile, ErrorsNameFileAndLine) {
  struct Case {
    const char* text;
    const char* message;
  };
  const Case cases[] = {
      {"1 0011\n", "keys.txt:1: key of device 1 is 2 bytes, expected 16..64"},
      {"\n\nx 000102030405060708090a0b0c0d0e0f\n", "keys.txt:3: device id 'x' is not a number"},
      {"1 000102030405060708090a0b0c0d0e0g\n", "keys.txt:1: key of device 1 is not hex"},
      {"1\n", "keys.txt:1: expected 'DEVICE_ID HEXKEY'"},
      {"1 000102030405060708090a0b0c0d0e0f 3\n", "keys.txt:1: expected 'DEVICE_ID HEXKEY'"},
      {"1 000102030405060708090a0b0c0d0e0\n", "keys.txt:1: key of device 1 has an odd number"},
      {"1 000102030405060708090a0b0c0d0e0f\n1 000102030405060708090a0b0c0d0e0f\n",
       "keys.txt:2: device 1 has a key already"},
  };
  for (const auto& c : cases) {
    auto keys = parseKeys(c.text, "keys.txt");
    ASSERT_FALSE(keys) << c.text;
    EXPECT_NE(keys.error().message().find(c.message), std::string::npos) << keys.error().message();
  }
}

TEST(KeysFile, LoadsFromDiskAndNamesMissingFile) {
  testing::TempDir dir;
  const auto path = testing::writeFile(dir.file("keys.txt"), "9 " + std::string(128, 'f') + "\n");
  auto keys = loadKeysFile(path);
  ASSERT_TRUE(keys) << keys.error().message();
  EXPECT_EQ(keys->at(9).size(), 64u);
  auto missing = loadKeysFile(dir.file("nope.txt"));
  ASSERT_FALSE(missing);
  EXPECT_NE(missing.error().message().find("nope.txt"), std::string::npos);
}

}  // namespace
}  // namespace metawall::state

// The handheld wire format (docs/ARCHITECTURE.md "Interfaces that stay stable";
// proto/metawall/v1/handheld.proto): a UDP datagram is one serialized v1::SignedPacket whose `body`
// is a serialized v1::HandheldPacket and whose `mac` is HMAC-SHA256(key of the device, body), empty
// when the wall runs without keys.
//
// Handhelds seal packets (sealPacket); metawall-stated opens them (PacketOpener on its hot path,
// openPacket elsewhere). Opening never trusts the datagram: every way it can be wrong maps to a
// DropReason that stated counts under dropReasonName() (docs/ARCHITECTURE.md: bad network input is
// dropped and counted, never fatal).
#pragma once

#include <cstddef>
#include <cstdint>
#include <map>
#include <memory>
#include <span>
#include <string>
#include <string_view>
#include <unordered_map>
#include <vector>

#include "metawall/auth/hmac_sha256.h"
#include "metawall/core/result.h"
#include "metawall/v1/handheld.pb.h"

namespace metawall::state {

// The packet MAC is auth's HMAC-SHA256.
using auth::HmacSha256;
using auth::kMacBytes;
using auth::Mac;

// The wire version this build speaks (HandheldPacket.version).
inline constexpr uint32_t kWireVersion = 1;
// Largest datagram accepted. A 3-D packet is about 80 bytes; 1 KiB leaves room for many axes.
inline constexpr size_t kMaxDatagramBytes = 1024;
// Key sizes a keys file may give, in bytes.
inline constexpr size_t kMinKeyBytes = 16;
inline constexpr size_t kMaxKeyBytes = 64;

// Device id -> HMAC key bytes.
using KeyTable = std::map<uint32_t, std::vector<uint8_t>>;

// Reads a keys file: one device per line "DEVICE_ID HEXKEY" (key 16..64 bytes as hex, upper or
// lower case), '#' starts a comment, blank lines are allowed, each device at most once. Errors
// name the file and the line: "keys.txt:3: key of device 7 is 10 bytes, expected 16..64".
core::Result<KeyTable> loadKeysFile(const std::string& path);
// The same from text in memory; `name` stands for the file in messages.
core::Result<KeyTable> parseKeys(std::string_view text, std::string_view name);

// Serialized v1::SignedPacket of `packet`: body = packet serialized, mac = HMAC-SHA256(key, body);
// the mac is empty when `key` is empty (a wall without keys).
std::string sealPacket(const v1::HandheldPacket& packet, std::span<const uint8_t> key);
// The same with a precomputed key (handhelds and the load generator seal many packets), written
// into `out` (its capacity is reused). `key` nullptr: unsigned.
void sealPacket(const v1::HandheldPacket& packet, const HmacSha256* key, std::string& out);

// Why a datagram was dropped. kNone: accepted. The reasons after kBadMac are decided by stated's
// state (DeviceTable, SourceRateLimiter), not by opening.
enum class DropReason {
  kNone,
  kTruncated,         // empty, or a field runs past the end of the datagram
  kOversized,         // longer than kMaxDatagramBytes
  kMalformed,         // not a SignedPacket / HandheldPacket, or a non-finite number in it
  kBadVersion,        // HandheldPacket.version != kWireVersion
  kUnsigned,          // keys configured, but the packet has no mac
  kBadMac,            // keys configured, and the mac is not the device key's HMAC of the body
  kUnknownDevice,     // keys configured, and the device has no key
  kReplayed,          // sequence not above the newest of its boot
  kOldBoot,           // keys configured: a boot id other than the device's newest, sent no later
                      // than the device's newest accepted packet (device_table.h)
  kClockSkew,         // keys configured: send_time_us farther from stated's clock than the skew
  kRateLimited,       // its source address sent more than its share
  kTooManyDevices,    // a new device while the table is full and none of its devices is stale
                      // (DeviceTableOptions::max_devices)
  kFrameTooFarAhead,  // a frame-locked packet for a frame too far ahead of the newest latched
                      // one (DeviceTableOptions::max_frames_ahead)
  kCount,             // number of reasons, not a reason
};
inline constexpr size_t kDropReasonCount = static_cast<size_t>(DropReason::kCount);

// Metric label of a reason: "none", "truncated", "oversized", "malformed", "bad_version",
// "unsigned", "bad_mac", "unknown_device", "replayed", "old_boot", "clock_skew", "rate_limited",
// "too_many_devices", "frame_too_far_ahead".
std::string_view dropReasonName(DropReason reason);

// Decodes and authenticates one datagram into `out` (cleared first; on a drop its contents are
// unspecified). `keys` nullptr or empty: unsigned packets are accepted and a mac, if any, is
// ignored. Checks in order: size, framing, version, then (with keys) device, mac presence, mac.
// Computes the key's HMAC state per call; use PacketOpener for many packets.
DropReason openPacket(std::span<const std::byte> datagram, const KeyTable* keys,
                      v1::HandheldPacket& out);

// openPacket with each device's HMAC state computed once, for stated's packet path: no
// allocation per packet once `out`'s repeated fields have grown to their size. Not thread-safe
// (one per loop); const methods are.
class PacketOpener {
 public:
  // `keys` empty: unsigned packets are accepted.
  explicit PacketOpener(const KeyTable& keys);
  // Like openPacket; `body`, when given, is set to the HandheldPacket bytes inside `datagram`.
  DropReason open(std::span<const std::byte> datagram, v1::HandheldPacket& out,
                  std::span<const std::byte>* body = nullptr) const;
  bool requiresSignatures() const { return !keys_.empty(); }

 private:
  std::unordered_map<uint32_t, HmacSha256> keys_;
};

}  // namespace metawall::state

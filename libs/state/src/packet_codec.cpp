#include "metawall/state/packet_codec.h"

#include <fmt/format.h>

#include <array>
#include <cmath>
#include <fstream>
#include <set>
#include <sstream>

#include "metawall/core/text.h"
#include "wire.h"

namespace metawall::state {

namespace {

// SignedPacket's fields as protobuf's wire format spells them (field << 3 | wire type 2).
constexpr uint8_t kBodyTag = (1 << 3) | 2;
constexpr uint8_t kMacTag = (2 << 3) | 2;

// Reads a base-128 varint at `p`; returns false when it runs past `end` or is longer than ten
// bytes (no uint64 is).
bool readVarint(const uint8_t*& p, const uint8_t* end, uint64_t& value) {
  value = 0;
  for (int shift = 0; shift < 70; shift += 7) {
    if (p == end) return false;
    const uint8_t byte = *p++;
    value |= static_cast<uint64_t>(byte & 0x7f) << shift;
    if ((byte & 0x80) == 0) return true;
  }
  return false;
}

struct SignedView {
  std::span<const std::byte> body;
  std::span<const std::byte> mac;
};

// Splits a serialized SignedPacket without copying or allocating. Unknown fields are skipped, as
// protobuf would; groups and reserved wire types are malformed.
DropReason splitSigned(std::span<const std::byte> datagram, SignedView& view) {
  if (datagram.empty()) return DropReason::kTruncated;
  if (datagram.size() > kMaxDatagramBytes) return DropReason::kOversized;
  const auto* p = reinterpret_cast<const uint8_t*>(datagram.data());
  const auto* end = p + datagram.size();
  view = {};
  while (p != end) {
    uint64_t tag = 0;
    if (!readVarint(p, end, tag)) return DropReason::kTruncated;
    const uint64_t field = tag >> 3;
    const uint32_t wire_type = tag & 7;
    if (field == 0 || field > 0x1fffffff) return DropReason::kMalformed;
    switch (wire_type) {
      case 0: {
        uint64_t ignored = 0;
        if (!readVarint(p, end, ignored)) return DropReason::kTruncated;
        if (field == 1 || field == 2) return DropReason::kMalformed;
        break;
      }
      case 1:
        if (end - p < 8) return DropReason::kTruncated;
        if (field == 1 || field == 2) return DropReason::kMalformed;
        p += 8;
        break;
      case 5:
        if (end - p < 4) return DropReason::kTruncated;
        if (field == 1 || field == 2) return DropReason::kMalformed;
        p += 4;
        break;
      case 2: {
        uint64_t length = 0;
        if (!readVarint(p, end, length)) return DropReason::kTruncated;
        if (length > static_cast<uint64_t>(end - p)) return DropReason::kTruncated;
        const std::span<const std::byte> bytes(reinterpret_cast<const std::byte*>(p), length);
        if (tag == kBodyTag) view.body = bytes;
        if (tag == kMacTag) view.mac = bytes;
        p += length;
        break;
      }
      default:
        return DropReason::kMalformed;
    }
  }
  return DropReason::kNone;
}

bool finite(const v1::HandheldPacket& packet) {
  if (!std::isfinite(packet.gaze_x()) || !std::isfinite(packet.gaze_y()) ||
      !std::isfinite(packet.zoom())) {
    return false;
  }
  for (const auto& axis : packet.axes()) {
    if (!std::isfinite(axis.x()) || !std::isfinite(axis.y())) return false;
  }
  if (packet.has_head()) {
    const auto& h = packet.head();
    for (const float v : {h.x_m(), h.y_m(), h.z_m(), h.yaw_deg(), h.pitch_deg(), h.roll_deg()}) {
      if (!std::isfinite(v)) return false;
    }
  }
  return true;
}

// Framing, body and version: what opening checks with or without keys.
DropReason decode(std::span<const std::byte> datagram, SignedView& view, v1::HandheldPacket& out) {
  if (const DropReason r = splitSigned(datagram, view); r != DropReason::kNone) return r;
  if (!out.ParseFromArray(view.body.data(), static_cast<int>(view.body.size()))) {
    return DropReason::kMalformed;
  }
  if (out.version() != kWireVersion) return DropReason::kBadVersion;
  if (!finite(out)) return DropReason::kMalformed;
  return DropReason::kNone;
}

}  // namespace

std::string_view dropReasonName(DropReason reason) {
  switch (reason) {
    case DropReason::kNone:
      return "none";
    case DropReason::kTruncated:
      return "truncated";
    case DropReason::kOversized:
      return "oversized";
    case DropReason::kMalformed:
      return "malformed";
    case DropReason::kBadVersion:
      return "bad_version";
    case DropReason::kUnsigned:
      return "unsigned";
    case DropReason::kBadMac:
      return "bad_mac";
    case DropReason::kUnknownDevice:
      return "unknown_device";
    case DropReason::kReplayed:
      return "replayed";
    case DropReason::kOldBoot:
      return "old_boot";
    case DropReason::kClockSkew:
      return "clock_skew";
    case DropReason::kRateLimited:
      return "rate_limited";
    case DropReason::kTooManyDevices:
      return "too_many_devices";
    case DropReason::kFrameTooFarAhead:
      return "frame_too_far_ahead";
    case DropReason::kCount:
      break;
  }
  return "unknown";
}

core::Result<KeyTable> parseKeys(std::string_view text, std::string_view name) {
  KeyTable keys;
  size_t line_number = 0;
  size_t pos = 0;
  while (pos <= text.size()) {
    const size_t newline = text.find('\n', pos);
    std::string_view line =
        text.substr(pos, newline == std::string_view::npos ? text.size() - pos : newline - pos);
    pos = newline == std::string_view::npos ? text.size() + 1 : newline + 1;
    ++line_number;
    if (const auto hash = line.find('#'); hash != std::string_view::npos)
      line = line.substr(0, hash);
    line = core::trim(line, " \t\r");
    if (line.empty()) continue;
    const auto where = [&](const std::string& what) {
      return core::Error(fmt::format("{}:{}: {}", name, line_number, what));
    };
    const auto space = line.find_first_of(" \t");
    if (space == std::string_view::npos) {
      return where(fmt::format("expected 'DEVICE_ID HEXKEY', got '{}'", line));
    }
    const std::string_view id_text = line.substr(0, space);
    const std::string_view hex = core::trim(line.substr(space), " \t\r");
    if (hex.find_first_of(" \t") != std::string_view::npos) {
      return where(fmt::format("expected 'DEVICE_ID HEXKEY', got '{}'", line));
    }
    const std::optional<uint32_t> parsed_id = core::parseInt<uint32_t>(id_text);
    if (!parsed_id) {
      return where(fmt::format("device id '{}' is not a number in 0..4294967295", id_text));
    }
    const uint32_t id = *parsed_id;
    if (hex.size() % 2 != 0) {
      return where(fmt::format("key of device {} has an odd number of hex digits", id));
    }
    std::vector<uint8_t> key;
    if (const size_t bad = core::appendHexBytes(hex, key); bad != std::string::npos) {
      return where(fmt::format("key of device {} is not hex: '{}'", id, hex.substr(bad, 2)));
    }
    if (key.size() < kMinKeyBytes || key.size() > kMaxKeyBytes) {
      return where(fmt::format("key of device {} is {} bytes, expected {}..{}", id, key.size(),
                               kMinKeyBytes, kMaxKeyBytes));
    }
    if (!keys.emplace(id, std::move(key)).second) {
      return where(fmt::format("device {} has a key already", id));
    }
  }
  return keys;
}

core::Result<KeyTable> loadKeysFile(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) return core::Error(fmt::format("{}: cannot open keys file", path));
  std::ostringstream text;
  text << in.rdbuf();
  if (in.bad()) return core::Error(fmt::format("{}: cannot read keys file", path));
  return parseKeys(text.str(), path);
}

void sealPacket(const v1::HandheldPacket& packet, const HmacSha256* key, std::string& out) {
  const size_t body_size = packet.ByteSizeLong();
  out.clear();
  out.push_back(static_cast<char>(kBodyTag));
  wire::appendVarint(out, body_size);
  const size_t body_at = out.size();
  out.resize(body_at + body_size);
  packet.SerializeWithCachedSizesToArray(reinterpret_cast<uint8_t*>(out.data() + body_at));
  if (key == nullptr) return;
  const Mac mac =
      key->compute(std::span(reinterpret_cast<const std::byte*>(out.data() + body_at), body_size));
  out.push_back(static_cast<char>(kMacTag));
  out.push_back(static_cast<char>(kMacBytes));
  out.append(reinterpret_cast<const char*>(mac.data()), mac.size());
}

std::string sealPacket(const v1::HandheldPacket& packet, std::span<const uint8_t> key) {
  std::string out;
  if (key.empty()) {
    sealPacket(packet, nullptr, out);
  } else {
    const HmacSha256 hmac(key);
    sealPacket(packet, &hmac, out);
  }
  return out;
}

DropReason openPacket(std::span<const std::byte> datagram, const KeyTable* keys,
                      v1::HandheldPacket& out) {
  SignedView view;
  if (const DropReason r = decode(datagram, view, out); r != DropReason::kNone) return r;
  if (keys == nullptr || keys->empty()) return DropReason::kNone;
  const auto it = keys->find(out.device_id());
  if (it == keys->end()) return DropReason::kUnknownDevice;
  if (view.mac.empty()) return DropReason::kUnsigned;
  if (!HmacSha256(it->second).verify(view.body, view.mac)) return DropReason::kBadMac;
  return DropReason::kNone;
}

PacketOpener::PacketOpener(const KeyTable& keys) {
  keys_.reserve(keys.size());
  for (const auto& [id, key] : keys) keys_.emplace(id, HmacSha256(key));
}

DropReason PacketOpener::open(std::span<const std::byte> datagram, v1::HandheldPacket& out,
                              std::span<const std::byte>* body) const {
  SignedView view;
  if (const DropReason r = decode(datagram, view, out); r != DropReason::kNone) return r;
  if (body != nullptr) *body = view.body;
  if (keys_.empty()) return DropReason::kNone;
  const auto it = keys_.find(out.device_id());
  if (it == keys_.end()) return DropReason::kUnknownDevice;
  if (view.mac.empty()) return DropReason::kUnsigned;
  if (!it->second.verify(view.body, view.mac)) return DropReason::kBadMac;
  return DropReason::kNone;
}

}  // namespace metawall::state

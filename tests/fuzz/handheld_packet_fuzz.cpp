// Fuzz target: the handheld packet decoder (libs/state openPacket / PacketOpener), with and
// without keys. Whatever the datagram, opening must return a reason without crashing, over-reading
// or leaking; an accepted packet must be version 1 with finite numbers; and with keys, nothing the
// fuzzer makes up is accepted unless it carries the right mac (it cannot forge one).
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <cstdlib>
#include <span>
#include <vector>

#include "metawall/state/packet_codec.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  using namespace metawall::state;
  static const KeyTable keys = {{1, std::vector<uint8_t>(32, 0x5a)}};
  static const PacketOpener opener(keys);
  static const PacketOpener unsigned_opener(KeyTable{});
  const std::span<const std::byte> datagram(reinterpret_cast<const std::byte*>(data), size);
  metawall::v1::HandheldPacket packet;

  const DropReason free_reason = openPacket(datagram, nullptr, packet);
  std::span<const std::byte> body;
  const DropReason opener_reason = unsigned_opener.open(datagram, packet, &body);
  if (free_reason != opener_reason) std::abort();
  if (opener_reason == DropReason::kNone) {
    if (packet.version() != kWireVersion || !std::isfinite(packet.gaze_x())) std::abort();
    if (body.data() < datagram.data() || body.data() + body.size() > datagram.data() + size) {
      std::abort();
    }
  }

  const DropReason keyed = opener.open(datagram, packet);
  if (keyed != openPacket(datagram, &keys, packet)) std::abort();
  if (keyed == DropReason::kNone && packet.device_id() != 1) std::abort();
  return 0;
}

// Turns states into numbered HandheldPackets (proto/metawall/v1/handheld.proto): wire version 1,
// the device id, a boot id chosen at random when the handheld starts (so stated accepts a
// restarted handheld whose sequence starts again), and a sequence number that grows by one per
// packet, which stated uses to drop replayed and stale reordered packets.
#pragma once

#include <cstdint>

#include "metawall/handheld/handheld_state.h"
#include "metawall/v1/handheld.pb.h"

namespace metawall::handheld {

// A boot id from the system's random source; never 0.
uint64_t randomBootId();

class PacketSequencer {
 public:
  PacketSequencer(uint32_t device_id, uint64_t boot_id)
      : device_id_(device_id), boot_id_(boot_id) {}

  // Fills `out` (cleared first) with `state` as packet number next_sequence(), stamped
  // `send_time_us` (microseconds since the Unix epoch) and `frame` (0 = applies on arrival), and
  // advances the sequence. The first packet of a boot has sequence 1.
  void next(const HandheldState& state, uint64_t frame, uint64_t send_time_us,
            v1::HandheldPacket& out);

  uint32_t deviceId() const { return device_id_; }
  uint64_t bootId() const { return boot_id_; }
  // The sequence number the next packet gets.
  uint64_t nextSequence() const { return sequence_ + 1; }

 private:
  uint32_t device_id_;
  uint64_t boot_id_;
  uint64_t sequence_ = 0;
};

}  // namespace metawall::handheld

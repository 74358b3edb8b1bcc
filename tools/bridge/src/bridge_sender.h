// metawall-bridge's side towards metawall-stated: each accepted tracker sample becomes one
// numbered HandheldPacket (handheld::PacketSequencer: version 1, the device id, a random boot id,
// the sequence + 1 per packet, the send time) that says only what the tracker measures
// (HandheldPacket.carries), sealed with the device's key (state::sealPacket) and sent over UDP,
// as metawall-handheld sends its packets. Loop thread only.
#pragma once

#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "metawall/auth/hmac_sha256.h"
#include "metawall/core/result.h"
#include "metawall/handheld/packet_sequencer.h"
#include "metawall/net/address.h"
#include "metawall/net/event_loop.h"
#include "metawall/net/metrics.h"
#include "metawall/net/udp_socket.h"
#include "metawall/trackers/opentrack_decoder.h"

namespace metawall::bridge {

struct SenderOptions {
  std::string stated_udp;  // HOST:PORT
  uint32_t device_id = 0;
  std::vector<uint8_t> key;  // empty: unsigned
};

class BridgeSender {
 public:
  // Counters in `registry`: metawall_bridge_packets_sent_total, metawall_bridge_send_errors_total.
  static core::Result<std::unique_ptr<BridgeSender>> create(net::EventLoop& loop,
                                                            SenderOptions options,
                                                            net::MetricsRegistry& registry);

  // A CARRIES_GAZE packet: gaze in normalized wall coordinates (origin top-left, [0, 1]).
  void sendGaze(double x, double y, uint64_t send_time_us);
  // A CARRIES_HEAD packet: `pose` in the wall's frame.
  void sendHead(const trackers::TrackerPose& pose, uint64_t send_time_us);

  const net::SocketAddress& statedAddress() const { return stated_; }
  const handheld::PacketSequencer& sequencer() const { return sequencer_; }
  bool signs() const { return hmac_ != nullptr; }

 private:
  BridgeSender(SenderOptions options, net::SocketAddress stated,
               std::unique_ptr<net::UdpSocket> socket, net::MetricsRegistry& registry);
  void send();

  net::SocketAddress stated_;
  std::unique_ptr<net::UdpSocket> socket_;
  std::unique_ptr<auth::HmacSha256> hmac_;
  handheld::PacketSequencer sequencer_;
  v1::HandheldPacket packet_;
  std::string sealed_;
  net::Counter& sent_;
  net::Counter& send_errors_;
};

}  // namespace metawall::bridge

#include "bridge_sender.h"

#include <sys/socket.h>

#include <span>

#include <fmt/format.h>

#include "metawall/core/log.h"
#include "metawall/state/packet_codec.h"

namespace metawall::bridge {

core::Result<std::unique_ptr<BridgeSender>> BridgeSender::create(net::EventLoop& loop,
                                                                 SenderOptions options,
                                                                 net::MetricsRegistry& registry) {
  auto stated = net::resolveHostPort(options.stated_udp);
  if (!stated) return stated.error().context(fmt::format("--udp '{}'", options.stated_udp));
  const char* any = stated->family() == AF_INET6 ? "[::]:0" : "0.0.0.0:0";
  // Nothing is expected back; a datagram that arrives anyway is ignored.
  auto socket = net::UdpSocket::bind(loop, any, [](const net::Datagram&) {});
  if (!socket) return socket.error().context("bridge socket");
  return std::unique_ptr<BridgeSender>(
      new BridgeSender(std::move(options), *stated, std::move(*socket), registry));
}

BridgeSender::BridgeSender(SenderOptions options, net::SocketAddress stated,
                           std::unique_ptr<net::UdpSocket> socket, net::MetricsRegistry& registry)
    : stated_(stated),
      socket_(std::move(socket)),
      hmac_(options.key.empty() ? nullptr : std::make_unique<auth::HmacSha256>(options.key)),
      sequencer_(options.device_id, handheld::randomBootId()),
      sent_(registry.counter("metawall_bridge_packets_sent_total",
                             "HandheldPackets sent to metawall-stated")),
      send_errors_(registry.counter("metawall_bridge_send_errors_total",
                                    "packets the kernel refused to send (dropped, not queued)")) {}

void BridgeSender::sendGaze(double x, double y, uint64_t send_time_us) {
  handheld::HandheldState state;
  state.gaze_x = x;
  state.gaze_y = y;
  sequencer_.next(state, 0, send_time_us, packet_);
  // Only the gaze: no axes or zoom of a handheld.
  packet_.clear_axes();
  packet_.set_zoom(0);
  packet_.set_carries(v1::CARRIES_GAZE);
  send();
}

void BridgeSender::sendHead(const trackers::TrackerPose& pose, uint64_t send_time_us) {
  sequencer_.next(handheld::HandheldState{}, 0, send_time_us, packet_);
  packet_.clear_axes();
  packet_.set_zoom(0);
  packet_.set_gaze_x(0);
  packet_.set_gaze_y(0);
  packet_.set_carries(v1::CARRIES_HEAD);
  v1::HeadPose* head = packet_.mutable_head();
  head->set_x_m(static_cast<float>(pose.x_m));
  head->set_y_m(static_cast<float>(pose.y_m));
  head->set_z_m(static_cast<float>(pose.z_m));
  head->set_yaw_deg(static_cast<float>(pose.yaw_deg));
  head->set_pitch_deg(static_cast<float>(pose.pitch_deg));
  head->set_roll_deg(static_cast<float>(pose.roll_deg));
  send();
}

void BridgeSender::send() {
  state::sealPacket(packet_, hmac_.get(), sealed_);
  if (auto s = socket_->sendTo(std::as_bytes(std::span(sealed_.data(), sealed_.size())), stated_);
      !s) {
    send_errors_.inc();
    return;
  }
  sent_.inc();
}

}  // namespace metawall::bridge

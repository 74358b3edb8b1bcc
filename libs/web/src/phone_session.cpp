#include "metawall/web/phone_session.h"

#include <fmt/format.h>

#include "metawall/web/pairing.h"
#include "metawall/web/phone_message.h"

namespace metawall::web {
namespace {

SessionEvent malformed(std::string reason, std::string label, int code) {
  SessionEvent e;
  e.kind = SessionEvent::kMalformed;
  e.reason = std::move(reason);
  e.label = std::move(label);
  e.close_code = code;
  return e;
}

SessionEvent refused(std::string reason, std::string label) {
  SessionEvent e;
  e.kind = SessionEvent::kRefused;
  e.reason = std::move(reason);
  e.label = std::move(label);
  e.close_code = kCloseBadToken;
  return e;
}

}  // namespace

PhoneSession::PhoneSession(state::RateLimit limit) : limiter_(limit) {}

SessionEvent PhoneSession::receive(std::string_view text, const PairingPolicy& pairing,
                                   int64_t now_unix_s, int64_t now_us) {
  if (!limiter_.allow(0, now_us)) {
    SessionEvent e;
    e.kind = SessionEvent::kOverRate;
    e.label = "rate";
    return e;
  }
  auto message = decodePhoneMessage(text);
  if (!paired()) {
    if (!message) return refused("pair first: " + message.error().message(), "no_hello");
    const auto* hello = std::get_if<HelloMessage>(&*message);
    if (hello == nullptr) {
      return refused("pair first: the first message must be hello", "no_hello");
    }
    TokenRefusal why{};
    auto device = verifyPairingToken(*pairing.key, hello->token, now_unix_s, pairing.first_device,
                                     pairing.max_phones, &why);
    if (!device) {
      return refused("bad token: " + device.error().message(), std::string(tokenRefusalLabel(why)));
    }
    sequencer_.emplace(*device, handheld::randomBootId());
    SessionEvent e;
    e.kind = SessionEvent::kPaired;
    e.device = *device;
    return e;
  }
  if (!message) return malformed(message.error().message(), "malformed", kCloseInvalidPayload);
  SessionEvent e;
  e.kind = SessionEvent::kUpdated;
  if (std::holds_alternative<HelloMessage>(*message)) {
    return malformed(fmt::format("hello: already paired as device {}", device()), "out_of_turn",
                     kClosePolicy);
  } else if (const auto* g = std::get_if<GazeMessage>(&*message)) {
    state_.gaze_x = g->x;
    state_.gaze_y = g->y;
    last_gaze_id_ = g->id;
  } else if (const auto* a = std::get_if<AxesMessage>(&*message)) {
    state_.axes = a->axes;
  } else if (const auto* z = std::get_if<ZoomMessage>(&*message)) {
    state_.zoom = z->zoom;
  } else if (const auto* p = std::get_if<PingMessage>(&*message)) {
    e.kind = SessionEvent::kPing;
    e.ping_id = p->id;
  }
  return e;
}

void PhoneSession::packet(uint64_t send_time_us, v1::HandheldPacket& out) {
  sequencer_->next(state_, 0, send_time_us, out);
}

}  // namespace metawall::web

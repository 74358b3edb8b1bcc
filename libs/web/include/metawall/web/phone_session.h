// One phone's WebSocket, as metawall-webd sees it (docs/ARCHITECTURE.md "Web handheld"): not
// paired until its first message, a hello with a valid pairing token (pairing.h); then a device
// of its own, whose HandheldState the page's gaze, axes and zoom messages change, numbered into
// HandheldPackets with its own boot id and sequence (handheld::PacketSequencer), as a handheld's.
// Each socket has a token bucket (state::SourceRateLimiter with one source), so that one page
// cannot flood stated through webd.
//
// The axis handles are the desktop handheld's (handheld/ui_geometry.h, handheld_ui.cpp): the page
// sends each handle's tip as the axis vector axisAt() gives on the desktop pad (x right, y up,
// unit length = scale 1, at most kMaxAxisLength), and the session takes it as the desktop UI
// does, so that one drag turns the model the same way from either (wall::hypervolumeView).
//
// Not thread-safe: one thread (webd's WebSocket thread) owns its sessions.
#pragma once

#include <cstdint>
#include <optional>
#include <string>
#include <string_view>

#include "metawall/auth/stream_key.h"
#include "metawall/handheld/handheld_state.h"
#include "metawall/handheld/packet_sequencer.h"
#include "metawall/state/rate_limiter.h"
#include "metawall/v1/handheld.pb.h"

namespace metawall::web {

// WebSocket close codes webd uses (RFC 6455 section 7.4: 4000-4999 are the application's).
inline constexpr int kCloseBadToken = 4001;         // no hello first, or its token is refused
inline constexpr int kClosePairedElsewhere = 4002;  // the same device paired on another socket
inline constexpr int kCloseInvalidPayload = 1007;   // a message that does not decode
inline constexpr int kClosePolicy = 1008;           // a message out of turn (a second hello)

// Messages per second a page may send: it sends gaze at its display's frame rate (throttled to
// requestAnimationFrame, 60..120 Hz) and axes or zoom while a finger drags them.
inline constexpr double kDefaultMessagesPerSecond = 200;
inline constexpr double kDefaultMessageBurst = 200;

struct PairingPolicy {
  const auth::StreamKey* key = nullptr;  // the wall's stream key; must outlive the sessions
  uint32_t first_device = 100;
  uint32_t max_phones = 8;
};

// What one message did.
struct SessionEvent {
  enum Kind {
    kPaired,     // hello accepted: `device` is this socket's now; answer with welcome
    kRefused,    // hello refused, or another message before hello: close kCloseBadToken
    kMalformed,  // close with `close_code` (1007, 1008)
    kOverRate,   // dropped, the socket stays
    kUpdated,    // gaze, axes or zoom changed the state: send a packet now
    kPing,       // answer {"type":"pong","id":ping_id}
  };
  Kind kind = kMalformed;
  // kRefused: the close reason ("bad token: expired at ...", "pair first: ..."); kMalformed: the
  // decoder's error.
  std::string reason;
  // kRefused: the metric label ("malformed_token", "bad_signature", "expired", "not_web_device",
  // "no_hello"); kMalformed: "malformed" or "out_of_turn".
  std::string label;
  int close_code = 0;
  uint32_t device = 0;   // kPaired
  uint64_t ping_id = 0;  // kPing
};

class PhoneSession {
 public:
  explicit PhoneSession(state::RateLimit limit = {kDefaultMessagesPerSecond, kDefaultMessageBurst,
                                                  1});

  // Takes one text message of the page at `now_unix_s` (the Unix clock, for the token's expiry)
  // and `now_us` (a monotonic clock, for the rate limit). The rate limit comes first (an
  // over-rate message is not even decoded), then the decoder (phone_message.h).
  SessionEvent receive(std::string_view text, const PairingPolicy& pairing, int64_t now_unix_s,
                       int64_t now_us);

  bool paired() const { return sequencer_.has_value(); }
  // Precondition: paired().
  uint32_t device() const { return sequencer_->deviceId(); }
  const handheld::HandheldState& state() const { return state_; }
  // The id of the newest gaze message taken; nullopt before any.
  std::optional<uint64_t> lastGazeId() const { return last_gaze_id_; }

  // The state as the device's next packet (sequence + 1), stamped `send_time_us` (Unix clock),
  // carrying what a handheld carries (gaze, axes, zoom). Precondition: paired().
  void packet(uint64_t send_time_us, v1::HandheldPacket& out);
  const handheld::PacketSequencer& sequencer() const { return *sequencer_; }

 private:
  state::SourceRateLimiter limiter_;
  std::optional<handheld::PacketSequencer> sequencer_;
  handheld::HandheldState state_;
  std::optional<uint64_t> last_gaze_id_;
};

}  // namespace metawall::web

// The handshake every stream between the daemons opens with (proto/metawall/v1/stream.proto;
// docs/SECURITY.md): mutual challenge-response on the wall's stream key.
//
//   connecting side (client)                 accepting side (server)
//   Hello {role, id, wall, version, last_frame, nonce_c}  ->
//                                            <-  Challenge {role, id, nonce_s, mac_s}
//   Proof {mac_c}                                        ->
//
// mac_s and mac_c are HMAC-SHA256(stream key, transcript) over the same transcript with a side
// byte that differs ('S', 'C'), so neither proof can be replayed as the other:
//
//   "metawall stream v2" 0x00, side, client role, client id, server role, server id (u32 LE),
//   wall fingerprint, last_frame (u64 LE), nonce_c, nonce_s (32 bytes each)
//
// Each side's nonce is fresh per stream, so a recorded handshake proves nothing on a new stream;
// the proofs bind the stream to the ids and the wall they name. The server proves itself before
// the client proves anything, and the client checks that the server is the one it dialled (a fake
// master fails here). What follows the handshake is not authenticated per message: the key keeps
// out whoever is not one of the wall's daemons, not whoever can rewrite its TCP segments (a wall
// network that may hold such a host wants WireGuard or a VLAN of its own; docs/SECURITY.md).
//
// Pure: no sockets, no clock; the callers own the streams (compositord's PeerTable and
// FollowerLink, renderd's compositor links, stated's query service and its QueryClient).
// Threads: one owner per object.
#pragma once

#include <array>
#include <cstdint>
#include <optional>
#include <string>
#include <string_view>

#include "metawall/auth/stream_key.h"
#include "metawall/v1/stream.pb.h"

namespace metawall::auth {

// The stream protocol this build speaks (Hello.version). 1 had no handshake.
inline constexpr uint32_t kStreamProtocolVersion = 2;
inline constexpr size_t kNonceBytes = 32;
// A handshake message (Hello, Challenge, Proof, Refused, or a query stream's) is under 300 bytes;
// a daemon takes no larger message on a stream that has not finished its handshake, so that a
// stranger's connections cannot pin a large buffer each
// (net::FramedConnection::setMaxMessageBytes).
inline constexpr uint32_t kMaxHandshakeMessageBytes = 4096;

// One end of a stream: what it says it is.
struct Party {
  v1::Hello::Role role = v1::Hello::ROLE_UNSPECIFIED;
  uint32_t id = 0;
  bool operator==(const Party&) const = default;
};

// "renderer 3", "compositor 0", "stated", "tool 0".
std::string partyName(Party party);

// Why a handshake was refused: `label` for counters (auth_failures_total{reason}), `message` in
// words for the log and for the other side's (a Refused message).
//   version      Hello.version is not this build's
//   wall         Hello.wall_fingerprint is not this wall's
//   last_frame   Hello.last_frame above the largest frame number
//   nonce        a nonce that is not 32 bytes
//   bad_proof    the client's Proof is not the key's (wrong key, replayed handshake)
//   bad_server   the server's Challenge is not the key's, or not from the party dialled
//   refused      the other side said Refused
struct Refusal {
  std::string label;
  std::string message;
};

// A StreamMessage holding a Refused with `reason`.
v1::StreamMessage refusedMessage(std::string_view reason);

// A peer's Refused reason for our log: at most kMaxLoggedReason characters of it, since a hostile
// peer's may be as long as a stream message.
inline constexpr size_t kMaxLoggedReason = 200;
std::string_view loggableReason(const v1::Refused& refused);

// "Hello", "Grant", "Challenge", ... ("empty message" for none): for log lines about a message
// that came out of turn.
std::string_view messageKind(const v1::StreamMessage& message);

// The accepting side of one stream.
class ServerHandshake {
 public:
  // `self`: this daemon (compositor N, stated). `max_last_frame`: the largest Hello.last_frame
  // accepted. `key` must outlive the handshake.
  ServerHandshake(const StreamKey& key, Party self, uint64_t wall_fingerprint,
                  uint64_t max_last_frame);

  // Checks the client's Hello (version, wall, last_frame, nonce); on success fills `challenge`
  // with this side's fresh nonce and proof, to be sent. The caller checks the role and id it
  // names against whom it accepts.
  std::optional<Refusal> onHello(const v1::Hello& hello, v1::Challenge& challenge);
  // Checks the client's Proof against the Challenge sent. After success proven() is true.
  std::optional<Refusal> onProof(const v1::Proof& proof);

  bool proven() const { return proven_; }
  // The Hello that onHello accepted (the client's role, id and last frame).
  const v1::Hello& hello() const { return hello_; }

 private:
  const StreamKey& key_;
  Party self_;
  uint64_t wall_fingerprint_;
  uint64_t max_last_frame_;
  v1::Hello hello_;
  std::array<uint8_t, kNonceBytes> nonce_{};
  bool challenged_ = false;
  bool proven_ = false;
};

// The connecting side of one stream.
class ClientHandshake {
 public:
  // `self`: this daemon; `server`: the party it dialled (compositor N, stated). `key` must
  // outlive the handshake.
  ClientHandshake(const StreamKey& key, Party self, uint64_t wall_fingerprint, Party server);

  // The Hello that opens a new stream, with a fresh nonce (each call starts over).
  v1::StreamMessage hello(uint64_t last_frame);
  // Checks the server's Challenge (the party dialled, its proof); on success fills `proof`,
  // to be sent, and the stream is established: proven() is true.
  std::optional<Refusal> onChallenge(const v1::Challenge& challenge, v1::Proof& proof);

  bool proven() const { return proven_; }

 private:
  const StreamKey& key_;
  Party self_;
  uint64_t wall_fingerprint_;
  Party server_;
  uint64_t last_frame_ = 0;
  std::array<uint8_t, kNonceBytes> nonce_{};
  bool said_hello_ = false;
  bool proven_ = false;
};

}  // namespace metawall::auth

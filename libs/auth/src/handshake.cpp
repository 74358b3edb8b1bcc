#include "metawall/auth/handshake.h"

#include <cstring>
#include <span>

#include <fmt/format.h>

namespace metawall::auth {
namespace {

constexpr char kContext[] = "metawall stream v2";  // its terminating 0 is part of the transcript

// The transcript both proofs are computed over (handshake.h).
struct Transcript {
  Party client;
  Party server;
  uint64_t wall_fingerprint = 0;
  uint64_t last_frame = 0;
  std::span<const uint8_t> client_nonce;
  std::span<const uint8_t> server_nonce;
};

void putLe(std::string& out, uint64_t v, int bytes) {
  for (int i = 0; i < bytes; ++i) out.push_back(static_cast<char>(v >> (8 * i) & 0xff));
}

std::string transcriptBytes(char side, const Transcript& t) {
  std::string out(kContext, sizeof kContext);
  out.push_back(side);
  putLe(out, static_cast<uint32_t>(t.client.role), 4);
  putLe(out, t.client.id, 4);
  putLe(out, static_cast<uint32_t>(t.server.role), 4);
  putLe(out, t.server.id, 4);
  putLe(out, t.wall_fingerprint, 8);
  putLe(out, t.last_frame, 8);
  out.append(reinterpret_cast<const char*>(t.client_nonce.data()), t.client_nonce.size());
  out.append(reinterpret_cast<const char*>(t.server_nonce.data()), t.server_nonce.size());
  return out;
}

Mac proof(const StreamKey& key, char side, const Transcript& t) {
  const std::string bytes = transcriptBytes(side, t);
  return key.hmac().compute(std::as_bytes(std::span(bytes)));
}

bool verifyProof(const StreamKey& key, char side, const Transcript& t, const std::string& mac) {
  const std::string bytes = transcriptBytes(side, t);
  return key.hmac().verify(std::as_bytes(std::span(bytes)), std::as_bytes(std::span(mac)));
}

std::span<const uint8_t> asUnsigned(const std::string& s) {
  return {reinterpret_cast<const uint8_t*>(s.data()), s.size()};
}

std::string asString(std::span<const uint8_t> bytes) {
  return {reinterpret_cast<const char*>(bytes.data()), bytes.size()};
}

Refusal refuse(std::string label, std::string message) {
  return Refusal{std::move(label), std::move(message)};
}

}  // namespace

std::string partyName(Party party) {
  switch (party.role) {
    case v1::Hello::RENDERER:
      return fmt::format("renderer {}", party.id);
    case v1::Hello::COMPOSITOR:
      return fmt::format("compositor {}", party.id);
    case v1::Hello::TOOL:
      return fmt::format("tool {}", party.id);
    case v1::Hello::STATED:
      return "stated";
    default:
      return fmt::format("role {} id {}", static_cast<int>(party.role), party.id);
  }
}

v1::StreamMessage refusedMessage(std::string_view reason) {
  v1::StreamMessage m;
  m.mutable_refused()->set_reason(std::string(reason));
  return m;
}

std::string_view loggableReason(const v1::Refused& refused) {
  return std::string_view(refused.reason()).substr(0, kMaxLoggedReason);
}

std::string_view messageKind(const v1::StreamMessage& message) {
  switch (message.message_case()) {
    case v1::StreamMessage::kHello:
      return "Hello";
    case v1::StreamMessage::kGrant:
      return "Grant";
    case v1::StreamMessage::kFragment:
      return "Fragment";
    case v1::StreamMessage::kSwapReady:
      return "SwapReady";
    case v1::StreamMessage::kSwapRelease:
      return "SwapRelease";
    case v1::StreamMessage::kChallenge:
      return "Challenge";
    case v1::StreamMessage::kProof:
      return "Proof";
    case v1::StreamMessage::kRefused:
      return "Refused";
    case v1::StreamMessage::MESSAGE_NOT_SET:
      break;
  }
  return "empty message";
}

ServerHandshake::ServerHandshake(const StreamKey& key, Party self, uint64_t wall_fingerprint,
                                 uint64_t max_last_frame)
    : key_(key),
      self_(self),
      wall_fingerprint_(wall_fingerprint),
      max_last_frame_(max_last_frame) {}

std::optional<Refusal> ServerHandshake::onHello(const v1::Hello& hello, v1::Challenge& challenge) {
  if (challenged_) return refuse("protocol", "a second Hello on one stream");
  if (hello.version() != kStreamProtocolVersion) {
    return refuse("version", fmt::format("protocol version {}, this build speaks {}",
                                         hello.version(), kStreamProtocolVersion));
  }
  if (hello.wall_fingerprint() != wall_fingerprint_) {
    return refuse("wall", fmt::format("wall fingerprint {:016x} is not this wall's {:016x}",
                                      hello.wall_fingerprint(), wall_fingerprint_));
  }
  if (hello.last_frame() > max_last_frame_) {
    return refuse("last_frame", fmt::format("last frame {} is above the largest frame number {}",
                                            hello.last_frame(), max_last_frame_));
  }
  if (hello.nonce().size() != kNonceBytes) {
    return refuse("nonce", fmt::format("a nonce of {} bytes, expected {}", hello.nonce().size(),
                                       kNonceBytes));
  }
  hello_ = hello;
  nonce_ = randomNonce();
  challenged_ = true;
  const Transcript t{{hello.role(), hello.id()}, self_, wall_fingerprint_, hello.last_frame(),
                     asUnsigned(hello_.nonce()), nonce_};
  const Mac mac = proof(key_, 'S', t);
  challenge.set_role(self_.role);
  challenge.set_id(self_.id);
  challenge.set_nonce(asString(nonce_));
  challenge.set_mac(asString(mac));
  return std::nullopt;
}

std::optional<Refusal> ServerHandshake::onProof(const v1::Proof& p) {
  if (!challenged_ || proven_) return refuse("protocol", "a Proof out of turn");
  const Transcript t{{hello_.role(), hello_.id()}, self_, wall_fingerprint_, hello_.last_frame(),
                     asUnsigned(hello_.nonce()),   nonce_};
  if (!verifyProof(key_, 'C', t, p.mac())) {
    return refuse("bad_proof", "authentication failed: the proof is not the wall's stream key's");
  }
  proven_ = true;
  return std::nullopt;
}

ClientHandshake::ClientHandshake(const StreamKey& key, Party self, uint64_t wall_fingerprint,
                                 Party server)
    : key_(key), self_(self), wall_fingerprint_(wall_fingerprint), server_(server) {}

v1::StreamMessage ClientHandshake::hello(uint64_t last_frame) {
  last_frame_ = last_frame;
  nonce_ = randomNonce();
  said_hello_ = true;
  proven_ = false;
  v1::StreamMessage m;
  v1::Hello* h = m.mutable_hello();
  h->set_role(self_.role);
  h->set_id(self_.id);
  h->set_wall_fingerprint(wall_fingerprint_);
  h->set_version(kStreamProtocolVersion);
  h->set_last_frame(last_frame);
  h->set_nonce(asString(nonce_));
  return m;
}

std::optional<Refusal> ClientHandshake::onChallenge(const v1::Challenge& challenge, v1::Proof& p) {
  if (!said_hello_ || proven_) return refuse("protocol", "a Challenge out of turn");
  const Party from{challenge.role(), challenge.id()};
  if (from != server_) {
    return refuse("bad_server", fmt::format("{} answered where {} was dialled", partyName(from),
                                            partyName(server_)));
  }
  if (challenge.nonce().size() != kNonceBytes) {
    return refuse("nonce", fmt::format("a nonce of {} bytes, expected {}", challenge.nonce().size(),
                                       kNonceBytes));
  }
  const Transcript t{self_,       server_, wall_fingerprint_,
                     last_frame_, nonce_,  asUnsigned(challenge.nonce())};
  if (!verifyProof(key_, 'S', t, challenge.mac())) {
    return refuse("bad_server",
                  fmt::format("authentication failed: {} does not hold the wall's stream key",
                              partyName(server_)));
  }
  p.set_mac(asString(proof(key_, 'C', t)));
  proven_ = true;
  return std::nullopt;
}

}  // namespace metawall::auth

// Fuzz target: the stream handshake (libs/auth handshake.h) on both sides. The input is up to
// four messages, each a 2-byte little-endian length and that many bytes of a serialized
// StreamMessage, fed to a ServerHandshake (as if a client sent them) and, Challenges only, to a
// ClientHandshake that said Hello. Whatever arrives, neither side may crash, and neither may end
// up proven: without the key a proof cannot be made, and each side's nonce is fresh.
#include <array>
#include <cstddef>
#include <cstdint>
#include <cstdlib>
#include <vector>

#include "metawall/auth/handshake.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  using namespace metawall;
  static const auth::StreamKey key(std::array<uint8_t, auth::kStreamKeyBytes>{0x5a, 0x17});
  constexpr uint64_t kWall = 0x1122334455667788;
  constexpr auth::Party kMaster{v1::Hello::COMPOSITOR, 0};

  std::vector<v1::StreamMessage> messages;
  size_t pos = 0;
  while (messages.size() < 4 && pos + 2 <= size) {
    const size_t length = data[pos] | static_cast<size_t>(data[pos + 1]) << 8;
    pos += 2;
    if (length > size - pos) break;
    v1::StreamMessage m;
    if (!m.ParseFromArray(data + pos, static_cast<int>(length))) break;
    messages.push_back(std::move(m));
    pos += length;
  }

  auth::ServerHandshake server(key, kMaster, kWall, uint64_t{1} << 53);
  for (const v1::StreamMessage& m : messages) {
    std::optional<auth::Refusal> refused;
    if (m.has_hello()) {
      v1::Challenge challenge;
      refused = server.onHello(m.hello(), challenge);
      if (!refused &&
          (challenge.nonce().size() != auth::kNonceBytes || challenge.mac().size() != 32)) {
        std::abort();
      }
    } else if (m.has_proof()) {
      refused = server.onProof(m.proof());
    } else {
      break;
    }
    if (refused && refused->label.empty()) std::abort();
    if (refused) break;
  }
  if (server.proven()) std::abort();

  auth::ClientHandshake client(key, {v1::Hello::RENDERER, 1}, kWall, kMaster);
  (void)client.hello(0);
  for (const v1::StreamMessage& m : messages) {
    if (!m.has_challenge()) continue;
    v1::Proof proof;
    if (!client.onChallenge(m.challenge(), proof)) std::abort();  // a forged server proof
  }
  if (client.proven()) std::abort();
  return 0;
}

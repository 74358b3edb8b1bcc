// The wall's stream key: the secret every daemon of one wall holds and proves on each stream it
// opens or accepts (handshake.h; docs/SECURITY.md). 32 random bytes, kept in a file of one line
// of 64 hex digits, readable by its owner only.
//
// Where a daemon finds it (resolveStreamKeyPath): the file its --stream-key names, else the
// systemd credential "stream-key" ($CREDENTIALS_DIRECTORY/stream-key, from LoadCredential=),
// else none. metawall-launch writes one per run, `metawall-launch units` one per wall.
#pragma once

#include <array>
#include <cstdint>
#include <filesystem>
#include <memory>
#include <optional>
#include <span>
#include <string>

#include "metawall/auth/hmac_sha256.h"
#include "metawall/core/result.h"

namespace metawall::auth {

inline constexpr size_t kStreamKeyBytes = 32;
// The name of the systemd credential that holds the key.
inline constexpr const char* kStreamKeyCredential = "stream-key";

// A loaded key, ready to sign: the HMAC's padded key blocks are hashed once.
class StreamKey {
 public:
  explicit StreamKey(std::span<const uint8_t> key) : hmac_(key) {}
  const HmacSha256& hmac() const { return hmac_; }

 private:
  HmacSha256 hmac_;
};

// Reads a key file: one line of 64 hex digits (upper or lower case, surrounding blanks and a
// final newline allowed). Refuses a file that its group or others may read or write, as ssh does
// with its keys. Errors name the file: "run/stream.key: mode 0644 lets others read it; chmod 600
// it", "run/stream.key: expected 64 hex digits, got 12".
core::Result<StreamKey> loadStreamKey(const std::filesystem::path& path);

// The file to load: `flag` when it is not empty, else the "stream-key" credential when
// $CREDENTIALS_DIRECTORY holds one, else nullopt (no key configured).
std::optional<std::filesystem::path> resolveStreamKeyPath(const std::string& flag);

// resolveStreamKeyPath then loadStreamKey; an error when no key is configured, saying where a
// key may come from: `program` names the daemon in that sentence and `program_option` its own
// command-line option for the file ("--stream-key FILE"), which the library does not know.
core::Result<StreamKey> loadRequiredStreamKey(const std::string& flag, std::string_view program,
                                              std::string_view program_option);

// Writes a fresh random key (OpenSSL's RAND_bytes) to `path`, mode 0600, atomically (a
// temporary name renamed onto it). Returns the key.
core::Result<StreamKey> writeNewStreamKey(const std::filesystem::path& path);

// 32 bytes from OpenSSL's RAND_bytes (the kernel's source): a handshake nonce.
std::array<uint8_t, 32> randomNonce();

}  // namespace metawall::auth

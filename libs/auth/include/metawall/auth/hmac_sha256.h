// HMAC-SHA256 (RFC 2104) with the key's padded blocks hashed once up front, so that signing or
// checking one handheld packet costs two SHA-256 compressions of the message and one of the inner
// digest, with no allocation: the packet path of metawall-stated runs at 200,000 packets/s.
#pragma once

#include <array>
#include <cstddef>
#include <cstdint>
#include <memory>
#include <span>

namespace metawall::auth {

inline constexpr size_t kMacBytes = 32;
using Mac = std::array<uint8_t, kMacBytes>;

class HmacSha256 {
 public:
  // Precomputes the inner and outer states of `key` (any length; keys longer than the 64-byte
  // block are hashed first, as RFC 2104 says).
  explicit HmacSha256(std::span<const uint8_t> key);
  ~HmacSha256();
  HmacSha256(HmacSha256&&) noexcept;
  HmacSha256& operator=(HmacSha256&&) noexcept;
  HmacSha256(const HmacSha256&) = delete;
  HmacSha256& operator=(const HmacSha256&) = delete;

  // HMAC-SHA256(key, data). Const and reentrant: the precomputed states are copied, not changed,
  // so one instance may be used from several threads at once.
  Mac compute(std::span<const std::byte> data) const;
  // True when `mac` is exactly the 32-byte HMAC of `data`; compares in constant time
  // (CRYPTO_memcmp), so that timing tells a forger nothing about how much of a guess was right.
  bool verify(std::span<const std::byte> data, std::span<const std::byte> mac) const;

 private:
  struct States;
  std::unique_ptr<States> states_;
};

}  // namespace metawall::auth

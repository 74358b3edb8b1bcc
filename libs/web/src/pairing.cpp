#include "metawall/web/pairing.h"

#include <openssl/crypto.h>

#include <array>
#include <ctime>

#include <fmt/format.h>

#include "metawall/web/base64url.h"

namespace metawall::web {
namespace {

using Body = std::array<uint8_t, 12>;

Body bodyOf(uint32_t device, int64_t expires_unix_s) {
  Body b{};
  for (int i = 0; i < 4; ++i) b[static_cast<size_t>(i)] = static_cast<uint8_t>(device >> (8 * i));
  const auto e = static_cast<uint64_t>(expires_unix_s);
  for (int i = 0; i < 8; ++i) b[static_cast<size_t>(4 + i)] = static_cast<uint8_t>(e >> (8 * i));
  return b;
}

auth::Mac macOf(const auth::StreamKey& key, const Body& body) {
  std::array<std::byte, kPairingLabel.size() + 12> message{};
  for (size_t i = 0; i < kPairingLabel.size(); ++i) {
    message[i] = static_cast<std::byte>(kPairingLabel[i]);
  }
  for (size_t i = 0; i < body.size(); ++i) {
    message[kPairingLabel.size() + i] = static_cast<std::byte>(body[i]);
  }
  return key.hmac().compute(message);
}

}  // namespace

std::string formatUtc(int64_t unix_s) {
  const auto t = static_cast<std::time_t>(unix_s);
  std::tm tm{};
  if (gmtime_r(&t, &tm) == nullptr) return fmt::format("{} s after the Unix epoch", unix_s);
  return fmt::format("{:04}-{:02}-{:02}T{:02}:{:02}:{:02}Z", tm.tm_year + 1900, tm.tm_mon + 1,
                     tm.tm_mday, tm.tm_hour, tm.tm_min, tm.tm_sec);
}

std::string makePairingToken(const auth::StreamKey& key, uint32_t device, int64_t expires_unix_s) {
  const Body body = bodyOf(device, expires_unix_s);
  const auth::Mac mac = macOf(key, body);
  std::array<uint8_t, kPairingTokenBytes> token{};
  std::copy(body.begin(), body.end(), token.begin());
  std::copy(mac.begin(), mac.begin() + kPairingMacBytes, token.begin() + body.size());
  return base64UrlEncode(token);
}

std::string_view tokenRefusalLabel(TokenRefusal why) {
  switch (why) {
    case TokenRefusal::kMalformed:
      return "malformed_token";
    case TokenRefusal::kBadSignature:
      return "bad_signature";
    case TokenRefusal::kExpired:
      return "expired";
    case TokenRefusal::kNotWebDevice:
      return "not_web_device";
  }
  return "not_web_device";
}

core::Result<uint32_t> verifyPairingToken(const auth::StreamKey& key, std::string_view token,
                                          int64_t now_unix_s, uint32_t first_device,
                                          uint32_t max_phones, TokenRefusal* why) {
  const auto refuse = [why](TokenRefusal kind, std::string message) {
    if (why != nullptr) *why = kind;
    return core::Error(std::move(message));
  };
  if (token.size() != kPairingTokenChars)
    return refuse(TokenRefusal::kMalformed, "malformed token");
  const auto bytes = base64UrlDecode(token);
  if (!bytes || bytes->size() != kPairingTokenBytes) {
    return refuse(TokenRefusal::kMalformed, "malformed token");
  }
  Body body{};
  std::copy(bytes->begin(), bytes->begin() + 12, body.begin());
  const auth::Mac mac = macOf(key, body);
  if (CRYPTO_memcmp(mac.data(), bytes->data() + 12, kPairingMacBytes) != 0) {
    return refuse(TokenRefusal::kBadSignature, "bad signature");
  }
  uint32_t device = 0;
  for (int i = 0; i < 4; ++i) device |= uint32_t{body[static_cast<size_t>(i)]} << (8 * i);
  uint64_t e = 0;
  for (int i = 0; i < 8; ++i) e |= uint64_t{body[static_cast<size_t>(4 + i)]} << (8 * i);
  const auto expires = static_cast<int64_t>(e);
  if (expires <= now_unix_s) {
    return refuse(TokenRefusal::kExpired, fmt::format("expired at {}", formatUtc(expires)));
  }
  const uint64_t last = uint64_t{first_device} + max_phones - 1;
  if (max_phones == 0 || device < first_device || device > last) {
    return refuse(
        TokenRefusal::kNotWebDevice,
        fmt::format("device {} is not a web handheld device ({}..{})", device, first_device, last));
  }
  return device;
}

}  // namespace metawall::web

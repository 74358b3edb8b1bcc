// Pairing tokens of the web handheld (docs/ARCHITECTURE.md "Web handheld"): metawall-ctl pair
// makes one per phone, the phone opens the page with it in the URL's fragment (#t=TOKEN, never
// sent in an HTTP request), and metawall-webd checks it in the page's hello before the phone may
// steer anything. A token binds a device id and an expiry to the wall's stream key:
//
//   token = base64url(device u32 LE || expiry i64 LE || HMAC-SHA256(key, kPairingLabel ||
//           device u32 LE || expiry i64 LE)[0..16))
//
// 28 bytes, 38 characters, no padding. The MAC is cut to 16 bytes (128 bits, as RFC 2104 section
// 5 allows down to half the hash): forging one still takes 2^128 tries, and the QR code stays
// small. Whoever holds the stream key (the wall's operator) can make tokens; a token leaks no key.
#pragma once

#include <cstdint>
#include <string>
#include <string_view>

#include "metawall/auth/stream_key.h"
#include "metawall/core/result.h"

namespace metawall::web {

// The domain-separation label of the MAC, so that a pairing MAC is never valid as any other MAC
// made with the stream key (the stream handshake's).
inline constexpr std::string_view kPairingLabel = "metawall-pair-v1";
inline constexpr size_t kPairingMacBytes = 16;
inline constexpr size_t kPairingTokenBytes = 4 + 8 + kPairingMacBytes;
// Length of a token's text: ceil(28 * 8 / 6).
inline constexpr size_t kPairingTokenChars = 38;
// Phones a wall may pair at most (WebHandheld.max_phones).
inline constexpr uint32_t kMaxPhones = 64;

// The token for `device`, valid until `expires_unix_s` (seconds since the Unix epoch).
std::string makePairingToken(const auth::StreamKey& key, uint32_t device, int64_t expires_unix_s);

// Why a token was refused, for metrics: each kind's label is tokenRefusalLabel's.
enum class TokenRefusal { kMalformed, kBadSignature, kExpired, kNotWebDevice };
// "malformed_token", "bad_signature", "expired", "not_web_device".
std::string_view tokenRefusalLabel(TokenRefusal why);

// The device `token` pairs, checked in this order, each failure its own message (and, when `why`
// is given, its kind there):
//   "malformed token" (not 38 characters of canonical base64url),
//   "bad signature" (the MAC does not match; compared in constant time),
//   "expired at 2026-12-22T10:00:00Z" (expiry <= now_unix_s),
//   "device 7 is not a web handheld device (100..107)" (outside first_device ..
//   first_device + max_phones - 1).
core::Result<uint32_t> verifyPairingToken(const auth::StreamKey& key, std::string_view token,
                                          int64_t now_unix_s, uint32_t first_device,
                                          uint32_t max_phones, TokenRefusal* why = nullptr);

// "2026-12-22T10:00:00Z" of `unix_s` (UTC).
std::string formatUtc(int64_t unix_s);

}  // namespace metawall::web

// base64url (RFC 4648 section 5) without padding: the alphabet of the pairing token, which rides
// in a URL's fragment and a QR code.
#pragma once

#include <cstdint>
#include <optional>
#include <span>
#include <string>
#include <string_view>
#include <vector>

namespace metawall::web {

// `bytes` as base64url, no '=' padding.
std::string base64UrlEncode(std::span<const uint8_t> bytes);
// The bytes of `text`; nullopt when it is not canonical unpadded base64url: a character outside
// the alphabet, a length of 1 mod 4, or set bits in the unused tail of the last character (so
// that each byte string has exactly one encoding).
std::optional<std::vector<uint8_t>> base64UrlDecode(std::string_view text);

}  // namespace metawall::web

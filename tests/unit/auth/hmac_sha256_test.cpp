#include "metawall/auth/hmac_sha256.h"

#include <gtest/gtest.h>

#include <string>
#include <vector>

namespace metawall::auth {
namespace {

std::string hex(const Mac& mac) {
  static const char* digits = "0123456789abcdef";
  std::string out;
  for (uint8_t b : mac) {
    out.push_back(digits[b >> 4]);
    out.push_back(digits[b & 15]);
  }
  return out;
}

std::span<const std::byte> bytes(std::string_view s) {
  return {reinterpret_cast<const std::byte*>(s.data()), s.size()};
}

std::span<const uint8_t> keyBytes(std::string_view s) {
  return {reinterpret_cast<const uint8_t*>(s.data()), s.size()};
}

// RFC 4231 test case 2.
TEST(HmacSha256, MatchesRfc4231ShortKey) {
  const HmacSha256 hmac(keyBytes("Jefe"));
  EXPECT_EQ(hex(hmac.compute(bytes("what do ya want for nothing?"))),
            "5bdcc146bf60754e6a042426089575c75a003f089d2739839dec58b964ec3843");
}

// RFC 4231 test case 6: a key longer than the block is hashed first.
TEST(HmacSha256, MatchesRfc4231KeyLongerThanBlock) {
  const std::vector<uint8_t> key(131, 0xaa);
  const HmacSha256 hmac(key);
  EXPECT_EQ(hex(hmac.compute(bytes("Test Using Larger Than Block-Size Key - Hash Key First"))),
            "60e431591ee0b67f0d8a26aacbf5b77f8e0bc6213728c5140546040f0ee37f54");
}

TEST(HmacSha256, SameKeyGivesSameMacOnEveryCall) {
  const HmacSha256 hmac(keyBytes("0123456789abcdef"));
  const Mac first = hmac.compute(bytes("packet"));
  hmac.compute(bytes("something else in between"));
  EXPECT_EQ(hmac.compute(bytes("packet")), first);
}

TEST(HmacSha256, VerifyRejectsWrongLengthAndFlippedBits) {
  const HmacSha256 hmac(keyBytes("0123456789abcdef"));
  Mac mac = hmac.compute(bytes("body"));
  const auto as_bytes = [](const Mac& m) {
    return std::span<const std::byte>(reinterpret_cast<const std::byte*>(m.data()), m.size());
  };
  EXPECT_TRUE(hmac.verify(bytes("body"), as_bytes(mac)));
  EXPECT_FALSE(hmac.verify(bytes("body"), as_bytes(mac).first(31)));
  EXPECT_FALSE(hmac.verify(bytes("bodY"), as_bytes(mac)));
  for (size_t i = 0; i < mac.size(); ++i) {
    Mac flipped = mac;
    flipped[i] ^= 0x01;
    EXPECT_FALSE(hmac.verify(bytes("body"), as_bytes(flipped))) << "byte " << i;
  }
}

}  // namespace
}  // namespace metawall::auth

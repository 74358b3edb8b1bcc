#include "metawall/web/pairing.h"

#include <gtest/gtest.h>

#include <string>
#include <vector>

#include "metawall/web/base64url.h"

namespace metawall::web {
namespace {

const auth::StreamKey& key() {
  static const auth::StreamKey k(std::vector<uint8_t>(32, 0x42));
  return k;
}
constexpr int64_t kNow = 1'800'000'000;

TEST(Base64Url, RoundTripsEveryLengthWithoutPadding) {
  std::vector<uint8_t> bytes;
  for (int n = 0; n < 40; ++n) {
    const std::string text = base64UrlEncode(bytes);
    EXPECT_EQ(text.find('='), std::string::npos);
    EXPECT_EQ(text.size(), (bytes.size() * 4 + 2) / 3);
    const auto back = base64UrlDecode(text);
    ASSERT_TRUE(back) << text;
    EXPECT_EQ(*back, bytes);
    bytes.push_back(static_cast<uint8_t>(n * 37 + 250));
  }
  EXPECT_EQ(base64UrlEncode(std::vector<uint8_t>{0xfb, 0xff}), "-_8");
}

TEST(Base64Url, RefusesForeignCharactersImpossibleLengthsAndNonCanonicalTails) {
  EXPECT_FALSE(base64UrlDecode("ab+c"));
  EXPECT_FALSE(base64UrlDecode("ab/c"));
  EXPECT_FALSE(base64UrlDecode("abc="));
  EXPECT_FALSE(base64UrlDecode("abcde"));  // 5 characters: 1 mod 4
  EXPECT_TRUE(base64UrlDecode("AA"));
  EXPECT_FALSE(base64UrlDecode("AB"));  // set bits past the last whole byte
}

TEST(Pairing, TokenRoundTripsItsDevice) {
  for (const uint32_t device : {100u, 101u, 107u}) {
    const std::string token = makePairingToken(key(), device, kNow + 60);
    EXPECT_EQ(token.size(), kPairingTokenChars);
    const auto got = verifyPairingToken(key(), token, kNow, 100, 8);
    ASSERT_TRUE(got) << got.error().message();
    EXPECT_EQ(*got, device);
  }
}

TEST(Pairing, RefusesATokenOfAnotherKey) {
  const auth::StreamKey other(std::vector<uint8_t>(32, 0x43));
  TokenRefusal why{};
  const auto got =
      verifyPairingToken(key(), makePairingToken(other, 100, kNow + 60), kNow, 100, 8, &why);
  ASSERT_FALSE(got);
  EXPECT_EQ(got.error().message(), "bad signature");
  EXPECT_EQ(why, TokenRefusal::kBadSignature);
  EXPECT_EQ(tokenRefusalLabel(why), "bad_signature");
}

TEST(Pairing, RefusesEveryChangedCharacter) {
  const std::string token = makePairingToken(key(), 100, kNow + 60);
  const std::string alphabet = "ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789-_";
  for (size_t i = 0; i < token.size(); ++i) {
    std::string t = token;
    t[i] = alphabet[(alphabet.find(t[i]) + 1) % alphabet.size()];
    const auto got = verifyPairingToken(key(), t, kNow, 100, 8);
    ASSERT_FALSE(got) << i;
    // The last character carries 2 unused bits: changing it may make the text non-canonical.
    EXPECT_TRUE(got.error().message() == "bad signature" ||
                got.error().message() == "malformed token")
        << got.error().message();
  }
}

TEST(Pairing, RefusesAnExpiredToken) {
  TokenRefusal why{};
  const auto got =
      verifyPairingToken(key(), makePairingToken(key(), 100, kNow), kNow, 100, 8, &why);
  ASSERT_FALSE(got);
  EXPECT_EQ(got.error().message(), "expired at 2027-01-15T08:00:00Z");
  EXPECT_EQ(tokenRefusalLabel(why), "expired");
}

TEST(Pairing, RefusesADeviceOutsideTheWebRange) {
  for (const uint32_t device : {99u, 108u, 0u}) {
    TokenRefusal why{};
    const auto got =
        verifyPairingToken(key(), makePairingToken(key(), device, kNow + 60), kNow, 100, 8, &why);
    ASSERT_FALSE(got);
    EXPECT_EQ(got.error().message(),
              "device " + std::to_string(device) + " is not a web handheld device (100..107)");
    EXPECT_EQ(tokenRefusalLabel(why), "not_web_device");
  }
}

TEST(Pairing, RefusesMalformedTokensOfEveryLength) {
  const std::string token = makePairingToken(key(), 100, kNow + 60);
  for (size_t n = 0; n < token.size(); ++n) {
    TokenRefusal why = TokenRefusal::kExpired;
    const auto got = verifyPairingToken(key(), token.substr(0, n), kNow, 100, 8, &why);
    ASSERT_FALSE(got);
    EXPECT_EQ(got.error().message(), "malformed token");
    EXPECT_EQ(tokenRefusalLabel(why), "malformed_token");
  }
  EXPECT_FALSE(verifyPairingToken(key(), token + "A", kNow, 100, 8));
  std::string bad = token;
  bad[3] = '=';
  EXPECT_EQ(verifyPairingToken(key(), bad, kNow, 100, 8).error().message(), "malformed token");
}

TEST(Pairing, FormatsUtc) {
  EXPECT_EQ(formatUtc(0), "1970-01-01T00:00:00Z");
}

}  // namespace
}  // namespace metawall::web

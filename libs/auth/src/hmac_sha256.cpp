// OpenSSL 3 deprecates the low-level SHA256_* functions in favour of EVP, but EVP_MD_CTX copies
// allocate a provider context per copy, and the point of this class is a copy of a precomputed
// state per packet. SHA256_CTX is a plain struct: copying it is a memcpy, and SHA256_Update still
// runs OpenSSL's SHA-NI / AVX2 code.
#define OPENSSL_SUPPRESS_DEPRECATED 1

#include "metawall/auth/hmac_sha256.h"

#include <openssl/crypto.h>
#include <openssl/sha.h>

#include <cstring>

namespace metawall::auth {

namespace {
constexpr size_t kBlockBytes = 64;
}

struct HmacSha256::States {
  SHA256_CTX inner;  // after absorbing key ^ ipad
  SHA256_CTX outer;  // after absorbing key ^ opad
};

HmacSha256::HmacSha256(std::span<const uint8_t> key) : states_(std::make_unique<States>()) {
  uint8_t block[kBlockBytes] = {};
  if (key.size() > kBlockBytes) {
    SHA256(key.data(), key.size(), block);
  } else if (!key.empty()) {
    std::memcpy(block, key.data(), key.size());
  }
  uint8_t pad[kBlockBytes];
  for (size_t i = 0; i < kBlockBytes; ++i) pad[i] = block[i] ^ 0x36;
  SHA256_Init(&states_->inner);
  SHA256_Update(&states_->inner, pad, kBlockBytes);
  for (size_t i = 0; i < kBlockBytes; ++i) pad[i] = block[i] ^ 0x5c;
  SHA256_Init(&states_->outer);
  SHA256_Update(&states_->outer, pad, kBlockBytes);
  OPENSSL_cleanse(block, sizeof(block));
  OPENSSL_cleanse(pad, sizeof(pad));
}

HmacSha256::~HmacSha256() {
  if (states_) OPENSSL_cleanse(states_.get(), sizeof(States));
}
HmacSha256::HmacSha256(HmacSha256&&) noexcept = default;
HmacSha256& HmacSha256::operator=(HmacSha256&&) noexcept = default;

Mac HmacSha256::compute(std::span<const std::byte> data) const {
  Mac inner_digest;
  SHA256_CTX ctx = states_->inner;
  SHA256_Update(&ctx, data.data(), data.size());
  SHA256_Final(inner_digest.data(), &ctx);
  ctx = states_->outer;
  SHA256_Update(&ctx, inner_digest.data(), inner_digest.size());
  Mac mac;
  SHA256_Final(mac.data(), &ctx);
  return mac;
}

bool HmacSha256::verify(std::span<const std::byte> data, std::span<const std::byte> mac) const {
  if (mac.size() != kMacBytes) return false;
  const Mac expected = compute(data);
  return CRYPTO_memcmp(expected.data(), mac.data(), kMacBytes) == 0;
}

}  // namespace metawall::auth

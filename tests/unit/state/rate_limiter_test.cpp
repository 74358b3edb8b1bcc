#include "metawall/state/rate_limiter.h"

#include <gtest/gtest.h>

#include <netinet/in.h>
#include <cstring>

namespace metawall::state {
namespace {

TEST(SourceRateLimiter, AllowsBurstThenRefillsAtRate) {
  SourceRateLimiter limiter(RateLimit{.packets_per_second = 1000, .burst = 10});
  int allowed = 0;
  for (int i = 0; i < 100; ++i) allowed += limiter.allow(1, 0) ? 1 : 0;
  EXPECT_EQ(allowed, 10);
  // 5 ms at 1000/s refills 5 tokens.
  allowed = 0;
  for (int i = 0; i < 100; ++i) allowed += limiter.allow(1, 5000) ? 1 : 0;
  EXPECT_EQ(allowed, 5);
}

TEST(SourceRateLimiter, SourcesHaveTheirOwnBuckets) {
  SourceRateLimiter limiter(RateLimit{.packets_per_second = 1000, .burst = 3});
  for (int i = 0; i < 3; ++i) EXPECT_TRUE(limiter.allow(1, 0));
  EXPECT_FALSE(limiter.allow(1, 0));
  EXPECT_TRUE(limiter.allow(2, 0));
}

TEST(SourceRateLimiter, ZeroRateMeansUnlimited) {
  SourceRateLimiter limiter(RateLimit{.packets_per_second = 0, .burst = 1});
  for (int i = 0; i < 10000; ++i) ASSERT_TRUE(limiter.allow(1, 0));
}

TEST(SourceRateLimiter, FullTableForgetsRefilledSourcesAndRefusesNewOnesOtherwise) {
  SourceRateLimiter limiter(RateLimit{.packets_per_second = 1000, .burst = 2, .max_sources = 2});
  EXPECT_TRUE(limiter.allow(1, 0));
  EXPECT_TRUE(limiter.allow(2, 0));
  EXPECT_FALSE(limiter.allow(3, 0));      // both buckets still in use
  EXPECT_TRUE(limiter.allow(3, 10'000));  // 10 ms later both have refilled and are forgotten
  EXPECT_LE(limiter.sources(), 2u);
}

TEST(SourceRateLimiter, KeysAreTheAddressAndPortOnly) {
  sockaddr_in a{};
  a.sin_family = AF_INET;
  a.sin_addr.s_addr = htonl(0x7f000001);
  a.sin_port = htons(5000);
  const auto key = [](const sockaddr_in& s) {
    return SourceRateLimiter::keyOf(reinterpret_cast<const sockaddr*>(&s), sizeof(s));
  };
  sockaddr_in other_port = a;
  other_port.sin_port = htons(5001);
  sockaddr_in other_host = a;
  other_host.sin_addr.s_addr = htonl(0x7f000002);
  EXPECT_NE(key(a), key(other_port));
  EXPECT_NE(key(a), key(other_host));
  // The same source whatever the padding the kernel leaves in the address (one bucket, not one
  // per datagram).
  sockaddr_in padded = a;
  std::memset(padded.sin_zero, 0xa5, sizeof(padded.sin_zero));
  EXPECT_EQ(key(a), key(padded));
  // An IPv6 source never shares an IPv4 source's bucket, even one of the same bytes.
  sockaddr_in6 v6{};
  v6.sin6_family = AF_INET6;
  v6.sin6_port = a.sin_port;
  std::memcpy(&v6.sin6_addr.s6_addr[12], &a.sin_addr.s_addr, 4);
  const uint64_t k6 = SourceRateLimiter::keyOf(reinterpret_cast<const sockaddr*>(&v6), sizeof(v6));
  EXPECT_NE(k6, key(a));
  sockaddr_in6 v6_again = v6;
  EXPECT_EQ(k6, SourceRateLimiter::keyOf(reinterpret_cast<const sockaddr*>(&v6_again), sizeof(v6)));
}

}  // namespace
}  // namespace metawall::state

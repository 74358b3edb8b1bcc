#include "metawall/state/rate_limiter.h"

#include <gtest/gtest.h>
#include <netinet/in.h>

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

TEST(SourceRateLimiter, KeysTellIpv4PortsApart) {
  sockaddr_in a{};
  a.sin_family = AF_INET;
  a.sin_addr.s_addr = htonl(0x7f000001);
  a.sin_port = htons(5000);
  sockaddr_in b = a;
  b.sin_port = htons(5001);
  const auto key = [](const sockaddr_in& s) {
    return SourceRateLimiter::keyOf(reinterpret_cast<const sockaddr*>(&s), sizeof(s));
  };
  EXPECT_NE(key(a), key(b));
  EXPECT_EQ(key(a), key(a));
}

}  // namespace
}  // namespace metawall::state

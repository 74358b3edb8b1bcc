#include "metawall/state/rate_limiter.h"

#include <netinet/in.h>

#include <algorithm>
#include <cstring>

namespace metawall::state {

SourceRateLimiter::SourceRateLimiter(RateLimit limit) : limit_(limit) {
  limit_.burst = std::max(1.0, limit_.burst);
  limit_.max_sources = std::max<size_t>(1, limit_.max_sources);
}

uint64_t SourceRateLimiter::keyOf(const sockaddr* address, socklen_t length) {
  if (address->sa_family == AF_INET && length >= static_cast<socklen_t>(sizeof(sockaddr_in))) {
    const auto* in = reinterpret_cast<const sockaddr_in*>(address);
    return (uint64_t{1} << 48) | (static_cast<uint64_t>(ntohl(in->sin_addr.s_addr)) << 16) |
           ntohs(in->sin_port);
  }
  // FNV-1a over the address bytes; a collision only makes two sources share a bucket.
  uint64_t hash = 14695981039346656037ull;
  const auto* bytes = reinterpret_cast<const uint8_t*>(address);
  for (socklen_t i = 0; i < length; ++i) {
    hash = (hash ^ bytes[i]) * 1099511628211ull;
  }
  return hash & ~(uint64_t{1} << 48);
}

size_t SourceRateLimiter::forgetRefilled(int64_t now_us) {
  return std::erase_if(buckets_, [&](const auto& entry) {
    const Bucket& b = entry.second;
    return b.tokens + static_cast<double>(now_us - b.last_us) * 1e-6 * limit_.packets_per_second >=
           limit_.burst;
  });
}

bool SourceRateLimiter::allow(uint64_t source_key, int64_t now_us) {
  if (limit_.packets_per_second <= 0) return true;
  auto it = buckets_.find(source_key);
  if (it == buckets_.end()) {
    if (buckets_.size() >= limit_.max_sources && forgetRefilled(now_us) == 0) return false;
    buckets_.emplace(source_key, Bucket{limit_.burst - 1, now_us});
    return true;
  }
  Bucket& b = it->second;
  if (now_us > b.last_us) {
    b.tokens = std::min(limit_.burst, b.tokens + static_cast<double>(now_us - b.last_us) * 1e-6 *
                                                     limit_.packets_per_second);
    b.last_us = now_us;
  }
  if (b.tokens < 1) return false;
  b.tokens -= 1;
  return true;
}

}  // namespace metawall::state

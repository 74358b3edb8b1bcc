// Per-source rate limit for handheld ingest: one token bucket
// per source address, so that one flooding sender (or a stuck handheld) cannot crowd the others out
// of stated's single loop. A handheld sends at 60..1000 Hz; the default allows 10,000 packets/s per
// source with a burst of 2,000, far above any honest sender.
#pragma once

#include <sys/socket.h>

#include <cstddef>
#include <cstdint>
#include <unordered_map>

namespace metawall::state {

struct RateLimit {
  // Sustained packets per second per source; 0 turns the limit off.
  double packets_per_second = 10000;
  // Packets a source may send at once after being quiet (bucket size), >= 1.
  double burst = 2000;
  // Sources tracked at most. A full table first forgets sources whose bucket has refilled (they
  // would start full anyway); if none has, a new source is refused until one has, so that
  // spoofed source addresses cost a bounded table.
  size_t max_sources = 65536;
};

class SourceRateLimiter {
 public:
  explicit SourceRateLimiter(RateLimit limit = {});

  // Takes one token from the bucket of `source_key` at monotonic time `now_us` (microseconds,
  // non-decreasing); false: the source is over its rate and the packet is dropped.
  bool allow(uint64_t source_key, int64_t now_us);
  // Key of a socket address: IPv4 address and port exactly, IPv6 (and anything else) hashed.
  static uint64_t keyOf(const sockaddr* address, socklen_t length);

  size_t sources() const { return buckets_.size(); }
  const RateLimit& limit() const { return limit_; }

 private:
  struct Bucket {
    double tokens;
    int64_t last_us;
  };
  // Drops buckets that are full again at `now_us`; returns how many.
  size_t forgetRefilled(int64_t now_us);

  RateLimit limit_;
  std::unordered_map<uint64_t, Bucket> buckets_;
};

}  // namespace metawall::state

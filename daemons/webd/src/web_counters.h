// metawall-webd's counts, kept by the WebSocket thread and read by the loop thread that serves
// /metrics (net/metrics.h: a registry belongs to the loop thread; another thread keeps its own
// numbers). Every reason is a fixed slot, so that each shows at 0 before it happens.
#pragma once

#include <array>
#include <atomic>
#include <cstdint>
#include <string_view>

namespace metawall::webd {

enum class Dropped { kRate, kMalformed, kUnpaired, kCount };
enum class Refused { kMalformedToken, kBadSignature, kExpired, kNotWebDevice, kNoHello, kCount };
enum class Closed { kBadToken, kMalformed, kOutOfTurn, kPairedElsewhere, kPeer, kCount };

constexpr std::array<std::string_view, static_cast<size_t>(Dropped::kCount)> kDroppedNames{
    "rate", "malformed", "unpaired"};
constexpr std::array<std::string_view, static_cast<size_t>(Refused::kCount)> kRefusedNames{
    "malformed_token", "bad_signature", "expired", "not_web_device", "no_hello"};
constexpr std::array<std::string_view, static_cast<size_t>(Closed::kCount)> kClosedNames{
    "bad_token", "malformed", "out_of_turn", "paired_elsewhere", "peer"};

struct WebCounters {
  using Count = std::atomic<uint64_t>;
  std::atomic<int64_t> phones{0};   // paired sockets open now
  std::atomic<int64_t> sockets{0};  // WebSockets open now, paired or not
  Count accepted{0};                // messages taken (hello, gaze, axes, zoom, ping)
  Count packets_sent{0};
  Count send_errors{0};
  Count pairings{0};
  Count http_requests{0};
  Count thumbnails_sent{0};
  Count state_pushes{0};
  Count query_failures{0};
  std::array<Count, static_cast<size_t>(Dropped::kCount)> dropped{};
  std::array<Count, static_cast<size_t>(Refused::kCount)> refused{};
  std::array<Count, static_cast<size_t>(Closed::kCount)> closed{};

  void inc(Count& c, uint64_t n = 1) { c.fetch_add(n, std::memory_order_relaxed); }
};

}  // namespace metawall::webd

// Logging to stderr with a level, a monotonic timestamp and the program name. Thread-safe: a line
// is written with one write(2). Rate-limited logging for input from the network lives here too, so
// that a flood of bad packets costs a counter, not a terminal.
#pragma once

#include <fmt/format.h>
#include <chrono>
#include <cstdint>
#include <string_view>

namespace metawall::core {

enum class LogLevel { kDebug = 0, kInfo = 1, kWarn = 2, kError = 3 };

// Sets the program name shown on each line and the lowest level printed (default kInfo;
// METAWALL_LOG=debug|info|warn|error overrides). Call once from main() before any thread starts.
void initLogging(std::string_view program);
void setLogLevel(LogLevel level);
LogLevel logLevel();

// Writes one line if `level` is at or above the current level.
void logLine(LogLevel level, std::string_view message);

// Allows at most `burst` lines, refilled at `per_second`; counts what it suppressed so that the
// next line that passes says how many were dropped. Not thread-safe: one per loop.
class RateLimitedLog {
 public:
  RateLimitedLog(double per_second, double burst)
      : rate_(per_second), burst_(burst), tokens_(burst) {}
  void log(LogLevel level, std::string_view message);
  uint64_t suppressed() const { return suppressed_total_; }

 private:
  double rate_;
  double burst_;
  double tokens_;
  std::chrono::steady_clock::time_point last_ = std::chrono::steady_clock::now();
  uint64_t suppressed_since_ = 0;
  uint64_t suppressed_total_ = 0;
};

}  // namespace metawall::core

// Formatting front ends; cheap when the level is filtered out.
#define MW_LOG(level, ...)                                                           \
  do {                                                                               \
    if (static_cast<int>(level) >= static_cast<int>(::metawall::core::logLevel())) { \
      ::metawall::core::logLine(level, ::fmt::format(__VA_ARGS__));                  \
    }                                                                                \
  } while (0)
#define MW_DEBUG(...) MW_LOG(::metawall::core::LogLevel::kDebug, __VA_ARGS__)
#define MW_INFO(...) MW_LOG(::metawall::core::LogLevel::kInfo, __VA_ARGS__)
#define MW_WARN(...) MW_LOG(::metawall::core::LogLevel::kWarn, __VA_ARGS__)
#define MW_ERROR(...) MW_LOG(::metawall::core::LogLevel::kError, __VA_ARGS__)

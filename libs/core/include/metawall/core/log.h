// Logging to stderr with a level, a monotonic timestamp and the program name. Thread-safe: a line
// is written with one write(2). When stderr is the journal (a systemd service), each line starts
// with its sd-daemon priority ("<4>" for a warning), so that `journalctl -p warning` filters it.
// Rate-limited logging for input from the network lives here too, so that a flood of bad packets
// costs a counter, not a terminal.
#pragma once

#include <fmt/format.h>
#include <sys/types.h>
#include <chrono>
#include <cstdint>
#include <string>
#include <string_view>

namespace metawall::core {

enum class LogLevel { kDebug = 0, kInfo = 1, kWarn = 2, kError = 3 };

// Sets the program name shown on each line and the lowest level printed (default kInfo;
// METAWALL_LOG=debug|info|warn|error overrides), and checks whether stderr is the journal
// (journalStream). Call once from main() before any thread starts.
void initLogging(std::string_view program);
// The program name initLogging set ("metawall" before it).
const std::string& logProgram();
void setLogLevel(LogLevel level);
LogLevel logLevel();

// Writes one line if `level` is at or above the current level.
void logLine(LogLevel level, std::string_view message);

// Whether a stream whose fstat(2) says (`dev`, `ino`) is the journal, given $JOURNAL_STREAM
// ("DEV:INODE" in decimal, set by systemd; null when unset). Comparing the descriptor, not just
// testing the variable, keeps a child whose stderr was redirected from taking the prefix.
bool journalStream(const char* journal_stream, dev_t dev, ino_t ino);
// The sd-daemon priority prefix of a level: "<7>" debug, "<6>" info, "<4>" warning, "<3>" error.
std::string_view journalPrefix(LogLevel level);
// One line as logLine writes it, ending in '\n': "<seconds> <program> <level>: <message>",
// preceded by journalPrefix(level) when `journal`.
std::string formatLogLine(LogLevel level, double seconds, std::string_view program,
                          std::string_view message, bool journal);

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

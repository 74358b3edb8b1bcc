#include "metawall/core/log.h"

#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <cstdlib>
#include <string>

namespace metawall::core {
namespace {

std::atomic<int> g_level{static_cast<int>(LogLevel::kInfo)};
std::string g_program = "metawall";
const auto g_start = std::chrono::steady_clock::now();

const char* levelName(LogLevel level) {
  switch (level) {
    case LogLevel::kDebug:
      return "debug";
    case LogLevel::kInfo:
      return "info";
    case LogLevel::kWarn:
      return "warn";
    case LogLevel::kError:
      return "error";
  }
  return "?";
}

}  // namespace

void initLogging(std::string_view program) {
  g_program = std::string(program);
  if (const char* env = std::getenv("METAWALL_LOG")) {
    const std::string_view v(env);
    if (v == "debug") setLogLevel(LogLevel::kDebug);
    if (v == "info") setLogLevel(LogLevel::kInfo);
    if (v == "warn") setLogLevel(LogLevel::kWarn);
    if (v == "error") setLogLevel(LogLevel::kError);
  }
}

void setLogLevel(LogLevel level) {
  g_level.store(static_cast<int>(level));
}

LogLevel logLevel() {
  return static_cast<LogLevel>(g_level.load(std::memory_order_relaxed));
}

void logLine(LogLevel level, std::string_view message) {
  if (static_cast<int>(level) < g_level.load(std::memory_order_relaxed)) return;
  const double t =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - g_start).count();
  const std::string line =
      fmt::format("{:10.3f} {} {}: {}\n", t, g_program, levelName(level), message);
  // One write(2) per line keeps lines whole when threads or processes share stderr.
  const ssize_t n = ::write(STDERR_FILENO, line.data(), line.size());
  (void)n;
}

void RateLimitedLog::log(LogLevel level, std::string_view message) {
  const auto now = std::chrono::steady_clock::now();
  const double dt = std::chrono::duration<double>(now - last_).count();
  last_ = now;
  tokens_ = std::min(burst_, tokens_ + dt * rate_);
  if (tokens_ < 1.0) {
    ++suppressed_since_;
    ++suppressed_total_;
    return;
  }
  tokens_ -= 1.0;
  if (suppressed_since_ > 0) {
    logLine(level, fmt::format("{} ({} similar lines suppressed)", message, suppressed_since_));
    suppressed_since_ = 0;
  } else {
    logLine(level, message);
  }
}

}  // namespace metawall::core

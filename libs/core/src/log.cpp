#include "metawall/core/log.h"

#include <sys/stat.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <charconv>
#include <cstdlib>
#include <string>

namespace metawall::core {
namespace {

std::atomic<int> g_level{static_cast<int>(LogLevel::kInfo)};
std::string g_program = "metawall";
// Set by initLogging before threads start; read-only afterwards.
bool g_journal = false;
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

// Parses one unsigned decimal field of $JOURNAL_STREAM; false unless all of `text` is a number.
bool parseField(std::string_view text, unsigned long long& out) {
  if (text.empty()) return false;
  const auto [end, ec] = std::from_chars(text.data(), text.data() + text.size(), out);
  return ec == std::errc() && end == text.data() + text.size();
}

}  // namespace

bool journalStream(const char* journal_stream, dev_t dev, ino_t ino) {
  if (journal_stream == nullptr) return false;
  const std::string_view v(journal_stream);
  const size_t colon = v.find(':');
  if (colon == std::string_view::npos) return false;
  unsigned long long d = 0;
  unsigned long long i = 0;
  if (!parseField(v.substr(0, colon), d) || !parseField(v.substr(colon + 1), i)) return false;
  return d == static_cast<unsigned long long>(dev) && i == static_cast<unsigned long long>(ino);
}

std::string_view journalPrefix(LogLevel level) {
  switch (level) {
    case LogLevel::kDebug:
      return "<7>";
    case LogLevel::kInfo:
      return "<6>";
    case LogLevel::kWarn:
      return "<4>";
    case LogLevel::kError:
      return "<3>";
  }
  return "<6>";
}

std::string formatLogLine(LogLevel level, double seconds, std::string_view program,
                          std::string_view message, bool journal) {
  return fmt::format("{}{:10.3f} {} {}: {}\n", journal ? journalPrefix(level) : "", seconds,
                     program, levelName(level), message);
}

const std::string& logProgram() {
  return g_program;
}

void initLogging(std::string_view program) {
  g_program = std::string(program);
  struct stat st {};
  g_journal = ::fstat(STDERR_FILENO, &st) == 0 &&
              journalStream(std::getenv("JOURNAL_STREAM"), st.st_dev, st.st_ino);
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
  const std::string line = formatLogLine(level, t, g_program, message, g_journal);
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

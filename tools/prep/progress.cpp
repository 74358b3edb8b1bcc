#include "progress.h"

#include <unistd.h>

#include <cstdio>

#include <fmt/format.h>

namespace metawall::prep {

StageProgress::StageProgress(std::string stage, bool quiet)
    : stage_(std::move(stage)),
      quiet_(quiet),
      tty_(!quiet && isatty(STDERR_FILENO) == 1),
      start_(std::chrono::steady_clock::now()),
      last_draw_(start_) {}

void StageProgress::update(double fraction) {
  if (!tty_) return;
  const auto now = std::chrono::steady_clock::now();
  if (now - last_draw_ < std::chrono::milliseconds(100)) return;
  last_draw_ = now;
  const double s = std::chrono::duration<double>(now - start_).count();
  fmt::print(stderr, "\r  {:<28} {:5.1f}%  {:6.1f} s", stage_, 100.0 * fraction, s);
  std::fflush(stderr);
}

double StageProgress::finish(uint64_t count, const std::string& unit, uint64_t processed) {
  const double s = std::chrono::duration<double>(std::chrono::steady_clock::now() - start_).count();
  if (quiet_) return s;
  const uint64_t rated = processed > 0 ? processed : count;
  const double rate = s > 0 ? static_cast<double>(rated) / s : 0.0;
  fmt::print(stderr, "{}  {:<28} {:>13} {:<10} {:7.2f} s  {:>12} {}/s{}\n", tty_ ? "\r" : "",
             stage_, withCommas(count), unit, s, withCommas(static_cast<uint64_t>(rate)), unit,
             processed > 0 ? " of input" : "");
  return s;
}

std::string withCommas(uint64_t value) {
  std::string digits = std::to_string(value);
  std::string out;
  const size_t n = digits.size();
  for (size_t i = 0; i < n; ++i) {
    out += digits[i];
    if ((n - 1 - i) % 3 == 0 && i + 1 < n) out += ',';
  }
  return out;
}

}  // namespace metawall::prep

// Progress of one prep stage on the terminal: a live line while it runs (only when stderr is a
// terminal), then one summary line with the count, the time and the rate. Not thread-safe: call
// from the thread that runs the pipeline.
#pragma once

#include <chrono>
#include <cstdint>
#include <string>

namespace metawall::prep {

class StageProgress {
 public:
  // `quiet` prints nothing at all (tests, --quiet).
  StageProgress(std::string stage, bool quiet);

  // Fraction done in [0, 1]; redraws at most 10 times a second.
  void update(double fraction);

  // Prints "stage  count unit  seconds  rate unit/s" and returns the seconds the stage took. The
  // rate is of `processed` when it is given (a simplifier's input, not its output).
  double finish(uint64_t count, const std::string& unit, uint64_t processed = 0);

 private:
  std::string stage_;
  bool quiet_;
  bool tty_;
  std::chrono::steady_clock::time_point start_;
  std::chrono::steady_clock::time_point last_draw_;
};

// 9124090 -> "9,124,090".
std::string withCommas(uint64_t value);

}  // namespace metawall::prep

// The progress of a launcher run's frames on stdout (LaunchOptions::progress): on a terminal a
// bar redrawn in place, "\r  frames [####....] 12/120  9.8 fps "; otherwise a line per tenth of
// the run, "  frames 12/120 (9.8 fps)", so that a log is not flooded.
//
// Pure: the caller counts the frames (framesPresented) and prints what update() returns.
// Threads: one owner.
#pragma once

#include <cstddef>
#include <cstdint>
#include <filesystem>
#include <string>
#include <vector>

namespace metawall::launch {

class ProgressBar {
 public:
  explicit ProgressBar(bool tty) : tty_(tty) {}

  // The text to print now for `done` of `total` frames after `seconds` of running (`done` is
  // capped at `total`), or "" when nothing changed: on a terminal, the same count as last time
  // (frame 0 is drawn each time, so that the bar shows at once); otherwise, the same tenth.
  // `final` draws the terminal's bar whatever the count. Has no newline on a terminal.
  std::string update(size_t done, uint64_t total, double seconds, bool final = false);

 private:
  bool tty_;
  size_t last_done_ = 0;
  int last_decile_ = -1;
};

// Frames presented so far by a compositor whose stats files (one per start, a line per frame)
// are `stats_files`: the most lines in any one of them.
size_t framesPresented(const std::vector<std::filesystem::path>& stats_files);

}  // namespace metawall::launch

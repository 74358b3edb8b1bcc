#include "metawall/handheld/frame_window.h"

#include <algorithm>

namespace metawall::handheld {

namespace {

// The wall's largest frame number (stream.proto Hello.last_frame): no path is longer, and no
// frame number here comes near overflowing.
constexpr uint64_t kMaxFrame = uint64_t{1} << 53;

}  // namespace

FrameWindow::FrameWindow(FrameWindowOptions options) : options_(options) {
  options_.last_frame = std::clamp<uint64_t>(options_.last_frame, 1, kMaxFrame);
  options_.window = std::max<uint64_t>(options_.window, 1);
  options_.max_per_tick = std::max<uint64_t>(options_.max_per_tick, 1);
}

uint64_t FrameWindow::top() const {
  // min(newest + window, last) without overflow: a broken stated may report any number.
  if (newest_ >= options_.last_frame) return options_.last_frame;
  return newest_ + std::min(options_.window, options_.last_frame - newest_);
}

void FrameWindow::reconnected() {
  restart_due_ = true;
}

void FrameWindow::restartAt(uint64_t newest) {
  next_ = std::min(newest, options_.last_frame - 1) + 1;
  refresh_ = next_;
  ++restarts_;
}

void FrameWindow::onStats(uint64_t newest_latched, uint64_t instance) {
  const bool restart = restart_due_ || (have_stats_ && instance != instance_) ||
                       (have_stats_ && newest_latched < newest_);
  have_stats_ = true;
  restart_due_ = false;
  instance_ = instance;
  newest_ = newest_latched;
  if (restart) {
    restartAt(newest_);
  } else if (next_ <= newest_ && next_ <= options_.last_frame) {
    // Latched without their packets: sending them now mends nothing.
    next_ = std::min(newest_, options_.last_frame - 1) + 1;
  }
}

void FrameWindow::tick(std::vector<uint64_t>& out) {
  out.clear();
  const uint64_t high = top();
  while (next_ <= high && out.size() < options_.max_per_tick) out.push_back(next_++);
  if (!out.empty()) return;
  // Nothing new: one frame of the window again, round robin.
  const uint64_t low = newest_ < high ? newest_ + 1 : high;
  if (refresh_ < low || refresh_ > high) refresh_ = low;
  out.push_back(refresh_);
  refresh_ = refresh_ >= high ? low : refresh_ + 1;
}

}  // namespace metawall::handheld

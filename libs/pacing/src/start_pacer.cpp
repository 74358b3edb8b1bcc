#include "metawall/pacing/start_pacer.h"

#include <algorithm>
#include <cstddef>
#include <vector>

namespace metawall::pacing {

void StartPacer::push(std::deque<int64_t>& window, int64_t value) {
  window.push_back(value);
  if (window.size() > kStartPacerWindow) window.pop_front();
}

int64_t StartPacer::quantile(const std::deque<int64_t>& window, double q) {
  std::vector<int64_t> v(window.begin(), window.end());
  const size_t i = std::min(v.size() - 1, static_cast<size_t>(q * static_cast<double>(v.size())));
  std::nth_element(v.begin(), v.begin() + static_cast<std::ptrdiff_t>(i), v.end());
  return v[i];
}

uint64_t StartPacer::grant(uint64_t frame, uint64_t now_us) {
  uint64_t start = 0;
  const bool known = lead_us_.size() >= kStartPacerMinSamples &&
                     scanout_us_.size() >= kStartPacerMinSamples &&
                     period_us_.size() >= kStartPacerMinSamples && !releases_.empty();
  if (frames_in_flight_ > 1 && known && frame > releases_.rbegin()->first) {
    const int64_t period = quantile(period_us_, 0.25);
    // The release of the frame before this one: known, or the newest plus a period a frame.
    const auto newest = releases_.rbegin();
    const int64_t previous_release = static_cast<int64_t>(newest->second) +
                                     static_cast<int64_t>(frame - 1 - newest->first) * period;
    const int64_t free_at = previous_release + quantile(scanout_us_, 0.25);
    const int64_t margin = 1000 + period / 10;
    const int64_t at = free_at - quantile(lead_us_, 0.9) - margin;
    const auto now = static_cast<int64_t>(now_us);
    if (at > now) start = static_cast<uint64_t>(std::min(at, now + 2 * period));
  }
  granted_from_us_[frame] = start != 0 ? start : now_us;
  // Bounded whatever the caller does: frames never released are forgotten after a window.
  while (granted_from_us_.size() > kStartPacerWindow)
    granted_from_us_.erase(granted_from_us_.begin());
  return start;
}

void StartPacer::assembled(uint64_t frame, uint64_t assembled_us) {
  const auto g = granted_from_us_.find(frame);
  if (g == granted_from_us_.end()) return;
  push(lead_us_, static_cast<int64_t>(assembled_us) - static_cast<int64_t>(g->second));
}

void StartPacer::released(uint64_t frame, uint64_t release_us) {
  if (const auto p = releases_.find(frame - 1); p != releases_.end() && release_us > p->second) {
    push(period_us_, static_cast<int64_t>(release_us - p->second));
  }
  releases_[frame] = release_us;
  while (releases_.size() > 4) releases_.erase(releases_.begin());
  granted_from_us_.erase(granted_from_us_.begin(), granted_from_us_.upper_bound(frame));
}

void StartPacer::shown(uint64_t frame, uint64_t shown_us) {
  const auto r = releases_.find(frame);
  if (r == releases_.end() || shown_us < r->second) return;
  push(scanout_us_, static_cast<int64_t>(shown_us - r->second));
}

void StartPacer::reset() {
  granted_from_us_.clear();
  releases_.clear();
  lead_us_.clear();
  scanout_us_.clear();
  period_us_.clear();
}

double StartPacer::leadMs() const {
  return lead_us_.empty() ? 0.0 : static_cast<double>(quantile(lead_us_, 0.9)) / 1000.0;
}
double StartPacer::scanoutMs() const {
  return scanout_us_.empty() ? 0.0 : static_cast<double>(quantile(scanout_us_, 0.25)) / 1000.0;
}
double StartPacer::periodMs() const {
  return period_us_.empty() ? 0.0 : static_cast<double>(quantile(period_us_, 0.25)) / 1000.0;
}

}  // namespace metawall::pacing

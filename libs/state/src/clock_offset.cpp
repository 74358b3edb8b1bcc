#include "metawall/state/clock_offset.h"

#include <algorithm>
#include <limits>

#include "metawall/core/int_math.h"

namespace metawall::state {

namespace {

constexpr int64_t kMaxDiff = std::numeric_limits<int64_t>::max();
constexpr uint64_t kMaxMagnitude = static_cast<uint64_t>(kMaxDiff);

}  // namespace

ClockOffsetEstimator::ClockOffsetEstimator(int64_t window_us, size_t max_samples)
    : window_us_(std::max<int64_t>(1, window_us)), max_samples_(std::max<size_t>(1, max_samples)) {}

int64_t ClockOffsetEstimator::saturatedDiff(uint64_t arrival_us, uint64_t send_us) {
  if (arrival_us >= send_us) {
    return static_cast<int64_t>(std::min(arrival_us - send_us, kMaxMagnitude));
  }
  return -static_cast<int64_t>(std::min(send_us - arrival_us, kMaxMagnitude));
}

void ClockOffsetEstimator::popFront() {
  head_ = (head_ + 1) % ring_.size();
  --size_;
}

void ClockOffsetEstimator::pushBack(const Sample& sample) {
  if (size_ == max_samples_) popFront();  // full: the oldest candidate goes (see the header)
  if (size_ == ring_.size()) {
    // Grown in place of the old ring, its entries from the front on.
    std::vector<Sample> grown(std::min(max_samples_, std::max<size_t>(4, 2 * ring_.size())));
    for (size_t i = 0; i < size_; ++i) grown[i] = ring_[(head_ + i) % ring_.size()];
    ring_.swap(grown);
    head_ = 0;
  }
  ring_[(head_ + size_) % ring_.size()] = sample;
  ++size_;
}

bool ClockOffsetEstimator::add(uint64_t send_us, uint64_t arrival_us) {
  if (send_us == 0) return false;
  // stated's clock stepped back: the samples before are of another clock.
  if (size_ > 0 && arrival_us < back().arrival_us) reset();
  const int64_t diff = saturatedDiff(arrival_us, send_us);
  // No later minimum can be a sample that this one undercuts (it leaves the window last).
  while (size_ > 0 && back().diff >= diff) --size_;
  pushBack(Sample{arrival_us, diff});
  // The window: arrivals within window_us of this one. The new sample is never dropped here.
  while (arrival_us - ring_[head_].arrival_us > static_cast<uint64_t>(window_us_)) popFront();
  return true;
}

void ClockOffsetEstimator::reset() {
  head_ = 0;
  size_ = 0;
}

uint64_t ClockOffsetEstimator::toLocalUs(uint64_t send_time_us) const {
  return core::addSaturating(send_time_us, offsetUs());
}

}  // namespace metawall::state

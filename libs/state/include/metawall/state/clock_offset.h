// The offset between one device's clock and stated's (snapshot.proto DeviceState.clock_offset_us),
// so that a packet's HandheldPacket.send_time_us (the device's wall clock) can be placed on
// stated's wall clock even where the device's clock is off by seconds or more. Pure: both times
// come in as arguments.
//
// Each accepted packet gives one sample, arrival - send: the offset (stated's clock minus the
// device's) plus that packet's one-way delay, which is never negative. The estimate is the
// minimum of the samples over a sliding window, NTP's minimum filter: the packet that waited
// least shows the offset best, and a delay only ever adds, so the minimum is the offset plus the
// smallest delay in the window. It is thus never more than any recent sample, so send + offset <=
// arrival for every packet in the window: a send time placed on stated's clock never lies after
// the packet's arrival. A mean would be pulled by every queue the packets met; the minimum needs
// one fast packet in the window.
//
// The window is the samples that arrived within window_us of the newest arrival (2 s by default):
// a device whose clock steps (an NTP jump) forward is followed at once (the step's sample is a new
// minimum), one whose clock steps back once the older samples have left the window. A sample
// whose arrival is before the previous one (stated's own clock stepped back) starts the window
// anew: the old samples are of another clock.
//
// Bounds, whatever the input: the sliding minimum is a monotone deque (the samples no later one
// undercuts, arrival - send ascending front to back; each sample is pushed and popped once, O(1)
// amortized), a ring of at most max_samples entries (64 by default, 16 bytes each: 1 KiB per
// device at most, grown as needed, nothing until the first sample). Honest packets keep a few
// entries (over n independent delays about ln n); only a sequence whose arrival - send keeps
// rising (a device clock that runs slow with no jitter, or a flood of one stamp) fills it, and
// then the oldest entry goes: the estimate is then the minimum since it, still never above a
// sample of the window. Arithmetic is int64 and saturating: an offset beyond +-(2^63 - 1) us
// (292,000 years) is clamped, and a send time of 0 is "no send time" (a packet that left the
// field unset) and is ignored. Not thread-safe: stated's loop thread owns each estimator, in its
// device's table entry (device_table.h).
#pragma once

#include <cstddef>
#include <cstdint>
#include <vector>

namespace metawall::state {

inline constexpr int64_t kDefaultClockWindowUs = 2'000'000;
inline constexpr size_t kDefaultClockWindowSamples = 64;

class ClockOffsetEstimator {
 public:
  // `window_us` at least 1, `max_samples` at least 1.
  explicit ClockOffsetEstimator(int64_t window_us = kDefaultClockWindowUs,
                                size_t max_samples = kDefaultClockWindowSamples);

  // One accepted packet: its send_time_us (the device's clock) and when stated accepted it
  // (`arrival_us`, stated's wall clock). False, and nothing changes, when `send_us` is 0.
  bool add(uint64_t send_us, uint64_t arrival_us);
  // Forgets every sample (a device that restarted, or whose send times are no longer its own).
  void reset();

  // Whether a sample is in the window (the estimate is 0 until one is).
  bool known() const { return size_ > 0; }
  // The estimate: the smallest arrival - send of the window, us; 0 when not known.
  int64_t offsetUs() const { return size_ > 0 ? ring_[head_].diff : 0; }
  // `send_time_us` on stated's clock: send + offsetUs(), clamped to [0, UINT64_MAX]; `send_time_us`
  // itself when not known.
  uint64_t toLocalUs(uint64_t send_time_us) const;

  // Entries of the monotone deque (<= max_samples): for tests of the bound.
  size_t size() const { return size_; }
  int64_t windowUs() const { return window_us_; }
  size_t maxSamples() const { return max_samples_; }

  // arrival - send as int64, saturated to [-(2^63 - 1), 2^63 - 1].
  static int64_t saturatedDiff(uint64_t arrival_us, uint64_t send_us);

 private:
  struct Sample {
    uint64_t arrival_us;
    int64_t diff;  // arrival - send, saturated
  };
  const Sample& back() const { return ring_[(head_ + size_ - 1) % ring_.size()]; }
  void popFront();
  void pushBack(const Sample& sample);

  int64_t window_us_;
  size_t max_samples_;
  // The monotone deque as a ring: size_ entries from head_, diff ascending, arrival ascending;
  // the front is the window's minimum. Its storage grows by doubling up to max_samples.
  std::vector<Sample> ring_;
  size_t head_ = 0;
  size_t size_ = 0;
};

}  // namespace metawall::state

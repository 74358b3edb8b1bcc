#include "metawall/pacing/frame_pacing.h"

#include <algorithm>

namespace metawall::pacing {

GrantWindow::GrantWindow(uint32_t frames_in_flight, uint64_t last_frame)
    : depth_(std::max<uint32_t>(1, frames_in_flight)), last_frame_(last_frame) {}

std::optional<uint64_t> GrantWindow::grantNext() {
  if (skip_past_ > last_granted_) {
    if (inFlight() > 0) return std::nullopt;  // frames in flight swap first, in order
    last_granted_ = last_swapped_ = skip_past_;
  }
  if (inFlight() >= depth_) return std::nullopt;
  if (last_frame_ != 0 && last_granted_ >= last_frame_) return std::nullopt;
  // Every peer refuses a frame number above the largest: granting one would stop the wall anyway.
  if (last_granted_ >= kMaxFrameNumber) return std::nullopt;
  return ++last_granted_;
}

void GrantWindow::skipPast(uint64_t frame) {
  skip_past_ = std::max(skip_past_, std::min(frame, kMaxFrameNumber));
}

void GrantWindow::swapped(uint64_t frame) {
  if (frame <= last_swapped_ || frame > last_granted_) return;
  last_swapped_ = frame;
}

FrameAssembler::FrameAssembler(std::vector<uint32_t> renderers, uint32_t window)
    : window_(std::max<uint32_t>(1, window)) {
  setRenderers(std::move(renderers));
}

void FrameAssembler::setRenderers(std::vector<uint32_t> renderers) {
  std::sort(renderers.begin(), renderers.end());
  renderers.erase(std::unique(renderers.begin(), renderers.end()), renderers.end());
  renderers_ = std::move(renderers);
}

bool FrameAssembler::isExpected(uint32_t renderer) const {
  return std::binary_search(renderers_.begin(), renderers_.end(), renderer);
}

void FrameAssembler::granted(uint64_t frame, uint64_t deadline_us) {
  if (frame <= last_completed_ || frame > last_completed_ + window_) return;
  open_[frame].deadline_us = deadline_us;
}

AddResult FrameAssembler::add(v1::Fragment&& fragment) {
  const uint64_t frame = fragment.frame();
  const uint32_t renderer = fragment.renderer_id();
  if (frame <= last_completed_) return AddResult::kLate;
  if (frame > last_completed_ + window_) return AddResult::kTooFarAhead;
  if (!isExpected(renderer)) return AddResult::kUnknownRenderer;
  auto& slot = open_[frame];
  const auto [it, fresh] = slot.fragments.try_emplace(renderer);
  if (!fresh) return AddResult::kDuplicate;
  it->second = std::move(fragment);
  return AddResult::kAccepted;
}

std::optional<ReadyFrame> FrameAssembler::takeReady(uint64_t now_us) {
  if (open_.empty()) return std::nullopt;
  auto it = open_.begin();
  // Frames leave in order, so the oldest open frame is always last_completed_ + 1; if that frame
  // has neither fragments nor a grant yet, it is simply not open: wait for it.
  if (it->first != last_completed_ + 1) return std::nullopt;
  Slot& slot = it->second;
  bool complete = true;
  for (uint32_t r : renderers_) complete = complete && slot.fragments.contains(r);
  const bool expired = slot.deadline_us.has_value() && now_us >= *slot.deadline_us;
  if (!complete && !expired) return std::nullopt;

  ReadyFrame ready;
  ready.frame = it->first;
  for (uint32_t r : renderers_) {
    if (!slot.fragments.contains(r)) ready.missing_renderers.push_back(r);
  }
  ready.degraded = !ready.missing_renderers.empty();
  ready.fragments.reserve(slot.fragments.size());
  for (auto& [renderer, fragment] : slot.fragments) ready.fragments.push_back(std::move(fragment));
  last_completed_ = it->first;
  open_.erase(it);
  return ready;
}

void FrameAssembler::skipPast(uint64_t frame) {
  if (frame <= last_completed_) return;
  open_.erase(open_.begin(), open_.upper_bound(frame));
  last_completed_ = frame;
}

std::optional<uint64_t> FrameAssembler::nextDeadline() const {
  if (open_.empty()) return std::nullopt;
  const auto& [frame, slot] = *open_.begin();
  if (frame != last_completed_ + 1) return std::nullopt;
  return slot.deadline_us;
}

SwapBarrier::SwapBarrier(std::set<uint32_t> compositors, uint32_t window)
    : window_(std::max<uint32_t>(1, window)) {
  for (uint32_t id : compositors) waited_from_[id] = 0;
}

bool SwapBarrier::inWindow(uint64_t frame) const {
  // Written so that no sum can wrap, whatever `frame` a peer named.
  return frame > last_released_ && frame - last_released_ <= window_;
}

ReadyResult SwapBarrier::ready(uint64_t frame, uint32_t id) {
  auto live = waited_from_.find(id);
  if (live == waited_from_.end()) return ReadyResult::kUnknown;
  if (frame <= last_released_) return ReadyResult::kReleased;
  if (!inWindow(frame)) return ReadyResult::kBeyondWindow;
  pending_[frame].reported.insert(id);
  // Dropped at a deadline and in step again: waited for from this frame on.
  if (live->second == kNever) live->second = frame;
  return ReadyResult::kAccepted;
}

void SwapBarrier::setDeadline(uint64_t frame, uint64_t deadline_us) {
  if (!inWindow(frame)) return;
  pending_[frame].deadline_us = deadline_us;
}

std::optional<BarrierRelease> SwapBarrier::takeReleasable(uint64_t now_us) {
  const uint64_t next = last_released_ + 1;
  auto it = pending_.find(next);
  if (it == pending_.end()) return std::nullopt;
  const Pending& head = it->second;
  BarrierRelease release;
  release.frame = next;
  bool waits_for_anyone = false;
  for (const auto& [id, from] : waited_from_) {
    const bool reported = head.reported.contains(id);
    if (!reported) release.missing.push_back(id);
    // Not waited for: dropped at a deadline, or back only from a later frame.
    if (from > next) continue;
    waits_for_anyone = true;
    if (!reported) release.timed_out.push_back(id);
  }
  const bool expired = head.deadline_us.has_value() && now_us >= *head.deadline_us;
  const bool complete = waits_for_anyone && release.timed_out.empty();
  if (!complete && !expired) return std::nullopt;
  // The ones that missed the deadline are not waited for again until they report in step.
  for (uint32_t id : release.timed_out) waited_from_[id] = kNever;
  pending_.erase(it);
  last_released_ = next;
  return release;
}

std::optional<uint64_t> SwapBarrier::nextDeadline() const {
  auto it = pending_.find(last_released_ + 1);
  if (it == pending_.end()) return std::nullopt;
  return it->second.deadline_us;
}

void SwapBarrier::remove(uint32_t id) {
  waited_from_.erase(id);
}

void SwapBarrier::add(uint32_t id) {
  waited_from_[id] = 0;
}

void SwapBarrier::skipPast(uint64_t frame) {
  if (frame <= last_released_) return;
  pending_.erase(pending_.begin(), pending_.upper_bound(frame));
  last_released_ = frame;
}

std::vector<uint32_t> SwapBarrier::dropped() const {
  std::vector<uint32_t> ids;
  for (const auto& [id, from] : waited_from_) {
    if (from == kNever) ids.push_back(id);
  }
  return ids;
}

}  // namespace metawall::pacing

#include "grant_queue.h"

#include <algorithm>
#include <utility>

#include "metawall/pacing/frame_pacing.h"

namespace metawall::renderd {

GrantQueue::Verdict GrantQueue::accept(const v1::Grant& grant, int64_t now_us) {
  const uint64_t frame = grant.frame();
  if (frame == 0) return Verdict::kFrameZero;
  if (frame > pacing::kMaxFrameNumber) return Verdict::kTooLarge;
  if (fresh_master_) {
    fresh_master_ = false;
  } else if (frame <= last_grant_) {
    return Verdict::kRepeated;
  }
  last_grant_ = frame;
  GrantedFrame& f = frames_.emplace_back();
  f.frame = frame;
  f.deadline_us = grant.deadline_us();
  f.quality_step = grant.quality_step();
  f.start_at_us = grant.start_at_us();
  f.granted_us = now_us;
  return Verdict::kQueued;
}

void GrantQueue::masterConnected() {
  fresh_master_ = true;
  frames_.clear();
}

void GrantQueue::asked(GrantedFrame& f, int64_t now_us) {
  f.snapshot_state = SnapshotState::kWaiting;
  f.asked_us = now_us;
}

GrantedFrame* GrantQueue::find(uint64_t frame) {
  for (auto& f : frames_) {
    if (f.frame == frame) return &f;
  }
  return nullptr;
}

bool GrantQueue::settleWith(uint64_t frame, const v1::Snapshot& snapshot) {
  GrantedFrame* f = find(frame);
  if (f == nullptr || f->snapshot_state != SnapshotState::kWaiting) return false;
  f->snapshot = snapshot;
  f->snapshot_state = SnapshotState::kHave;
  return true;
}

bool GrantQueue::settleWithout(uint64_t frame, std::string problem) {
  GrantedFrame* f = find(frame);
  if (f == nullptr || f->snapshot_state != SnapshotState::kWaiting) return false;
  f->snapshot_state = SnapshotState::kNone;
  f->snapshot_problem = std::move(problem);
  return true;
}

GrantQueue::Step GrantQueue::next(int64_t now_us, uint64_t wall_clock_us) {
  using Action = Step::Action;
  if (frames_.empty()) return {Action::kIdle, 0};
  GrantedFrame& f = frames_.front();
  const bool late = frames_.size() > 1 && f.deadline_us != 0 && wall_clock_us > f.deadline_us;
  if (f.snapshot_state == SnapshotState::kNotAsked) {
    if (late) return {Action::kSkip, 0};
    // The master's pacer asks for a later start; a deadline before it wins.
    const uint64_t start =
        f.deadline_us != 0 ? std::min(f.start_at_us, f.deadline_us) : f.start_at_us;
    if (start > wall_clock_us) return {Action::kWait, static_cast<int64_t>(start - wall_clock_us)};
    return {Action::kLatch, 0};
  }
  if (f.snapshot_state == SnapshotState::kWaiting) {
    const int64_t waited = now_us - f.asked_us;
    if (waited < snapshot_timeout_us_) return {Action::kWait, snapshot_timeout_us_ - waited};
    f.snapshot_state = SnapshotState::kNone;
    f.snapshot_problem = "stated_timeout";
  }
  return {late ? Action::kSkip : Action::kDraw, 0};
}

}  // namespace metawall::renderd

// The frames the master compositor granted a renderer and it has not drawn yet, and the policy
// that says which to draw, which to skip and how long to wait (docs/ARCHITECTURE.md data flow
// steps 2-3, and "a renderer that misses the deadline leaves its part out").
//
// A frame is drawn only when granted, at most once, in grant order. Its snapshot is asked of
// stated as late as the schedule allows (late latching): when the frame is the oldest and the
// renderer is about to draw it, not when it is granted, so a frame queued behind others does
// not carry a gaze that aged while they were drawn. (A caller that asks at the grant, the way
// before, calls asked() right after accept().) The oldest frame waits for its snapshot up to the
// snapshot timeout from the request; after that it is drawn with the last known state. A frame
// whose deadline passed while a newer one waits is skipped, so that a renderer that fell behind
// catches up instead of falling further back; one skipped before it was asked for costs stated
// nothing.
//
// Pure: no sockets, no loop, no clocks. Every time is passed in: `now_us` is the caller's
// monotonic clock (net::nowUs), `wall_clock_us` the wall clock the master's deadlines are on
// (net::wallClockUs). Threads: one owner; not thread-safe.
#pragma once

#include <cstddef>
#include <cstdint>
#include <deque>
#include <string>

#include "metawall/v1/snapshot.pb.h"
#include "metawall/v1/stream.pb.h"

namespace metawall::renderd {

// Where a granted frame's snapshot stands.
enum class SnapshotState {
  kNotAsked,  // not asked of stated yet (late latching: until the frame is about to be drawn)
  kWaiting,   // asked of stated, no answer yet
  kHave,      // stated's answer arrived: GrantedFrame::snapshot holds it
  kNone,      // none will come (GrantedFrame::snapshot_problem says why)
};

// One granted frame waiting to be drawn.
struct GrantedFrame {
  uint64_t frame = 0;
  uint64_t deadline_us = 0;   // the master's wall clock; 0: no deadline
  uint32_t quality_step = 0;  // the governor's step (Grant.quality_step)
  uint64_t start_at_us = 0;   // the master's wall clock: not started before (Grant.start_at_us)
  int64_t granted_us = 0;     // the caller's monotonic clock when the grant was accepted
  int64_t asked_us = 0;       // ... and when its snapshot was asked of stated (kWaiting on)
  SnapshotState snapshot_state = SnapshotState::kNotAsked;
  // Why kNone, for the log and the metric label: "stated_unreachable", "stated_timeout", ...
  std::string snapshot_problem;
  v1::Snapshot snapshot;  // valid when kHave
};

class GrantQueue {
 public:
  // `snapshot_timeout_us`: how long the oldest frame waits for its snapshot (>= 0).
  explicit GrantQueue(int64_t snapshot_timeout_us) : snapshot_timeout_us_(snapshot_timeout_us) {}

  // What accept() did with a grant.
  enum class Verdict {
    kQueued,     // back() is the new frame, its snapshot kNotAsked
    kFrameZero,  // frame 0 is no frame (frames are numbered from 1): dropped
    kTooLarge,   // above pacing::kMaxFrameNumber, which no master grants: dropped
    kRepeated,   // not newer than the last grant accepted: dropped
  };
  // Queues `grant`'s frame, granted at `now_us`. A grant must be newer than the last one
  // accepted, except the first after masterConnected(), which is taken whatever its number
  // within 1..pacing::kMaxFrameNumber. A dropped grant changes nothing: above all not
  // lastGrant(), which the next Hello reports (a master refuses a Hello.last_frame above
  // kMaxFrameNumber, so one bad grant taken would keep this renderer out of the wall).
  Verdict accept(const v1::Grant& grant, int64_t now_us);

  // The master's stream (re)connected and its handshake is done (no grant is taken from it
  // before: compositor_session.h). A restarted master numbers its grants after the peers'
  // Hello.last_frame (from 1 if it heard of none); one that only lost our stream resends its
  // outstanding grants. Either way what is queued is gone, and its first grant now is where we
  // stand.
  void masterConnected();

  // The caller asked stated for the snapshot of `f` (a queued frame, kNotAsked) at `now_us`:
  // it is kWaiting from now, its timeout counted from here.
  void asked(GrantedFrame& f, int64_t now_us);

  // Frame `frame`'s snapshot arrived. True when a queued frame was waiting for it (it is kHave
  // now); false when the frame is not queued (drawn, skipped, dropped), was not asked for, or was
  // settled already.
  bool settleWith(uint64_t frame, const v1::Snapshot& snapshot);
  // No snapshot will come for `frame`, for the reason `problem` (a metric label). True when a
  // queued frame was waiting for it (it is kNone now), false as for settleWith.
  bool settleWithout(uint64_t frame, std::string problem);

  // What to do about the oldest frame.
  struct Step {
    enum class Action {
      kIdle,   // nothing is queued
      kLatch,  // ask stated for front()'s snapshot now (then asked()), and ask next() again
      kWait,   // its snapshot is awaited: ask again in `wait_us`
      kSkip,   // its deadline passed and a newer frame waits: pop it without drawing
      kDraw,   // draw front(), then pop it
    };
    Action action = Action::kIdle;
    int64_t wait_us = 0;  // kWait only, > 0
  };
  // The policy, for the oldest frame at `now_us` / `wall_clock_us`. A frame not asked for yet is
  // skipped if it is late (as below), waited for until its start_at_us (never past its
  // deadline), and then latched. A frame still waiting for its snapshot once
  // snapshot_timeout_us has passed since it was asked for becomes kNone ("stated_timeout") here
  // and is then judged like any other; one still within its timeout is waited for, whatever its
  // deadline.
  Step next(int64_t now_us, uint64_t wall_clock_us);

  // The oldest and the newest queued frame. Precondition: !empty().
  GrantedFrame& front() { return frames_.front(); }
  GrantedFrame& back() { return frames_.back(); }
  // Drops the oldest frame. Precondition: !empty().
  void pop() { frames_.pop_front(); }

  bool empty() const { return frames_.empty(); }
  size_t size() const { return frames_.size(); }
  // The newest frame accepted (0 before any): what Hello.last_frame reports.
  uint64_t lastGrant() const { return last_grant_; }

 private:
  GrantedFrame* find(uint64_t frame);

  int64_t snapshot_timeout_us_;
  std::deque<GrantedFrame> frames_;  // oldest first
  uint64_t last_grant_ = 0;
  bool fresh_master_ = false;
};

}  // namespace metawall::renderd

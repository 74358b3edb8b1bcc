// FollowerPacing: how a compositor other than the master (a follower) takes the grants it gets
// from the master (docs/ARCHITECTURE.md data flow step 2, and "A daemon that restarts rejoins at
// the next grant"), pure: no sockets, no event loop, no clock. The daemon tells it of each new
// stream to the master and each grant; it answers with what the frame ring must do before the
// grant is taken:
//
//   The first grant on a new stream is the oldest frame in flight. Frames older than it were
//   released without this compositor: the ones it composited will never be shown (drop them),
//   the ones it never got are complete without it (skip them).
//   A master that grants a frame this compositor already presented restarted and heard of no
//   newer frame: everything starts over from that grant.
//   On one stream grants never skip a number, but a gap is skipped all the same, and a grant
//   more than D frames ahead of the last completed frame (D = frames_in_flight) moves the frames
//   before its window out of the way.
//
// Frame numbers from the master are checked before anything is done with them, so that a broken
// master cannot move this compositor's frames somewhere absurd: a grant of frame 0, of a frame
// above pacing::kMaxFrameNumber, or of a frame at or below one granted before on the same stream
// (on one stream grants only go up) is refused; so is a release of a frame never granted (above
// every grant seen since the start or the last start over), of frame 0 or above
// pacing::kMaxFrameNumber. A refused message changes nothing here; the daemon drops it, counts
// it and logs it rate-limited (docs/ARCHITECTURE.md "Style").
//
// Threads: single-threaded (the loop's thread).
#pragma once

#include <cstdint>

#include "metawall/core/result.h"

namespace metawall::compositord {

// What the frame ring does before it takes a grant, in this order.
struct GrantPlan {
  // The master restarted: forget every frame (open, composited, released, presented).
  bool start_over = false;
  // Nonzero: composited frames older than this were released without this compositor; drop
  // them unshown.
  uint64_t drop_before = 0;
  // Nonzero: frames up to this one are complete without being composited (never granted here).
  // Always above the last completed frame the plan was made for (after a start over: above 0).
  uint64_t skip_through = 0;
};

class FollowerPacing {
 public:
  // `frames_in_flight`: the wall's D (a smaller value than 1 is taken as 1).
  explicit FollowerPacing(uint32_t frames_in_flight);

  // A new stream to the master is up: its first grant is planned as the oldest in flight.
  void connected() {
    fresh_stream_ = true;
    stream_last_grant_ = 0;
  }

  // The master granted `frame`; `last_presented` and `last_completed` are the frame ring's
  // newest presented and newest completed frame (0: none). The plan, and the grant counts as
  // seen; or an error saying why the grant is refused (see the header), and nothing changes.
  core::Result<GrantPlan> onGrant(uint64_t frame, uint64_t last_presented, uint64_t last_completed);

  // The master released `frame`: an error when it is refused (see the header), else the
  // release may be carried out (the frame ring ignores one it has seen already).
  core::Status onRelease(uint64_t frame) const;

  // The newest grant seen since the start or the last start over (0: none), for Hello.last_frame.
  uint64_t lastGrantSeen() const { return last_grant_seen_; }

 private:
  uint32_t frames_in_flight_;
  bool fresh_stream_ = false;
  uint64_t last_grant_seen_ = 0;
  uint64_t stream_last_grant_ = 0;  // the newest grant on the current stream (0: none yet)
};

}  // namespace metawall::compositord

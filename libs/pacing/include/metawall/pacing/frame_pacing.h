// Frame pacing of the Metabuffer emulation (docs/ARCHITECTURE.md data flow steps 2, 7, 8), as pure
// state machines the compositor daemon drives from its loop; no clocks or sockets of their own
// (times are passed in), so every rule is unit-tested without processes.
//
//   GrantWindow     master: which frame may be granted next (at most D in flight).
//   FrameAssembler  every compositor: collects each frame's fragments per renderer and says when
//                   a frame is ready — every expected fragment arrived, or its deadline passed
//                   (then degraded, with the missing renderers named).
//   SwapBarrier     master: releases swap N once every compositor it waits for reported N
//                   ready, or at N's deadline without the ones that did not (then degraded,
//                   with the missing compositors named).
// All three are single-threaded (the loop's thread). Each holds state for a bounded window of
// frames only, whatever numbers its input names: a peer that claims frames far ahead costs no
// memory (the bounds are in each class's comment).
#pragma once

#include <cstdint>
#include <deque>
#include <map>
#include <optional>
#include <set>
#include <vector>

#include "metawall/v1/stream.pb.h"

namespace metawall::pacing {

// The largest frame number: 2^53, so every frame number stays exact as a JSON number (a double)
// in stats.json, and no count can wrap. No frame above it is granted (GrantWindow), and a peer
// that names one (Hello.last_frame, a Grant, a SwapReady, a SwapRelease) is out of protocol.
// 2^53 frames are 9.5 million years at 30 Hz: only a peer's claim gets near it.
inline constexpr uint64_t kMaxFrameNumber = uint64_t{1} << 53;

class GrantWindow {
 public:
  // `frames_in_flight` >= 1 (D); `last_frame` is the last frame to grant, 0 = no end.
  GrantWindow(uint32_t frames_in_flight, uint64_t last_frame);

  // The next frame (1, 2, ...) if fewer than D frames are granted and not yet swapped, marking it
  // granted; nullopt when the window is full, the last frame was granted, frame kMaxFrameNumber
  // was granted (the numbers are used up), or a skip (skipPast) waits for the frames in flight.
  // After a skip the frame returned is not lastGranted() + 1: the caller moves its assembler and
  // barrier past the frames in between.
  std::optional<uint64_t> grantNext();

  // Frame numbers up to `frame` are taken: a peer rendered or presented them under a master that
  // restarted since (Hello.last_frame), so granting them again would repeat numbers in stats,
  // stitched frames and stated's latched snapshots. The next grant is then above `frame`. With
  // nothing in flight it applies at once; otherwise no frame is granted until the frames in
  // flight have swapped (they release in order), and the grant after them jumps. A `frame` at
  // or below lastGranted() or an earlier skip changes nothing; one above kMaxFrameNumber is
  // clamped to it (and then nothing more is granted). Frames skipped count as swapped
  // (finished() may become true).
  void skipPast(uint64_t frame);

  // Frame `frame` swapped: frees its slot. Swaps arrive in frame order; an old or unknown frame
  // is ignored.
  void swapped(uint64_t frame);

  uint64_t lastGranted() const { return last_granted_; }
  uint64_t lastSwapped() const { return last_swapped_; }
  uint64_t inFlight() const { return last_granted_ - last_swapped_; }
  // True once the last frame swapped (never for an endless run).
  bool finished() const { return last_frame_ != 0 && last_swapped_ >= last_frame_; }

 private:
  uint32_t depth_;
  uint64_t last_frame_;
  uint64_t last_granted_ = 0;
  uint64_t last_swapped_ = 0;
  uint64_t skip_past_ = 0;  // pending skipPast target, applied once nothing is in flight
};

// A frame ready to composite: its fragments in renderer-id order (the precedence order of
// pixels::compositeFrame), and which expected renderers sent nothing in time.
struct ReadyFrame {
  uint64_t frame = 0;
  bool degraded = false;
  std::vector<uint32_t> missing_renderers;
  std::vector<v1::Fragment> fragments;
};

enum class AddResult {
  kAccepted,
  kLate,             // the frame was already composited: dropped, count it
  kDuplicate,        // this renderer already sent this frame: dropped
  kUnknownRenderer,  // not one of the expected renderers: dropped
  kTooFarAhead,      // more than `window` frames ahead of the oldest open frame: dropped
};

class FrameAssembler {
 public:
  // `renderers`: the ids whose fragment every frame waits for. `window`: how many frames past the
  // last completed one may be open at once (the grant depth D is enough; more is tolerated).
  FrameAssembler(std::vector<uint32_t> renderers, uint32_t window);

  // Frame `frame` was granted with compositing deadline `deadline_us` (master's clock, which the
  // daemons share on one host or through NTP). Opens the frame if needed. A frame that gets
  // fragments before its grant is open without a deadline until the grant arrives.
  void granted(uint64_t frame, uint64_t deadline_us);

  // Takes ownership of a validated fragment. Frame and renderer come from the fragment.
  AddResult add(v1::Fragment&& fragment);

  // The oldest open frame if it is complete, or if its deadline is set and `now_us` >= it. Frames
  // leave strictly in order; a later frame that is complete waits for the earlier one.
  std::optional<ReadyFrame> takeReady(uint64_t now_us);

  // Deadline of the oldest open frame, for the loop's timer; nullopt if none or not granted yet.
  std::optional<uint64_t> nextDeadline() const;

  // The expected set changes (a renderer left or rejoined): applies to frames not yet complete.
  void setRenderers(std::vector<uint32_t> renderers);

  // Frames up to `frame` are complete without being composited (never granted here, or numbered
  // by a master before its restart): open frames up to it are dropped. An older `frame` changes
  // nothing.
  void skipPast(uint64_t frame);

  uint64_t lastCompleted() const { return last_completed_; }

 private:
  struct Slot {
    std::optional<uint64_t> deadline_us;
    std::map<uint32_t, v1::Fragment> fragments;  // by renderer id: ordered, unique
  };
  bool isExpected(uint32_t renderer) const;

  std::vector<uint32_t> renderers_;  // sorted
  uint32_t window_;
  uint64_t last_completed_ = 0;
  std::map<uint64_t, Slot> open_;
};

// What SwapBarrier::ready did with a report.
enum class ReadyResult {
  kAccepted,      // counted towards the frame's release
  kReleased,      // the frame was released (or skipped) already: ignored
  kUnknown,       // not a compositor of the barrier (never added, or removed since): ignored
  kBeyondWindow,  // more than `window` frames past the last released one: dropped
};

// A frame the barrier let go.
struct BarrierRelease {
  uint64_t frame = 0;
  // The compositors of the barrier that had not reported the frame, ascending: released without
  // them (a degraded swap), because they missed this frame's deadline or an earlier one and are
  // not back yet. Empty when every one reported.
  std::vector<uint32_t> missing;
  // Of `missing`, those dropped at this frame's deadline (they were waited for until then).
  std::vector<uint32_t> timed_out;
};

// The swap barrier (docs/ARCHITECTURE.md data flow step 8).
//
// Deadlines. A frame may carry a deadline (setDeadline). A compositor that has not reported the
// frame when its deadline passes is dropped from the barrier: the frame is released without it
// (BarrierRelease::missing), and the frames after it do not wait for it either, so one silent
// compositor costs the wall one deadline, not one per frame. It rejoins with its next report of
// a frame not yet released: it is waited for again from that frame on. A report of a frame
// already released does not bring it back (it is still behind the wall). A frame without a
// deadline waits for every compositor as long as it takes.
//
// Bound. Reports and deadlines are kept only for the `window` frames after the last released
// one; ready() drops a report beyond them. So the barrier never holds more than `window` frames
// of at most one report per compositor, whatever frame numbers it is told of. The master passes
// its grant depth D (frames_in_flight): no frame beyond the D after the last release is ever
// granted, so none can be composited.
class SwapBarrier {
 public:
  // `compositors`: the ids that must report each frame ready. `window`: how many frames past the
  // last released one it keeps (a smaller value than 1 is taken as 1).
  SwapBarrier(std::set<uint32_t> compositors, uint32_t window);

  // Compositor `id` reports frame `frame` composited; a compositor dropped at a deadline rejoins
  // with it (see above). A second report of the same frame changes nothing.
  ReadyResult ready(uint64_t frame, uint32_t id);

  // Frame `frame` is released at `deadline_us` at the latest (a time on the caller's clock, the
  // one takeReleasable is given). Ignored for a frame released already or beyond the window.
  void setDeadline(uint64_t frame, uint64_t deadline_us);

  // The next frame, in order, that every compositor waited for has reported, or whose deadline
  // has passed at `now_us`; nullopt if none. Frames release in order: frame N+1 waits for N. A
  // frame with no compositor left to wait for (every one was dropped) waits for a report or its
  // deadline, so frames never release faster than someone composites them or time passes.
  std::optional<BarrierRelease> takeReleasable(uint64_t now_us);

  // The deadline of the next frame to release (the head of the barrier), for the caller's timer;
  // nullopt when it has none.
  std::optional<uint64_t> nextDeadline() const;

  // A compositor died (its stream closed) or came back. The barrier stops waiting for a removed
  // one, so the rest of the wall goes on; one added is waited for in every frame not yet
  // released, even if it was dropped at a deadline before.
  void remove(uint32_t id);
  void add(uint32_t id);

  // Frames up to `frame` count as released (the grant window skipped them): reports of them are
  // forgotten and the next releasable frame is frame + 1. An older `frame` changes nothing.
  void skipPast(uint64_t frame);

  uint64_t lastReleased() const { return last_released_; }
  // Compositors dropped at a deadline that have not rejoined since, ascending.
  std::vector<uint32_t> dropped() const;
  // Frames the barrier holds reports or a deadline of (at most `window`).
  size_t framesHeld() const { return pending_.size(); }

 private:
  struct Pending {
    std::set<uint32_t> reported;
    std::optional<uint64_t> deadline_us;
  };
  // A compositor is waited for at frame N while N >= its entry; kNever: dropped at a deadline.
  static constexpr uint64_t kNever = UINT64_MAX;
  bool inWindow(uint64_t frame) const;

  uint32_t window_;
  std::map<uint32_t, uint64_t> waited_from_;  // the live compositors
  std::map<uint64_t, Pending> pending_;       // frames after last_released_, within the window
  uint64_t last_released_ = 0;
};

}  // namespace metawall::pacing

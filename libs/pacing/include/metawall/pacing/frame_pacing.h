// Frame pacing of the Metabuffer emulation (docs/ARCHITECTURE.md data flow steps 2, 7, 8), as pure
// state machines the compositor daemon drives from its loop; no clocks or sockets of their own
// (times are passed in), so every rule is unit-tested without processes.
//
//   GrantWindow     master: which frame may be granted next (at most D in flight).
//   FrameAssembler  every compositor: collects each frame's fragments per renderer and says when
//                   a frame is ready — every expected fragment arrived, or its deadline passed
//                   (then degraded, with the missing renderers named).
//   SwapBarrier     master: releases swap N once every live compositor reported N ready.
// All three are single-threaded (the loop's thread).
#pragma once

#include <cstdint>
#include <deque>
#include <map>
#include <optional>
#include <set>
#include <vector>

#include "metawall/v1/stream.pb.h"

namespace metawall::pacing {

// The largest frame number a peer may claim (Hello.last_frame): 2^53, so every frame number stays
// exact as a JSON number (a double) in stats.json, and a hostile Hello cannot wrap the count.
inline constexpr uint64_t kMaxFrameNumber = uint64_t{1} << 53;

class GrantWindow {
 public:
  // `frames_in_flight` >= 1 (D); `last_frame` is the last frame to grant, 0 = no end.
  GrantWindow(uint32_t frames_in_flight, uint64_t last_frame);

  // The next frame (1, 2, ...) if fewer than D frames are granted and not yet swapped, marking it
  // granted; nullopt when the window is full, the last frame was granted, or a skip (skipPast)
  // waits for the frames in flight. After a skip the frame returned is not lastGranted() + 1:
  // the caller moves its assembler and barrier past the frames in between.
  std::optional<uint64_t> grantNext();

  // Frame numbers up to `frame` are taken: a peer rendered or presented them under a master that
  // restarted since (Hello.last_frame), so granting them again would repeat numbers in stats,
  // stitched frames and stated's latched snapshots. The next grant is then above `frame`. With
  // nothing in flight it applies at once; otherwise no frame is granted until the frames in
  // flight have swapped (they release in order), and the grant after them jumps. A `frame` at
  // or below lastGranted() or an earlier skip changes nothing; one above kMaxFrameNumber is
  // clamped to it. Frames skipped count as swapped (finished() may become true).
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

class SwapBarrier {
 public:
  // `compositors`: the ids that must report each frame ready.
  explicit SwapBarrier(std::set<uint32_t> compositors);

  // Compositor `id` reports frame `frame` composited. Unknown ids and frames already released are
  // ignored.
  void ready(uint64_t frame, uint32_t id);

  // The next frame, in order, that every live compositor reported; nullopt if none. Frames
  // release in order: frame N+1 waits for N.
  std::optional<uint64_t> takeReleasable();

  // A compositor died (its stream closed) or came back. The barrier stops waiting for a removed
  // one, so the rest of the wall goes on.
  void remove(uint32_t id);
  void add(uint32_t id);

  // Frames up to `frame` count as released (the grant window skipped them): reports of them are
  // forgotten and the next releasable frame is frame + 1. An older `frame` changes nothing.
  void skipPast(uint64_t frame);

  uint64_t lastReleased() const { return last_released_; }

 private:
  std::set<uint32_t> live_;
  std::map<uint64_t, std::set<uint32_t>> reported_;
  uint64_t last_released_ = 0;
};

}  // namespace metawall::pacing

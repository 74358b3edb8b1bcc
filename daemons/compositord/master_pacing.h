// MasterPacing: the master compositor's pacing rules (docs/ARCHITECTURE.md data flow steps 2 and
// 8, and "Governor"), pure: no sockets, no event loop, no clock of its own. The daemon tells it
// who joined and who left, which compositor composited which frame, and what time it is; it
// answers with the grants and the releases to send. It drives libs/pacing's GrantWindow and
// SwapBarrier and libs/wall's LodGovernor, and holds the rules that join them:
//
//   Start wait. No frame is granted until every expected renderer and every other compositor
//   has said Hello, or until the daemon forces the start (its start wait ran out) and at least
//   one renderer has joined: the timeout means "start with whoever is there", not "number
//   frames for nobody" (a wall without renderers in its config starts at once).
//   Rejoining. A peer that joins while frames are in flight is sent those grants at once
//   (grantsInFlight), so it takes part in them. A compositor that leaves is not waited for at
//   the barrier, and is again from the moment it is back.
//   Barrier deadline. A frame's swap barrier waits until its compositing deadline (the grant's
//   deadline_us) plus a grace of max(deadline_ms, kMinBarrierGraceMs), i.e. at least twice the
//   compositing deadline after the grant. Every live compositor composites a frame at its
//   compositing deadline at the latest; the grace covers compositing, the sinks of the frame
//   before and the trip to the master on a slow, shared machine. A compositor that has not
//   reported the frame by then is dropped from the barrier (pacing::SwapBarrier): the frame is
//   released without it (Release::missing_compositors), as are the following frames, until it
//   reports a frame in step again; then it rejoins the frames after that one.
//   SwapReady checks. A report of a frame never granted (above the newest grant, and above
//   every number a peer's Hello claimed) or of no frame at all (0, above
//   pacing::kMaxFrameNumber) is out of protocol: the daemon drops it and closes the stream. A
//   report of a frame released already, or numbered before this master started, is ignored.
//   The barrier keeps reports of the D frames in flight only (D = frames_in_flight).
//   Frame numbers. Every peer's Hello carries the newest frame it saw (Hello.last_frame), under
//   this master or one before a restart. Grants stay above the largest: before the first grant
//   at once; later, once the frames in flight have been released, the next grant jumps past it
//   (GrantWindow::skipPast) and the barrier moves past the numbers skipped. So frame numbers
//   keep increasing across a master restart.
//   Governor. A frame's time is the interval between its release and the release of the frame
//   before it (the rate the wall shows frames at); a gap in the numbers starts the measure over.
//
// Threads: single-threaded (the loop's thread).
#pragma once

#include <cstdint>
#include <map>
#include <optional>
#include <set>
#include <vector>

#include "metawall/pacing/frame_pacing.h"
#include "metawall/pacing/start_pacer.h"
#include "metawall/wall/lod_governor.h"

namespace metawall::compositord {

// The least grace after a frame's compositing deadline before its barrier goes on without a
// compositor that did not report it.
inline constexpr uint32_t kMinBarrierGraceMs = 2000;

struct MasterPacingConfig {
  uint32_t frames_in_flight = 2;  // D >= 1 (a smaller value is taken as 1)
  uint64_t last_frame = 0;        // the last frame to grant; 0 = no end
  uint32_t deadline_ms = 500;     // a grant's compositing deadline, after the grant
  // The start waits for each of these: every renderer a frame waits for, and the wall's other
  // compositors (every id but 0).
  std::vector<uint32_t> renderers;
  std::vector<uint32_t> compositors;
  wall::GovernorConfig governor;  // target_ms <= 0: no governor, every grant at step 0
  bool pace_starts = false;       // Grant.start_at_us from a pacing::StartPacer, else 0
  // The least time between two grants, µs (--max-fps: a live window's refresh); 0 = none.
  uint64_t min_grant_interval_us = 0;
};

// The least grant interval of at most `max_fps` grants a second; 0 (no cap) for max_fps <= 0.
inline uint64_t minGrantIntervalUs(double max_fps) {
  return max_fps > 0 ? static_cast<uint64_t>(1e6 / max_fps) : 0;
}

// One grant as it goes on the wire (v1::Grant).
struct Grant {
  uint64_t frame = 0;
  uint64_t deadline_us = 0;  // wall clock
  uint32_t quality_step = 0;
  uint64_t start_at_us = 0;  // wall clock; 0: at once
};

// A new grant, to send to every renderer and compositor that said Hello.
struct NewGrant {
  Grant grant;
  // Nonzero when the grant jumped: frames up to this number were numbered before this master
  // started (a peer's Hello.last_frame). None of them is in flight; the barrier has moved past
  // them and the caller's frame assembler must too. 0 when the grant follows the one before.
  uint64_t renumbered_through = 0;
};

// What one frame's time did to the governor (fed only between consecutive frames).
struct GovernorFeed {
  uint32_t step_before = 0;
  uint32_t step_after = 0;
  double smoothed_ms = 0;
};

// A swap release, to send to every other compositor.
struct Release {
  uint64_t frame = 0;
  uint64_t release_time_us = 0;  // wall clock, the `now_us` it was taken at
  // Not fed for a frame released at its barrier deadline: its time is the wait for a silent
  // compositor, not what the renderers' quality costs.
  std::optional<GovernorFeed> governor;
  // Connected compositors the frame was released without (they had not reported it), ascending;
  // empty for a whole swap. `timed_out`: of them, those dropped at this frame's deadline.
  std::vector<uint32_t> missing_compositors;
  std::vector<uint32_t> timed_out;
};

// What swapReady did with a report.
enum class SwapReadyCheck {
  kAccepted,    // counted at the barrier
  kIgnored,     // released already, numbered before this master, or from a compositor not
                // waited for (it left)
  kNotGranted,  // above the newest grant: out of protocol
  kNoFrame,     // frame 0 or above pacing::kMaxFrameNumber: out of protocol
};

// Granting has just started: who was still missing (empty unless forced).
struct StartReport {
  std::vector<uint32_t> missing_renderers;    // ascending
  std::vector<uint32_t> missing_compositors;  // ascending
};

class MasterPacing {
 public:
  explicit MasterPacing(MasterPacingConfig config);

  // Renderer or compositor `id` said Hello having seen frames up to `last_frame` (the peer table
  // has checked it against pacing::kMaxFrameNumber). A compositor is waited for at the barrier
  // from now on. A peer that joins again (a new stream) joins once more; no leave comes between.
  // Returns true when `last_frame` is above the newest grant of a master that already started:
  // the frames in flight finish, then grants go on from last_frame + 1 (worth a warning).
  bool rendererJoined(uint32_t id, uint64_t last_frame);
  bool compositorJoined(uint32_t id, uint64_t last_frame);
  // Its stream closed. A compositor that left is no longer waited for at the barrier; either is
  // waited for again by a start wait that has not ended.
  void rendererLeft(uint32_t id);
  void compositorLeft(uint32_t id);

  // The grants in flight, oldest first, each as it was first sent, for a peer that just joined;
  // empty before the start.
  std::vector<Grant> grantsInFlight() const;

  // Starts granting once every renderer and compositor of the config has joined (and not left
  // since), or once it has been `forced` (in this call or an earlier one) and a renderer is
  // connected (or the config names none). The report when granting started in this call;
  // nullopt when it had started before or still waits.
  std::optional<StartReport> tryStart(bool forced);
  bool started() const { return started_; }
  // True while a forced start waits for its first renderer.
  bool waitingForARenderer() const;

  // The next grant at wall clock `now_us` (its deadline is now_us + deadline_ms, its barrier's
  // that plus the grace), at the governor's current step; nullopt before the start, with D
  // frames in flight, after the last frame, or while a jump past a peer's last_frame waits for
  // the frames in flight.
  std::optional<NewGrant> nextGrant(uint64_t now_us);

  // For the start pacer: the master's own compositor held every fragment of `frame` at
  // `assembled_us` (a frame composited whole), and its sinks had shown it at `shown_us`.
  void assembled(uint64_t frame, uint64_t assembled_us) { starts_.assembled(frame, assembled_us); }
  void shown(uint64_t frame, uint64_t shown_us) { starts_.shown(frame, shown_us); }

  // Compositor `id` (0: the master itself) composited `frame`: checked as the header says.
  SwapReadyCheck swapReady(uint64_t frame, uint32_t id);

  // The next frame, in order, that every compositor waited for has composited, or whose barrier
  // deadline has passed at wall clock `now_us`, released then: its slot in the grant window is
  // free again and the governor has been fed. nullopt when there is none.
  std::optional<Release> nextRelease(uint64_t now_us);

  // When the oldest frame in flight stops waiting for compositors that have not reported it
  // (wall clock), for the daemon's timer; nullopt when nothing is in flight.
  std::optional<uint64_t> nextBarrierDeadline() const { return barrier_.nextDeadline(); }
  // With a least grant interval: when the next grant may go out, if that is after `now_us` (a
  // timer for the caller); nullopt otherwise.
  std::optional<uint64_t> nextGrantDue(uint64_t now_us) const;
  // Compositors dropped from the barrier at a deadline that have not reported in step since.
  std::vector<uint32_t> droppedCompositors() const { return barrier_.dropped(); }
  // Frames the barrier holds reports of (at most D).
  size_t barrierFramesHeld() const { return barrier_.framesHeld(); }

  // True once the last frame (config.last_frame) has been released; never for an endless run.
  bool finished() const { return window_.finished(); }
  uint64_t inFlight() const { return window_.inFlight(); }
  uint64_t lastGranted() const { return window_.lastGranted(); }
  uint64_t lastReleased() const { return window_.lastSwapped(); }
  uint32_t qualityStep() const { return governor_.step(); }

 private:
  bool joined(uint64_t last_frame);
  std::optional<GovernorFeed> feedGovernor(uint64_t frame, uint64_t release_time_us, bool on_time);

  MasterPacingConfig config_;
  pacing::GrantWindow window_;
  pacing::SwapBarrier barrier_;
  wall::LodGovernor governor_;
  pacing::StartPacer starts_;
  std::set<uint32_t> renderers_present_;
  std::set<uint32_t> compositors_present_;
  std::map<uint64_t, Grant> in_flight_;  // granted, not released
  bool started_ = false;
  uint64_t last_grant_us_ = 0;     // wall clock of the newest grant; 0 before the first
  bool start_forced_ = false;      // the start wait ran out
  uint64_t peers_last_frame_ = 0;  // the largest Hello.last_frame so far
  uint64_t governor_last_frame_ = 0;
  uint64_t governor_last_release_us_ = 0;
};

}  // namespace metawall::compositord

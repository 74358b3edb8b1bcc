// StartPacer: when the renderers should start drawing a frame the master grants (Grant.
// start_at_us), so that where the renderers are idle the frames in flight do not add a frame of
// gaze age (docs/ARCHITECTURE.md, "Late latching").
//
// With D frames in flight the master grants frame N as soon as frame N - D is released. Where the
// renderers are faster than the compositors, they draw N at once and its fragments then wait at
// the compositors while those composite and show N - 1: the frame is shown with a gaze a frame
// older than it needed to be. The pacer tells the renderers to start N later instead: at the time
// the compositors are expected to be free for it, less the time the renderers take to deliver a
// frame, less a margin. A renderer latches its snapshot when it starts (late latching), so the
// frame's gaze is that much fresher; the frame rate stays, as the compositors still get each
// frame in time.
//
//   free(N)  = release(N - 1) + scanout: the compositors show N - 1 before they composite N.
//              release(N - 1) is its release if known, else the newest release plus a frame
//              period for each frame between.
//   start(N) = free(N) - lead - margin, never more than two periods after now; 0 (at once)
//              when that is not later than now.
// The estimates, over the last kStartPacerWindow frames, lean the safe way (a fragment early waits
// a little; one late holds the frame back): lead is a high percentile of how long the renderers
// took from the start they were given (or the grant) to the master compositor holding every
// fragment, scanout a low one of the master's release-to-shown time, the period a low one of the
// intervals between consecutive releases. The margin is 1 ms plus a tenth of the period. A frame
// whose renderers fell behind (they drew it later than told, or the wall is renderer-bound)
// shows in the lead, which then leaves no room: the pacer starts frames at once again. Until
// kStartPacerMinSamples of each are in, and for a wall with one frame in flight (nothing waits
// behind another frame), every frame starts at once.
//
// Pure: times are wall clock microseconds (the master's), passed in. Bounded: the windows keep
// kStartPacerWindow samples each and the grants of the frames in flight. Threads: one owner.
#pragma once

#include <cstddef>
#include <cstdint>
#include <deque>
#include <map>

namespace metawall::pacing {

inline constexpr size_t kStartPacerWindow = 32;
inline constexpr size_t kStartPacerMinSamples = 8;

class StartPacer {
 public:
  // `frames_in_flight` (D): with 1 the pacer never holds a frame.
  explicit StartPacer(uint32_t frames_in_flight) : frames_in_flight_(frames_in_flight) {}

  // When the renderers should start `frame`, granted now (`now_us`); 0: at once. Records the
  // grant (and the start given) for the lead of the frame.
  uint64_t grant(uint64_t frame, uint64_t now_us);
  // The master compositor held every fragment of `frame` at `assembled_us` (a frame composited
  // whole; a degraded one says nothing of the renderers' lead).
  void assembled(uint64_t frame, uint64_t assembled_us);
  // `frame` was released at `release_us`.
  void released(uint64_t frame, uint64_t release_us);
  // The master's sinks had shown `frame` at `shown_us`.
  void shown(uint64_t frame, uint64_t shown_us);
  // Every frame is forgotten (the master started over: new numbering, maybe new peers).
  void reset();

  // The estimates, ms, for logs and tests; 0 while not known.
  double leadMs() const;
  double scanoutMs() const;
  double periodMs() const;

 private:
  static void push(std::deque<int64_t>& window, int64_t value);
  static int64_t quantile(const std::deque<int64_t>& window, double q);

  uint32_t frames_in_flight_;
  // Frames granted, not yet released -> the start given, else the grant (what the lead counts
  // from).
  std::map<uint64_t, uint64_t> granted_from_us_;
  std::map<uint64_t, uint64_t> releases_;  // the newest releases (a few), frame -> time
  std::deque<int64_t> lead_us_, scanout_us_, period_us_;
};

}  // namespace metawall::pacing

// The frame-time governor: the master compositor feeds it every frame's measured time and sends
// the step it returns (the quality step, 0 = full quality) with each frame grant; every renderer
// multiplies its level's LOD error threshold tau by tauMultiplier(step, level, ...). A pure state
// machine (no clocks; times are passed in), single-threaded, so every rule is unit-tested.
//
// A cut's triangle count scales roughly as 1/tau^2 and frame time roughly with triangles, so the
// governor trades detail for time. It follows the dynamic-resolution pattern (drop fast, raise
// slowly, with hysteresis) rather than a proportional controller, which would oscillate around
// the budget: frame times are noisy and each step is a discrete jump in cost.
#pragma once

#include <cstdint>
#include <vector>

namespace metawall::wall {

// The tau multiplier per step: 2^(1/4), so one step multiplies one level's tau by about 1.19 and
// its triangle count by about 0.71.
inline constexpr double kTauStepFactor = 1.189207115002721;

// The largest step the governor ever sends: the smallest step at which every level's multiplier is
// at its cap 1/quality_floor, so that further steps would change nothing. With n the smallest
// integer such that kTauStepFactor^n >= 1/quality_floor (n = 8 for a floor of 0.25), it is
// levels·n; 0 for a floor of 1. Preconditions: levels >= 1, quality_floor in (0, 1] (the wall
// file's floor; checked by assert only).
uint32_t maxQualityStep(int levels, double quality_floor);

// Level `level`'s tau multiplier at quality step `step`. Steps are dealt to the levels round-robin,
// the outermost level first and the fovea (level 0) last in every round: step 1 goes to level
// levels−1, step 2 to levels−2, ..., step `levels` to level 0, step levels+1 to levels−1 again.
// A level that got m of the first `step` steps has the multiplier kTauStepFactor^m, capped at
// 1/quality_floor: a level at its cap keeps it, and the steps dealt to it later are not applied
// (they are not passed on to other levels either, so the schedule never depends on the cap).
// Hence 1 at step 0, non-decreasing in `step`, and exactly 1/quality_floor for every level at
// maxQualityStep and beyond. Preconditions: levels >= 1, 0 <= level < levels, quality_floor in
// (0, 1] (checked by assert only).
double tauMultiplier(uint32_t step, int level, int levels, double quality_floor);

struct GovernorConfig {
  double target_ms = 0;         // frame-time budget; <= 0 (or NaN) disables: the step stays 0
  int levels = 1;               // pyramid levels (>= 1)
  double quality_floor = 0.25;  // in (0, 1]; see tauMultiplier
  int min_interval_frames = 8;  // at most one change per this many frames in steady state
  int over_budget_frames = 2;   // this many consecutive frames over budget drop quality at once
  int history_frames = 8;       // smoothing window: the median of the last N frame times
  double raise_below = 0.8;     // raise one step only when the smoothed time < raise_below·target
  double over_budget = 1.05;    // a frame is over budget when its time > over_budget·target
  // The wall file's frames_in_flight (D >= 1): when a step changes, D − 1 frames were already
  // granted at the old step, so the first D − 1 frames fed after a change are not counted.
  int frames_in_flight = 2;
  // Learn what a step does from each change (see rule 3 below); false keeps the model's.
  bool learn_sensitivity = true;
};

// The governor's rules, on every counted frame (one measured at the current step: a finite time
// >= 0, not among the D − 1 frames in flight at the last change). `history` holds the counted
// frames since the last change, at most history_frames of them, `smoothed` is their median, and
// "since the last change" counts every frame fed (in flight or not, but not ignored ones).
//  1. Fast drop: after over_budget_frames consecutive counted frames over budget, the step rises
//     at once by levels·ceil(log(sqrt(r)) / log(kTauStepFactor)) (at least 1), r the mean of
//     those frames over target_ms: the whole rounds of steps that, with time ~ 1/tau^2, bring r
//     back to 1 (uncapped), times the model's sensitivity over the learnt one (rule 3), rounded
//     up, when steps were seen to do less than the model says. This
//     may come sooner than min_interval_frames after the last change; at maxQualityStep the run of
//     frames over budget just starts again.
//  2. Slow drop: otherwise, with history full, smoothed > target_ms and min_interval_frames since
//     the last change, the step rises by 1.
//  3. Raise: with history full, smoothed < raise_below·target_ms and min_interval_frames since the
//     last change, the step falls by floor(log(0.95·target/smoothed) / sensitivity), at least 1
//     and at most to 0: the steps that bring the frame to 0.95 of the budget. The sensitivity
//     (the log of the frame time's ratio per step) starts as the model's, time ~ 1/tau^2 with
//     each step one level's tau, 2·log(kTauStepFactor)/levels, and is learnt from each change:
//     a quarter of the old value plus three quarters of what the change did (the median before
//     it against the first full median after it), kept within 0.2 and 1 times the model's (a
//     change that met a load changing by itself must not make steps look stronger). Where a frame
//     is mostly cost that no tau moves (read-back, compositing, a shared machine), steps do little
//     and the raises grow accordingly. A small margin under the budget raises one step; a load that
//     fell by half several at once. The back-off may shorten it.
// Every change clears the history and the run of frames over budget, since those were measured
// at the old quality. The step never leaves [0, maxQualityStep(levels, quality_floor)].
//
// Back-off against oscillation, one per direction; periods are counted in frames fed.
//  - A drop (slow or fast) that directly follows a raise to step s means that raise overshot:
//    raises to s or finer (s or below) are then forbidden for a back-off period.
//  - A raise that directly follows a slow drop to step s means that drop was not needed (noise
//    pushed the median over budget): slow drops to s or coarser are then forbidden for a period.
//    A raise after a fast drop does not count, since a fast drop moves by whole rounds of steps
//    and is expected to over-correct. Fast drops are never forbidden, so a load over
//    over_budget·target_ms is always answered at once.
// The period is 64 frames and doubles, up to 1024, with every further reversal in the same
// direction; one 4096 frames or more after the last in its direction starts again at 64 (the load
// has had time to change). A reversal while the previous period is still in force keeps the steps
// forbidden so far as well, so a cycle between neighbouring steps cannot slip past by moving one
// step over. So a load whose ideal cost lies between two steps, or noise as wide as the band
// between raise_below and 1, makes the governor try the other step ever more rarely instead of
// cycling, and in steady state it settles.
class LodGovernor {
 public:
  // Config values below their minimum are taken as the minimum (levels and the frame counts: 1);
  // a quality_floor outside (0, 1] (or NaN) is taken as 1, so that no step changes anything.
  explicit LodGovernor(const GovernorConfig& config);

  // Feeds the measured time of the newest completed frame, in milliseconds, applies the rules
  // above and returns the step to send with the next grant. Non-finite or negative times are
  // ignored entirely (they count as no frame). Disabled (target_ms <= 0): always 0.
  uint32_t onFrame(double frame_ms);

  // The step last returned by onFrame (0 before any frame).
  uint32_t step() const { return step_; }

  // The number of step changes since construction or the last reset().
  uint64_t changes() const { return changes_; }

  // The median of the counted frames at the current step (disabled: of the last history_frames
  // frames); right after a change, until a frame at the new step is counted, the last median
  // before it. 0 before any frame.
  double smoothedMs() const { return smoothed_ms_; }

  // Back to step 0 with no history, no back-off and changes() == 0: a new run of frames.
  void reset();

 private:
  enum class Change { kNone, kRaise, kSlowDrop, kFastDrop };
  void changeTo(uint32_t new_step, Change change);

  GovernorConfig config_;
  uint32_t max_step_ = 0;
  uint32_t step_ = 0;
  uint64_t changes_ = 0;
  double smoothed_ms_ = 0;

  std::vector<double> history_;  // counted frames at the current step, oldest first
  std::vector<double> scratch_;  // for the median, kept to avoid an allocation per frame
  int frames_since_change_ = 0;  // frames fed since the last change (saturating)
  int skip_remaining_ = 0;       // frames in flight at the last change still to come
  int over_run_ = 0;             // consecutive counted frames over budget
  double over_run_sum_ms_ = 0;   // their total time

  uint64_t frame_index_ = 0;  // frames fed since construction or reset()

  // One direction's back-off: after the reversal of a change to `step`, changes of that
  // direction (raises when for_raises, slow drops otherwise) to `step` or beyond it are
  // forbidden until frame `until`.
  struct BackOff {
    bool for_raises = true;
    bool triggered = false;     // whether any reversal happened (the fields below are set)
    uint32_t step = 0;          // the step it guards
    uint64_t period = 0;        // the last period, in frames
    uint64_t last_trigger = 0;  // the frame of the last reversal
    uint64_t until = 0;         // the frame from which the guarded steps are allowed again

    bool forbids(uint32_t to, uint64_t frame) const;
    // The change to `at` was reversed at `frame`: a new period, twice the last one when the last
    // reversal is recent.
    void trigger(uint32_t at, uint64_t frame);
  };
  // What one step does to the frame time, as the log of the time ratio per step: the model's
  // 2·log(kTauStepFactor)/levels to begin with, then learnt from every change (the median
  // before it against the first full median after it), kept within 0.2 and 1 times the model's.
  double sensitivity_ = 0;
  double before_ms_ = 0;      // the median before the last change (0: nothing to learn from)
  uint32_t before_step_ = 0;  // the step before the last change
  Change last_change_ = Change::kNone;
  BackOff raise_backoff_{.for_raises = true};   // after raises that overshot
  BackOff drift_backoff_{.for_raises = false};  // after slow drops that a raise undid
};

}  // namespace metawall::wall

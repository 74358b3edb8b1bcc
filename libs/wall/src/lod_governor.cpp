#include "metawall/wall/lod_governor.h"

#include <algorithm>
#include <cassert>
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <limits>

namespace metawall::wall {

namespace {

constexpr uint64_t kInitialBackoffFrames = 64;
constexpr uint64_t kMaxBackoffFrames = 1024;
// A reversal this long after the last one in the same direction starts over at the initial
// period: the load has had time to change.
constexpr uint64_t kForgetBackoffFrames = 4 * kMaxBackoffFrames;

// Slack for counts of steps rounded up from logarithms: a floor or an overshoot that is an exact
// power of kTauStepFactor (0.25 = factor^-8, 2x the budget = factor^4) must give exactly that
// many steps, not one more because log() rounded up.
constexpr double kCeilSlack = 1e-9;

double ceilWithSlack(double x) {
  return std::ceil(x - kCeilSlack);
}

// The number of steps a level takes to reach its cap: the smallest n with
// kTauStepFactor^n >= 1/quality_floor.
uint64_t capSteps(double quality_floor) {
  if (!(quality_floor < 1)) return 0;
  const double n = ceilWithSlack(std::log(1 / quality_floor) / std::log(kTauStepFactor));
  return static_cast<uint64_t>(std::max(n, 0.0));
}

// Of the first `step` steps dealt round-robin (level levels−1 first, level 0 last), the number
// dealt to `level`: level k gets its m-th step at step m·levels − k.
uint64_t stepsOfLevel(uint32_t step, int level, int levels) {
  return (uint64_t{step} + static_cast<uint64_t>(level)) / static_cast<uint64_t>(levels);
}

double median(std::vector<double>& scratch, const std::vector<double>& values) {
  scratch.assign(values.begin(), values.end());
  const size_t mid = scratch.size() / 2;
  std::nth_element(scratch.begin(), scratch.begin() + static_cast<std::ptrdiff_t>(mid),
                   scratch.end());
  const double upper = scratch[mid];
  if (scratch.size() % 2 == 1) return upper;
  const double lower = *std::max_element(scratch.begin(), scratch.begin() + mid);
  return (lower + upper) / 2;
}

GovernorConfig sanitized(GovernorConfig c) {
  c.levels = std::max(c.levels, 1);
  if (!(c.quality_floor > 0 && c.quality_floor <= 1)) c.quality_floor = 1;
  c.min_interval_frames = std::max(c.min_interval_frames, 1);
  c.over_budget_frames = std::max(c.over_budget_frames, 1);
  c.history_frames = std::max(c.history_frames, 1);
  c.frames_in_flight = std::max(c.frames_in_flight, 1);
  return c;
}

}  // namespace

uint32_t maxQualityStep(int levels, double quality_floor) {
  assert(levels >= 1);
  assert(quality_floor > 0 && quality_floor <= 1);
  const uint64_t steps = static_cast<uint64_t>(std::max(levels, 1)) * capSteps(quality_floor);
  return static_cast<uint32_t>(std::min<uint64_t>(steps, std::numeric_limits<uint32_t>::max()));
}

double tauMultiplier(uint32_t step, int level, int levels, double quality_floor) {
  assert(levels >= 1);
  assert(level >= 0 && level < levels);
  assert(quality_floor > 0 && quality_floor <= 1);
  const uint64_t taken = stepsOfLevel(step, level, levels);
  if (taken >= capSteps(quality_floor)) return 1 / quality_floor;
  return std::pow(kTauStepFactor, static_cast<double>(taken));
}

// The bounds of the learnt sensitivity, as shares of the model's.
constexpr double kMinSensitivityShare = 0.2;
// Never more than the model: a change that met a load falling (or rising) by itself would make
// steps look stronger than they are, and then the raises too small to catch up.
constexpr double kMaxSensitivityShare = 1.0;
// The weight of the newest observation against what was learnt before.
constexpr double kLearnWeight = 0.75;

double modelSensitivity(int levels) {
  return 2.0 * std::log(kTauStepFactor) / static_cast<double>(std::max(levels, 1));
}

LodGovernor::LodGovernor(const GovernorConfig& config)
    : config_(sanitized(config)),
      max_step_(maxQualityStep(config_.levels, config_.quality_floor)),
      sensitivity_(modelSensitivity(config_.levels)) {
  history_.reserve(static_cast<size_t>(config_.history_frames));
}

void LodGovernor::reset() {
  const GovernorConfig config = config_;
  *this = LodGovernor(config);
}

uint32_t LodGovernor::onFrame(double frame_ms) {
  if (!std::isfinite(frame_ms) || frame_ms < 0) return step_;
  ++frame_index_;
  if (frames_since_change_ < std::numeric_limits<int>::max()) ++frames_since_change_;
  const bool enabled = config_.target_ms > 0;
  if (enabled && skip_remaining_ > 0) {
    --skip_remaining_;  // granted at the old step: says nothing about the current one
    return step_;
  }

  if (history_.size() == static_cast<size_t>(config_.history_frames)) {
    history_.erase(history_.begin());
  }
  history_.push_back(frame_ms);
  smoothed_ms_ = median(scratch_, history_);
  if (!enabled) return step_;
  if (config_.learn_sensitivity && before_ms_ > 0 &&
      history_.size() == static_cast<size_t>(config_.history_frames) && smoothed_ms_ > 0) {
    // The first full median at this step: what the last change did per step.
    const double observed = std::log(before_ms_ / smoothed_ms_) /
                            (static_cast<double>(step_) - static_cast<double>(before_step_));
    const double model = modelSensitivity(config_.levels);
    sensitivity_ = std::clamp((1 - kLearnWeight) * sensitivity_ + kLearnWeight * observed,
                              kMinSensitivityShare * model, kMaxSensitivityShare * model);
    before_ms_ = 0;
  }

  const double target = config_.target_ms;
  if (frame_ms > config_.over_budget * target) {
    ++over_run_;
    over_run_sum_ms_ += frame_ms;
  } else {
    over_run_ = 0;
    over_run_sum_ms_ = 0;
  }

  if (over_run_ >= config_.over_budget_frames) {
    // One round of `levels` steps scales every level's tau by kTauStepFactor, so the time by
    // 1/kTauStepFactor^2: sqrt(ratio) tells how many rounds take the overshoot back to budget.
    const double ratio = over_run_sum_ms_ / over_run_ / target;
    over_run_ = 0;
    over_run_sum_ms_ = 0;
    const double rounds = ceilWithSlack(std::log(std::sqrt(ratio)) / std::log(kTauStepFactor));
    // Scaled by what a step was seen to do against the model (1 until something was learnt).
    const double scale = modelSensitivity(config_.levels) / sensitivity_;  // >= 1
    const double steps = std::max(1.0, std::ceil(rounds * config_.levels * scale - 1e-9));
    const double room = static_cast<double>(max_step_ - step_);
    if (room > 0) changeTo(step_ + static_cast<uint32_t>(std::min(steps, room)), Change::kFastDrop);
    return step_;
  }

  const bool settled = history_.size() == static_cast<size_t>(config_.history_frames) &&
                       frames_since_change_ >= config_.min_interval_frames;
  if (!settled) return step_;
  if (smoothed_ms_ > target) {
    if (step_ < max_step_ && !drift_backoff_.forbids(step_ + 1, frame_index_)) {
      changeTo(step_ + 1, Change::kSlowDrop);
    }
  } else if (smoothed_ms_ < config_.raise_below * target && step_ > 0) {
    // As many steps as the room under the budget pays for, taking each step to cost the same
    // share of the frame (time ~ 1/tau^2, one level's tau per step): aiming at 0.95 of the
    // target and rounding down, so a load that fell by a lot gets its quality back within a
    // few frames and a small one still rises one step at a time. Never onto a step the
    // back-off forbids.
    const double ratio = std::max(smoothed_ms_, 1e-6) / target;
    const double fit = std::floor(std::log(0.95 / ratio) / sensitivity_);
    auto steps = static_cast<uint32_t>(std::clamp(fit, 1.0, static_cast<double>(step_)));
    while (steps > 0 && raise_backoff_.forbids(step_ - steps, frame_index_)) --steps;
    if (steps > 0) changeTo(step_ - steps, Change::kRaise);
  }
  return step_;
}

bool LodGovernor::BackOff::forbids(uint32_t to, uint64_t frame) const {
  if (!triggered || frame >= until) return false;
  return for_raises ? to <= step : to >= step;
}

void LodGovernor::BackOff::trigger(uint32_t at, uint64_t frame) {
  const bool repeated = triggered && frame - last_trigger < kForgetBackoffFrames;
  period = repeated ? std::min(2 * period, kMaxBackoffFrames) : kInitialBackoffFrames;
  if (triggered && frame < until) {
    // Still in force: keep forbidding the steps forbidden so far as well, so that a cycle
    // between neighbouring steps cannot slip past the back-off by moving one step over.
    step = for_raises ? std::max(step, at) : std::min(step, at);
  } else {
    step = at;
  }
  triggered = true;
  last_trigger = frame;
  until = frame + period;
}

void LodGovernor::changeTo(uint32_t new_step, Change change) {
  if (change == Change::kRaise) {
    // A fast drop that over-corrected is expected to be followed by raises; only an undone slow
    // drop says that the median over budget was noise.
    if (last_change_ == Change::kSlowDrop) drift_backoff_.trigger(step_, frame_index_);
  } else if (last_change_ == Change::kRaise) {
    raise_backoff_.trigger(step_, frame_index_);
  }
  last_change_ = change;
  // For learning what a step does: the median at the old step (a fast drop's run over budget
  // when the history holds nothing else).
  before_ms_ = smoothed_ms_;
  before_step_ = step_;
  step_ = new_step;
  ++changes_;
  frames_since_change_ = 0;
  skip_remaining_ = config_.frames_in_flight - 1;
  history_.clear();
  over_run_ = 0;
  over_run_sum_ms_ = 0;
}

}  // namespace metawall::wall

#include "metawall/wall/lod_governor.h"

#include <gtest/gtest.h>
#include <algorithm>
#include <cmath>
#include <cstdint>
#include <deque>
#include <limits>
#include <random>
#include <vector>

namespace metawall::wall {
namespace {

constexpr double kTargetMs = 16.0;
constexpr int kLevels = 3;
constexpr double kFloor = 0.25;

// ---------------------------------------------------------------------------------------------
// The schedule

TEST(TauSchedule, MaxQualityStepIsLevelsTimesTheStepsToTheCap) {
  EXPECT_EQ(maxQualityStep(3, 0.25), 24u);  // 0.25 = kTauStepFactor^-8 exactly
  EXPECT_EQ(maxQualityStep(1, 0.25), 8u);
  EXPECT_EQ(maxQualityStep(2, 0.5), 8u);  // 2 = kTauStepFactor^4
  EXPECT_EQ(maxQualityStep(1, 0.3), 7u);  // 1/0.3 = kTauStepFactor^6.95
  EXPECT_EQ(maxQualityStep(4, 1.0), 0u);
}

TEST(TauSchedule, IsOneAtStepZeroForEveryLevel) {
  for (int levels = 1; levels <= 6; ++levels) {
    for (int level = 0; level < levels; ++level) {
      EXPECT_EQ(tauMultiplier(0, level, levels, kFloor), 1.0) << levels << " " << level;
    }
  }
}

TEST(TauSchedule, StepOneScalesOnlyTheOutermostLevel) {
  for (int levels = 1; levels <= 6; ++levels) {
    for (int level = 0; level < levels; ++level) {
      const double expected = level == levels - 1 ? kTauStepFactor : 1.0;
      EXPECT_DOUBLE_EQ(tauMultiplier(1, level, levels, kFloor), expected) << levels << " " << level;
    }
  }
}

TEST(TauSchedule, DealsStepsRoundRobinOutsideInWithTheFoveaLast) {
  // Step s of every round of 4 goes to level 4 − s: 3, 2, 1, 0, then 3 again.
  const int levels = 4;
  const std::vector<std::vector<int>> shares = {
      {0, 0, 0, 0}, {0, 0, 0, 1}, {0, 0, 1, 1}, {0, 1, 1, 1}, {1, 1, 1, 1},
      {1, 1, 1, 2}, {1, 1, 2, 2}, {1, 2, 2, 2}, {2, 2, 2, 2}, {2, 2, 2, 3},
  };
  for (uint32_t step = 0; step < shares.size(); ++step) {
    for (int level = 0; level < levels; ++level) {
      EXPECT_DOUBLE_EQ(tauMultiplier(step, level, levels, kFloor),
                       std::pow(kTauStepFactor, shares[step][static_cast<size_t>(level)]))
          << "step " << step << " level " << level;
    }
  }
  // The fovea is scaled only by the last step of each round.
  for (uint32_t step = 1; step <= 12; ++step) {
    const bool fovea_changes =
        tauMultiplier(step, 0, levels, kFloor) != tauMultiplier(step - 1, 0, levels, kFloor);
    EXPECT_EQ(fovea_changes, step % levels == 0) << step;
  }
}

TEST(TauSchedule, NeverExceedsTheFloorCapAndIsMonotoneInStep) {
  for (double floor : {1.0, 0.5, 0.3, 0.25, 0.1, 0.01}) {
    for (int levels = 1; levels <= 6; ++levels) {
      for (int level = 0; level < levels; ++level) {
        double previous = 1.0;
        for (uint32_t step = 0; step <= 300; ++step) {
          const double m = tauMultiplier(step, level, levels, floor);
          EXPECT_LE(m, 1 / floor) << floor << " " << levels << " " << level << " " << step;
          EXPECT_GE(m, previous) << floor << " " << levels << " " << level << " " << step;
          previous = m;
        }
      }
    }
  }
}

TEST(TauSchedule, MaxQualityStepPutsEveryLevelAtItsCap) {
  for (double floor : {1.0, 0.5, 0.3, 0.25, 0.1}) {
    for (int levels = 1; levels <= 6; ++levels) {
      const uint32_t max_step = maxQualityStep(levels, floor);
      for (int level = 0; level < levels; ++level) {
        for (uint32_t step : {max_step, max_step + 1, max_step + 7, max_step + 1000}) {
          EXPECT_EQ(tauMultiplier(step, level, levels, floor), 1 / floor)
              << floor << " " << levels << " " << level << " " << step;
        }
      }
      // The smallest such step: one step earlier the fovea is still below its cap.
      if (max_step > 0) {
        EXPECT_LT(tauMultiplier(max_step - 1, 0, levels, floor), 1 / floor);
      }
    }
  }
}

// ---------------------------------------------------------------------------------------------
// The governor against a simulated renderer

// Frame time = base_ms · cost(step) · noise, cost(step) = Σ w_k / tauMultiplier(step, k)^2: the
// triangles of level k's cut scale as 1/tau^2 and w_k is its share at full quality.
struct Plant {
  std::vector<double> weights = {0.6, 0.25, 0.15};
  double floor = kFloor;

  int levels() const { return static_cast<int>(weights.size()); }
  double cost(uint32_t step) const {
    double c = 0;
    for (int k = 0; k < levels(); ++k) {
      const double m = tauMultiplier(step, k, levels(), floor);
      c += weights[static_cast<size_t>(k)] / (m * m);
    }
    return c;
  }
};

GovernorConfig configFor(const Plant& plant) {
  GovernorConfig config;
  config.target_ms = kTargetMs;
  config.levels = plant.levels();
  config.quality_floor = plant.floor;
  return config;
}

struct Frame {
  uint32_t rendered_step = 0;  // the step the frame was granted with
  double ms = 0;
  double noiseless_ms = 0;  // the time without the noise: the load at that step
  uint32_t next_step = 0;   // what the governor returned for it
};

// Renders with the pipeline of the wall: frames_in_flight grants are outstanding, so a step the
// governor returns applies to the frame granted next, frames_in_flight frames later.
class Simulation {
 public:
  Simulation(const Plant& plant, const GovernorConfig& config, double noise, uint32_t seed)
      : governor_(config),
        rng_(seed),
        noise_(1 - noise, 1 + noise),
        granted_(static_cast<size_t>(config.frames_in_flight), 0u) {
    // The cost of every step the governor may send, computed once to keep long runs fast.
    for (uint32_t step = 0; step <= maxQualityStep(plant.levels(), plant.floor); ++step) {
      costs_.push_back(plant.cost(step));
    }
  }

  Frame run(double base_ms) {
    Frame f;
    f.rendered_step = granted_.front();
    granted_.pop_front();
    f.noiseless_ms = base_ms * costs_.at(f.rendered_step);
    f.ms = f.noiseless_ms * noise_(rng_);
    f.next_step = governor_.onFrame(f.ms);
    granted_.push_back(f.next_step);
    frames_.push_back(f);
    return f;
  }

  // The base load whose time at `step` is `fraction` of the target.
  double baseFor(uint32_t step, double fraction) const {
    return fraction * kTargetMs / costs_.at(step);
  }

  const std::vector<Frame>& frames() const { return frames_; }
  const LodGovernor& governor() const { return governor_; }

 private:
  std::vector<double> costs_;
  LodGovernor governor_;
  std::mt19937 rng_;
  std::uniform_real_distribution<double> noise_;
  std::deque<uint32_t> granted_;
  std::vector<Frame> frames_;
};

struct Change {
  size_t frame = 0;  // index of the frame whose feed changed the step
  int delta = 0;     // new step − old step
};

std::vector<Change> changesOf(const std::vector<Frame>& frames, size_t from = 0) {
  std::vector<Change> changes;
  uint32_t previous = from == 0 ? 0 : frames[from - 1].next_step;
  for (size_t i = from; i < frames.size(); ++i) {
    if (frames[i].next_step != previous) {
      changes.push_back({i, static_cast<int>(frames[i].next_step) - static_cast<int>(previous)});
    }
    previous = frames[i].next_step;
  }
  return changes;
}

size_t smallestGap(const std::vector<Change>& changes) {
  size_t gap = std::numeric_limits<size_t>::max();
  for (size_t i = 1; i < changes.size(); ++i) {
    gap = std::min(gap, changes[i].frame - changes[i - 1].frame);
  }
  return gap;
}

int reversals(const std::vector<Change>& changes) {
  int n = 0;
  for (size_t i = 1; i < changes.size(); ++i) {
    if ((changes[i].delta > 0) != (changes[i - 1].delta > 0)) ++n;
  }
  return n;
}

double percentile(std::vector<double> values, double p) {
  std::sort(values.begin(), values.end());
  const size_t i = static_cast<size_t>(p * static_cast<double>(values.size() - 1));
  return values[i];
}

TEST(LodGovernor, StaysAtStepZeroWhenDisabled) {
  for (double target : {0.0, -5.0, std::numeric_limits<double>::quiet_NaN()}) {
    GovernorConfig config = configFor(Plant{});
    config.target_ms = target;
    LodGovernor governor(config);
    for (int i = 0; i < 200; ++i) EXPECT_EQ(governor.onFrame(1000.0), 0u);
    EXPECT_EQ(governor.step(), 0u);
    EXPECT_EQ(governor.changes(), 0u);
    EXPECT_EQ(governor.smoothedMs(), 1000.0);
  }
}

TEST(LodGovernor, NeverChangesUnderALoadWithinBudget) {
  const Plant plant;
  for (double fraction : {0.3, 0.79, 0.95}) {
    Simulation sim(plant, configFor(plant), 0.05, 1);
    for (int i = 0; i < 1000; ++i) EXPECT_EQ(sim.run(sim.baseFor(0, fraction)).next_step, 0u);
    EXPECT_EQ(sim.governor().changes(), 0u);
  }
}

TEST(LodGovernor, DropsAtOnceAfterTwoFramesOverBudget) {
  LodGovernor governor(configFor(Plant{}));
  EXPECT_EQ(governor.onFrame(2 * kTargetMs), 0u);
  EXPECT_EQ(governor.onFrame(0.5 * kTargetMs), 0u);  // breaks the run
  EXPECT_EQ(governor.onFrame(2 * kTargetMs), 0u);
  // Twice the budget: time ~ 1/tau^2 wants tau x sqrt(2), two rounds of kTauStepFactor.
  EXPECT_EQ(governor.onFrame(2 * kTargetMs), 2u * kLevels);
  EXPECT_EQ(governor.changes(), 1u);
}

TEST(LodGovernor, SizesTheFastDropByTheOvershoot) {
  struct Case {
    double ratio;
    uint32_t steps;
  };
  // One round of 3 steps allows 1.41x, two 2x, three 2.83x; the cap is 24 steps.
  for (const Case c : {Case{1.06, 3}, Case{1.4, 3}, Case{1.5, 6}, Case{2.5, 9}, Case{1e6, 24}}) {
    LodGovernor governor(configFor(Plant{}));
    governor.onFrame(c.ratio * kTargetMs);
    EXPECT_EQ(governor.onFrame(c.ratio * kTargetMs), c.steps) << c.ratio;
  }
  // The mean of the run decides: 1.2 and 1.8 average to 1.5.
  LodGovernor governor(configFor(Plant{}));
  governor.onFrame(1.2 * kTargetMs);
  EXPECT_EQ(governor.onFrame(1.8 * kTargetMs), 6u);
}

TEST(LodGovernor, IgnoresTheFramesInFlightAtAChange) {
  GovernorConfig config = configFor(Plant{});
  config.frames_in_flight = 3;
  LodGovernor governor(config);
  governor.onFrame(1.5 * kTargetMs);
  ASSERT_EQ(governor.onFrame(1.5 * kTargetMs), 6u);
  // Two frames were granted at step 0: their times say nothing about step 6.
  EXPECT_EQ(governor.onFrame(2.5 * kTargetMs), 6u);
  EXPECT_EQ(governor.onFrame(2.5 * kTargetMs), 6u);
  EXPECT_EQ(governor.onFrame(2.5 * kTargetMs), 6u);  // the first frame at step 6
  EXPECT_EQ(governor.onFrame(2.5 * kTargetMs), 15u);
}

TEST(LodGovernor, DriftsDownOneStepWhenTheMedianIsJustAboveBudget) {
  LodGovernor governor(configFor(Plant{}));
  // 1.02x never counts as over budget (1.05x), so only the slow rule applies: after a full
  // history and the minimum interval.
  for (int i = 0; i < 7; ++i) EXPECT_EQ(governor.onFrame(1.02 * kTargetMs), 0u) << i;
  EXPECT_EQ(governor.onFrame(1.02 * kTargetMs), 1u);
  EXPECT_DOUBLE_EQ(governor.smoothedMs(), 1.02 * kTargetMs);
  // One frame in flight, then a new full history at step 1 before the next drift.
  for (int i = 0; i < 8; ++i) EXPECT_EQ(governor.onFrame(1.02 * kTargetMs), 1u) << i;
  EXPECT_EQ(governor.onFrame(1.02 * kTargetMs), 2u);
  EXPECT_EQ(governor.changes(), 2u);
}

TEST(LodGovernor, IgnoresNaNInfiniteAndNegativeTimes) {
  const double bad[] = {std::numeric_limits<double>::quiet_NaN(),
                        std::numeric_limits<double>::infinity(),
                        -std::numeric_limits<double>::infinity(), -1.0, -1e-9};
  LodGovernor governor(configFor(Plant{}));
  EXPECT_EQ(governor.onFrame(2 * kTargetMs), 0u);
  for (double b : bad) EXPECT_EQ(governor.onFrame(b), 0u);  // do not break the run
  EXPECT_EQ(governor.onFrame(2 * kTargetMs), 6u);
  for (double b : bad) EXPECT_EQ(governor.onFrame(b), 6u);
  EXPECT_EQ(governor.changes(), 1u);
  EXPECT_DOUBLE_EQ(governor.smoothedMs(), 2 * kTargetMs);

  // Before any frame: nothing is smoothed, and bad times do not make a history.
  LodGovernor fresh(configFor(Plant{}));
  for (int i = 0; i < 100; ++i) {
    for (double b : bad) EXPECT_EQ(fresh.onFrame(b), 0u);
  }
  EXPECT_EQ(fresh.smoothedMs(), 0.0);
  EXPECT_EQ(fresh.changes(), 0u);
}

TEST(LodGovernor, NeverGoesBeyondMaxQualityStep) {
  LodGovernor governor(configFor(Plant{}));
  for (int i = 0; i < 500; ++i) EXPECT_LE(governor.onFrame(100 * kTargetMs), 24u);
  EXPECT_EQ(governor.step(), 24u);
  EXPECT_EQ(governor.changes(), 1u);
}

TEST(LodGovernor, ResetReturnsToStepZeroWithNoHistory) {
  LodGovernor governor(configFor(Plant{}));
  governor.onFrame(2 * kTargetMs);
  ASSERT_EQ(governor.onFrame(2 * kTargetMs), 6u);
  governor.reset();
  EXPECT_EQ(governor.step(), 0u);
  EXPECT_EQ(governor.changes(), 0u);
  EXPECT_EQ(governor.smoothedMs(), 0.0);
  // No frame is skipped as in flight, and the old run over budget is gone.
  EXPECT_EQ(governor.onFrame(2 * kTargetMs), 0u);
  EXPECT_EQ(governor.onFrame(2 * kTargetMs), 6u);
}

// Feeds `count` frames of `ms` and expects every one to return `step`.
void feedExpecting(LodGovernor& governor, int count, double ms, uint32_t step) {
  for (int i = 0; i < count; ++i) ASSERT_EQ(governor.onFrame(ms), step) << "frame " << i;
}

TEST(LodGovernor, WaitsOutABackOffBeforeRetryingARaiseThatOvershot) {
  // The hand-fed times below do not follow the steps, so the governor would learn that steps
  // cost nothing; with the model's sensitivity every raise here is one step.
  GovernorConfig config = configFor(Plant{});
  config.learn_sensitivity = false;
  LodGovernor governor(config);
  // Frame numbers (1, 2, ...) in the comments; one frame is in flight after every change.
  feedExpecting(governor, 1, 1.5 * kTargetMs, 0);
  feedExpecting(governor, 1, 1.5 * kTargetMs, 6);    // 2: fast drop by two rounds
  feedExpecting(governor, 8, 0.78 * kTargetMs, 6);   // 3..10
  feedExpecting(governor, 1, 0.78 * kTargetMs, 5);   // 11: raise
  feedExpecting(governor, 2, 1.1 * kTargetMs, 5);    // 12, 13
  feedExpecting(governor, 1, 1.1 * kTargetMs, 8);    // 14: the raise to 5 overshot: raises to 5
                                                     // or finer wait until frame 14 + 64
  feedExpecting(governor, 8, 0.78 * kTargetMs, 8);   // 15..22
  feedExpecting(governor, 1, 0.78 * kTargetMs, 7);   // 23
  feedExpecting(governor, 8, 0.78 * kTargetMs, 7);   // 24..31
  feedExpecting(governor, 1, 0.78 * kTargetMs, 6);   // 32
  feedExpecting(governor, 45, 0.78 * kTargetMs, 6);  // 33..77: step 5 is forbidden
  feedExpecting(governor, 1, 0.78 * kTargetMs, 5);   // 78
  // It overshoots again: now the period is 128 frames.
  feedExpecting(governor, 2, 1.1 * kTargetMs, 5);     // 79, 80
  feedExpecting(governor, 1, 1.1 * kTargetMs, 8);     // 81: until 81 + 128
  feedExpecting(governor, 8, 0.78 * kTargetMs, 8);    // 82..89
  feedExpecting(governor, 1, 0.78 * kTargetMs, 7);    // 90
  feedExpecting(governor, 8, 0.78 * kTargetMs, 7);    // 91..98
  feedExpecting(governor, 1, 0.78 * kTargetMs, 6);    // 99
  feedExpecting(governor, 109, 0.78 * kTargetMs, 6);  // 100..208
  feedExpecting(governor, 1, 0.78 * kTargetMs, 5);    // 209
}

TEST(LodGovernor, WaitsOutABackOffBeforeRepeatingASlowDropThatARaiseUndid) {
  for (const bool fast : {false, true}) {
    GovernorConfig config = configFor(Plant{});
    config.learn_sensitivity = false;  // hand-fed times that do not follow the steps
    LodGovernor governor(config);
    feedExpecting(governor, 7, 1.02 * kTargetMs, 0);  // 1..7
    feedExpecting(governor, 1, 1.02 * kTargetMs, 1);  // 8: slow drop
    feedExpecting(governor, 8, 0.78 * kTargetMs, 1);  // 9..16
    feedExpecting(governor, 1, 0.78 * kTargetMs, 0);  // 17: raise, undoing the slow drop
    if (fast) {
      // Fast drops are never held back.
      feedExpecting(governor, 2, 1.2 * kTargetMs, 0);  // 18, 19
      feedExpecting(governor, 1, 1.2 * kTargetMs, 3);  // 20
    } else {
      // Just over budget: slow drops to step 1 or coarser wait until frame 17 + 64.
      feedExpecting(governor, 63, 1.02 * kTargetMs, 0);  // 18..80
      feedExpecting(governor, 1, 1.02 * kTargetMs, 1);   // 81
    }
  }
}

TEST(LodGovernor, ReturnsToBudgetWithinSixteenFramesOfALoadStep) {
  const Plant plant;
  for (double noise : {0.05, 0.15}) {
    Simulation sim(plant, configFor(plant), noise, 7);
    const size_t kLoadStep = 100;
    for (size_t i = 0; i < kLoadStep; ++i) sim.run(sim.baseFor(0, 0.7));
    ASSERT_EQ(sim.governor().changes(), 0u);
    for (size_t i = 0; i < 900; ++i) sim.run(2 * kTargetMs);  // twice the budget at step 0

    const std::vector<Frame>& frames = sim.frames();
    const std::vector<Change> changes = changesOf(frames, kLoadStep);
    ASSERT_FALSE(changes.empty());
    EXPECT_LE(changes.front().frame, kLoadStep + 3) << noise;  // two frames over budget
    EXPECT_GE(changes.front().delta, kLevels) << noise;
    EXPECT_LE(frames[kLoadStep + 16].noiseless_ms, 1.1 * kTargetMs) << noise;
    std::vector<double> after;
    for (size_t i = kLoadStep + 16; i < frames.size(); ++i) after.push_back(frames[i].ms);
    EXPECT_LE(percentile(after, 0.95), 1.1 * kTargetMs) << noise;
    if (noise <= 0.05) {
      EXPECT_GE(smallestGap(changes), 8u);
    } else {
      // With 15% noise the load sits near the edge (0.96x at step 7): two frames over budget soon
      // after a change can be real, and each try of the finer step costs a raise, a fast drop and
      // two raises back, but the back-off spaces the tries 64, 128, 256... frames apart.
      EXPECT_LE(changes.size(), 20u) << noise;
    }
  }
}

TEST(LodGovernor, TracksARampWithinTenPercentAtThe95thPercentile) {
  const Plant plant;
  struct Case {
    double noise;
    double p95;  // bound on the 95th percentile, over the target
  };
  // Uniform noise of +-15% alone puts the 95th percentile at 1.135x the mean, so there the bound
  // is 1.15x.
  for (const Case c : {Case{0.05, 1.1}, Case{0.15, 1.15}}) {
    for (uint32_t seed = 1; seed <= 8; ++seed) {
      Simulation sim(plant, configFor(plant), c.noise, seed);
      // From half the budget to 3.5x at full quality over 300 frames.
      const int kFrames = 300;
      for (int i = 0; i < kFrames; ++i) {
        sim.run(kTargetMs * (0.5 + 3.0 * i / (kFrames - 1)));
      }
      std::vector<double> times;
      for (size_t i = 16; i < sim.frames().size(); ++i) times.push_back(sim.frames()[i].ms);
      EXPECT_LE(percentile(times, 0.95), c.p95 * kTargetMs) << c.noise << " " << seed;
      EXPECT_GE(percentile(times, 0.5), 0.7 * kTargetMs) << c.noise << " " << seed;
      EXPECT_GT(sim.governor().step(), 9u);
    }
  }
}

// A constant load whose best step sits in the middle of the range: 0.9x the budget at step 10,
// 0.94x at step 9, 0.83x at step 11.
TEST(LodGovernor, SettlesUnderFivePercentNoise) {
  const Plant plant;
  for (uint32_t seed = 1; seed <= 8; ++seed) {
    Simulation sim(plant, configFor(plant), 0.05, seed);
    const double base = sim.baseFor(10, 0.9);
    for (int i = 0; i < 1064; ++i) sim.run(base);
    const std::vector<Change> changes = changesOf(sim.frames(), 64);
    EXPECT_LE(changes.size(), 2u) << seed;
    EXPECT_GE(smallestGap(changes), 8u) << seed;
    EXPECT_LE(reversals(changes), 1) << seed;
    EXPECT_GE(sim.governor().step(), 9u) << seed;
    EXPECT_LE(sim.governor().step(), 11u) << seed;
  }
}

// With 15% noise the median of 8 frames crosses both ends of the band between raise_below and
// the budget now and then, so a change is sometimes made and undone; the back-offs must keep that
// rare, with no sustained cycle.
TEST(LodGovernor, SettlesUnderFifteenPercentNoiseWithoutCycling) {
  const Plant plant;
  for (uint32_t seed = 1; seed <= 6; ++seed) {
    Simulation sim(plant, configFor(plant), 0.15, seed);
    const double base = sim.baseFor(10, 0.9);
    for (int i = 0; i < 3064; ++i) sim.run(base);
    const std::vector<Change> changes = changesOf(sim.frames(), 64);
    std::vector<Change> first;  // the first 1000 frames after settling
    for (const Change& c : changes) {
      if (c.frame < 1064) first.push_back(c);
    }
    // A try of step 9 (0.94x) that a fast drop of a whole round undoes costs 4 changes.
    EXPECT_LE(first.size(), 12u) << seed;
    EXPECT_LE(reversals(first), 6) << seed;
    EXPECT_LE(changes.size(), 24u) << seed;  // one per 125 frames at most over 3000
    for (size_t i = 1; i < changes.size(); ++i) {
      // Only a fast drop (a round of kLevels steps or more) may come sooner than 8 frames after
      // the last change.
      if (changes[i].delta < kLevels) {
        EXPECT_GE(changes[i].frame - changes[i - 1].frame, 8u) << seed << " " << changes[i].frame;
      }
    }
    std::vector<double> times;
    for (size_t i = 64; i < sim.frames().size(); ++i) times.push_back(sim.frames()[i].ms);
    EXPECT_LE(percentile(times, 0.95), 1.1 * kTargetMs) << seed;
    EXPECT_GE(percentile(times, 0.5), 0.75 * kTargetMs) << seed;  // not too coarse either
  }
}

// The worst case for hysteresis: the fovea dominates, so below budget at step 6 the raise to step 5
// (the fovea's tau back to finer) always overshoots it. The back-off must make such tries rarer.
TEST(LodGovernor, BacksOffExponentiallyWhenARaiseKeepsOvershooting) {
  Plant plant;
  plant.weights = {0.9, 0.06, 0.04};
  Simulation sim(plant, configFor(plant), 0.05, 11);
  const double base = sim.baseFor(6, 0.78);
  ASSERT_GT(base * plant.cost(5), 1.05 * kTargetMs);  // step 5 is over budget
  const int kFrames = 4000;
  for (int i = 0; i < kFrames; ++i) sim.run(base);

  std::vector<size_t> tries;  // frames whose feed raised to step 5
  for (const Change& c : changesOf(sim.frames())) {
    if (c.delta < 0 && sim.frames()[c.frame].next_step == 5) tries.push_back(c.frame);
  }
  ASSERT_GE(tries.size(), 3u);
  EXPECT_LE(tries.size(), 8u);  // 64 + 128 + 256 + 512 + 1024 + 1024 ... frames apart
  for (size_t i = 2; i < tries.size(); ++i) {
    const size_t gap = tries[i] - tries[i - 1];
    const size_t previous_gap = tries[i - 1] - tries[i - 2];
    if (previous_gap < 1024) {
      EXPECT_GT(gap, previous_gap * 3 / 2) << i;
    }
  }
  size_t over = 0;
  for (const Frame& f : sim.frames()) over += f.ms > 1.05 * kTargetMs ? 1 : 0;
  EXPECT_LT(over, static_cast<size_t>(kFrames / 50));
}

TEST(LodGovernor, RaisesQualityBackToStepZeroWithinSixteenFramesOfALoadDrop) {
  const Plant plant;
  for (double noise : {0.05, 0.15}) {
    Simulation sim(plant, configFor(plant), noise, 5);
    for (int i = 0; i < 200; ++i) sim.run(sim.baseFor(12, 0.9));
    const uint32_t heavy_step = sim.governor().step();
    ASSERT_GE(heavy_step, 9u) << noise;
    const size_t light_from = sim.frames().size();
    for (int i = 0; i < 600; ++i) sim.run(sim.baseFor(0, 0.5));
    EXPECT_EQ(sim.governor().step(), 0u) << noise;
    const std::vector<Change> changes = changesOf(sim.frames(), light_from);
    // Only raises, the first a large one, the whole way back in 16 frames, none closer than 8.
    ASSERT_FALSE(changes.empty());
    for (const Change& c : changes) EXPECT_LT(c.delta, 0) << c.frame;
    EXPECT_LT(changes.front().delta, -1) << noise;
    EXPECT_LE(changes.back().frame - light_from, 16u) << noise;
    EXPECT_GE(smallestGap(changes), 8u) << noise;
  }
}

// A frame that is mostly cost no tau moves (read-back, compositing, a shared machine): the
// model's sensitivity makes small raises, the learnt one gets quality back in time.
TEST(LodGovernor, LearnsThatStepsMoveLittleAndRaisesFurther) {
  for (const bool learn : {false, true}) {
    GovernorConfig config = configFor(Plant{});
    config.learn_sensitivity = learn;
    LodGovernor governor(config);
    const Plant plant;
    auto time = [&](uint32_t step, double load) {
      return load * kTargetMs * (0.7 + 0.3 * plant.cost(step));
    };
    // Heavy: the governor goes to its floor; then a load at full quality well under budget.
    uint32_t step = 0, granted = 0;
    for (int i = 0; i < 64; ++i) {
      const uint32_t next = governor.onFrame(time(granted, 2.0));
      granted = step;
      step = next;
    }
    ASSERT_GT(governor.step(), 12u);
    int back = -1;
    for (int i = 0; i < 64 && back < 0; ++i) {
      const uint32_t next = governor.onFrame(time(granted, 0.6));
      granted = step;
      step = next;
      if (step == 0) back = i;
    }
    if (learn) {
      EXPECT_GE(back, 0);
      EXPECT_LE(back, 16) << "frames to full quality";
    } else {
      EXPECT_TRUE(back < 0 || back > 16) << back;
    }
  }
}

TEST(LodGovernor, RaisesOneStepWhenTheMarginIsSmall) {
  GovernorConfig config = configFor(Plant{});
  config.learn_sensitivity = false;  // hand-fed times: the model's arithmetic below
  LodGovernor governor(config);
  feedExpecting(governor, 1, 1.5 * kTargetMs, 0);
  feedExpecting(governor, 1, 1.5 * kTargetMs, 6);  // fast drop by two rounds
  feedExpecting(governor, 8, 0.78 * kTargetMs, 6);
  feedExpecting(governor, 1, 0.78 * kTargetMs, 5);  // just under raise_below: one step
  feedExpecting(governor, 8, 0.4 * kTargetMs, 5);
  // 0.4 of the budget pays for floor(3 * log(0.95 / 0.4) / (2 * log 2^(1/4))) = 7 steps, of
  // which 5 are left.
  feedExpecting(governor, 1, 0.4 * kTargetMs, 0);
}

}  // namespace
}  // namespace metawall::wall

#include "metawall/wall/gaze_motion.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <vector>

#include "metawall/wall/gaze_trace.h"
#include "test_walls.h"

namespace metawall::wall {
namespace {

using testing::paperWall;

TEST(GazeMotion, AnglesFollowTheEyesDirections) {
  const WallGeometry g = paperWall();
  const double x10 = 0.5 + g.viewer_distance_m * std::tan(10 * M_PI / 180) / g.width_m;
  EXPECT_NEAR(gazeAngleDeg(g, {0.5, 0.5}, {x10, 0.5}), 10, 1e-9);
  EXPECT_NEAR(gazeAngleDeg(g, {0.2, 0.3}, {0.2, 0.3}), 0, 1e-9);
  // Away from the centre the same distance on the wall is a smaller angle.
  EXPECT_LT(gazeAngleDeg(g, {0.9, 0.5}, {1.0, 0.5}), gazeAngleDeg(g, {0.45, 0.5}, {0.55, 0.5}));
  // gazeAlong walks that angle on the wall, toward the point it is given.
  for (double deg : {0.5, 5.0, 20.0, 40.0}) {
    const GazePoint p = gazeAlong(g, {0.2, 0.8}, {0.9, 0.1}, deg);
    EXPECT_NEAR(gazeAngleDeg(g, {0.2, 0.8}, p), deg, 1e-9) << deg;
    EXPECT_LT(p.y, 0.8);
    EXPECT_GT(p.x, 0.2);
  }
  const GazePoint same = gazeAlong(g, {0.3, 0.3}, {0.3, 0.3}, 10);
  EXPECT_EQ(same.x, 0.3);
}

TEST(GazeMotion, TheMainSequenceInvertsAndSaturates) {
  const MainSequence m;
  for (double a : {0.5, 2.0, 10.0, 30.0}) EXPECT_NEAR(m.amplitude(m.peakVelocity(a)), a, 1e-9);
  EXPECT_NEAR(m.amplitude(m.peakVelocity(40)), -m.c_deg * std::log(0.1), 1e-9);  // too flat there
  EXPECT_LT(m.peakVelocity(40), m.vmax_deg_s);
  EXPECT_GT(m.peakVelocity(40), 400);
  EXPECT_TRUE(std::isfinite(m.amplitude(10 * m.vmax_deg_s)));
}

// Every sample of `trace` through a GazeMotion; the onsets of the saccades it reports.
struct Replay {
  std::vector<double> onsets;
  std::vector<double> reported_at;  // the sample at which each was first reported
};

Replay replay(const WallGeometry& g, const EyeTrace& trace) {
  GazeMotion motion(g);
  Replay r;
  EyeMovement before = EyeMovement::kUnknown;
  for (const EyeTraceSample& s : trace.samples) {
    motion.add(s.t_s, s.gaze);
    if (motion.movement() == EyeMovement::kSaccade && before != EyeMovement::kSaccade) {
      r.onsets.push_back(motion.saccade()->onset_t_s);
      r.reported_at.push_back(s.t_s);
    }
    before = motion.movement();
  }
  return r;
}

// On generated traces at an eye tracker's rates: every saccade is found, its onset within two
// samples of the true one, and nothing else is called a saccade (fixations with their drift and
// microsaccades, smooth pursuit, the returns from blinks).
TEST(GazeMotion, FindsEverySaccadeOnsetWithinTwoSamplesAndNoneDuringFixations) {
  const WallGeometry g = paperWall();
  for (double rate : {120.0, 250.0}) {
    EyeTraceOptions o;
    o.rate_hz = rate;
    o.seconds = 120;
    o.seed = 7;
    const EyeTrace trace = generateEyeTrace(g, o);
    ASSERT_GT(trace.saccades.size(), 100u);
    ASSERT_FALSE(trace.pursuits.empty());
    ASSERT_FALSE(trace.blinks.empty());
    const Replay r = replay(g, trace);
    const double sample = 1 / rate;
    size_t found = 0;
    for (const EyeTraceSaccade& s : trace.saccades) {
      const bool seen = std::any_of(r.onsets.begin(), r.onsets.end(), [&](double t) {
        return std::abs(t - s.onset_t_s) <= 2 * sample;
      });
      if (seen) ++found;
      // A saccade cut by the end of the trace may not have been reported yet.
      else if (s.end_t_s < o.seconds)
        ADD_FAILURE() << rate << " Hz: missed " << s.amplitude_deg << "° at " << s.onset_t_s;
    }
    EXPECT_GE(found, trace.saccades.size() - 1);
    // The figure (README, Performance): how many were found, and how many reports in all.
    std::printf("%.0f Hz: %zu of %zu saccades found, %zu reported\n", rate, found,
                trace.saccades.size(), r.onsets.size());
    for (double t : r.onsets) {
      const bool real = std::any_of(
          trace.saccades.begin(), trace.saccades.end(),
          [&](const auto& s) { return t >= s.onset_t_s - 2 * sample && t <= s.end_t_s; });
      EXPECT_TRUE(real) << rate << " Hz: a saccade reported at " << t << " s where there was none";
    }
    // Found early in flight: the first report comes before the saccade is half over.
    for (size_t i = 0; i < r.onsets.size(); ++i) {
      const auto s = std::find_if(trace.saccades.begin(), trace.saccades.end(), [&](const auto& x) {
        return std::abs(r.onsets[i] - x.onset_t_s) <= 2 * sample;
      });
      if (s == trace.saccades.end()) continue;
      EXPECT_LE(r.reported_at[i], s->onset_t_s + 0.5 * (s->end_t_s - s->onset_t_s) + 2 * sample);
    }
  }
}

// Predicting the frame's swap 50 ms ahead of the newest sample during a saccade: the landing
// point it predicts lies nearer the true landing than the newest sample does, on average over
// every sample in flight (early in a saccade it knows little more than that it goes further),
// and once the peak has passed, within a tenth of the amplitude for most saccades.
TEST(GazeMotion, PredictionBeatsTheLastSampleOnSaccadeLandings) {
  const WallGeometry g = paperWall();
  EyeTraceOptions o;
  o.seconds = 120;
  o.seed = 11;
  const EyeTrace trace = generateEyeTrace(g, o);
  GazeMotion motion(g);
  double predicted_sum = 0, last_sum = 0;
  std::vector<double> relative;  // predicted error / amplitude, once the peak has passed
  size_t n = 0;
  for (const EyeTraceSample& s : trace.samples) {
    motion.add(s.t_s, s.gaze);
    if (motion.movement() != EyeMovement::kSaccade) continue;
    const auto truth =
        std::find_if(trace.saccades.begin(), trace.saccades.end(),
                     [&](const auto& x) { return s.t_s >= x.onset_t_s && s.t_s <= x.end_t_s; });
    if (truth == trace.saccades.end()) continue;
    const double predicted = gazeAngleDeg(g, motion.predict(s.t_s + 0.05), truth->landing);
    const double last = gazeAngleDeg(g, s.gaze, truth->landing);
    predicted_sum += predicted;
    last_sum += last;
    ++n;
    if (motion.saccade()->peak_passed) relative.push_back(predicted / truth->amplitude_deg);
  }
  ASSERT_GT(n, 500u);
  EXPECT_LT(predicted_sum, 0.75 * last_sum)
      << "predicted " << predicted_sum / n << "°, last " << last_sum / n << "° on average";
  std::sort(relative.begin(), relative.end());
  ASSERT_FALSE(relative.empty());
  EXPECT_LT(relative[relative.size() / 2], 0.1);  // the median: within 10% of the amplitude
  // The figure (README, Performance), against the newest sample in the same run.
  std::printf(
      "in flight: predicted %.2f°, newest sample %.2f° from the landing (%.2fx); after "
      "the peak: median %.1f%% of the amplitude\n",
      predicted_sum / static_cast<double>(n), last_sum / static_cast<double>(n),
      predicted_sum / last_sum, 100 * relative[relative.size() / 2]);
}

TEST(GazeMotion, PursuitIsExtrapolatedAndAFixationHoldsStill) {
  const WallGeometry g = paperWall();
  GazeMotion motion(g);
  // A tenth of the wall's width a second to the right: about 7°/s from here.
  for (int k = 0; k < 50; ++k) motion.add(k / 250.0, {0.3 + 0.1 * k / 250.0, 0.5});
  EXPECT_EQ(motion.movement(), EyeMovement::kPursuit);
  const double t = 49 / 250.0;
  EXPECT_NEAR(motion.predict(t + 0.05).x, 0.3 + 0.1 * (t + 0.05), 1e-6);
  EXPECT_NEAR(motion.predict(t + 1.0).x, 0.3 + 0.1 * (t + 0.1), 1e-6);  // at most 100 ms ahead
  GazeMotion still(g);
  for (int k = 0; k < 50; ++k) still.add(k / 250.0, {0.6, 0.4});
  EXPECT_EQ(still.movement(), EyeMovement::kFixation);
  EXPECT_NEAR(still.predict(1).x, 0.6, 1e-12);
}

TEST(GazeMotion, AGapStartsAfreshAndBadSamplesAreIgnored) {
  const WallGeometry g = paperWall();
  GazeMotion motion(g);
  EXPECT_EQ(motion.predict(0).x, 0.5);  // nothing yet: the wall's centre
  for (int k = 0; k < 20; ++k) motion.add(k / 250.0, {0.6, 0.4});
  ASSERT_EQ(motion.movement(), EyeMovement::kFixation);
  motion.add(0.5, {0.2, 0.2});  // after a 0.42 s blink the eye is elsewhere: no saccade of it
  EXPECT_EQ(motion.movement(), EyeMovement::kUnknown);
  EXPECT_FALSE(motion.saccade());
  motion.add(std::nan(""), {0.9, 0.9});
  motion.add(0.6, {std::nan(""), 0.9});
  motion.add(0.4, {0.9, 0.9});  // older than the newest
  EXPECT_EQ(motion.lastTime(), 0.5);
  EXPECT_EQ(motion.last()->x, 0.2);
  // Far off the wall: the prediction stays on it.
  GazeMotion off(g);
  for (int k = 0; k < 10; ++k) off.add(k / 250.0, {1.0 + 0.02 * k, 0.5});
  EXPECT_LE(off.predict(1).x, 1.0);
}

TEST(GazeTrace, IsDeterministicAndKeepsTheEyeOnTheWall) {
  const WallGeometry g = paperWall();
  EyeTraceOptions o;
  o.seconds = 20;
  const EyeTrace a = generateEyeTrace(g, o), b = generateEyeTrace(g, o);
  ASSERT_EQ(a.samples.size(), b.samples.size());
  for (size_t i = 0; i < a.samples.size(); ++i) ASSERT_EQ(a.samples[i].gaze.x, b.samples[i].gaze.x);
  for (const auto& s : a.samples) {
    EXPECT_GE(s.truth.x, 0.0);
    EXPECT_LE(s.truth.x, 1.0);
    EXPECT_GE(s.truth.y, 0.0);
    EXPECT_LE(s.truth.y, 1.0);
  }
  for (const auto& s : a.saccades) {
    EXPECT_GE(s.amplitude_deg, o.saccade_min_deg);
    EXPECT_LE(s.amplitude_deg, o.saccade_max_deg);
    EXPECT_NEAR(gazeAngleDeg(g, s.onset, s.landing), s.amplitude_deg, 1e-6);
    EXPECT_LE(s.peak_deg_s, o.main_sequence.vmax_deg_s * 1.1);
  }
  // No samples during blinks; samples 1/rate apart elsewhere.
  for (const auto& blink : a.blinks) {
    for (const auto& s : a.samples) EXPECT_FALSE(s.t_s > blink.start_s && s.t_s < blink.end_s);
  }
  EXPECT_NEAR(eyeTraceTruthAt(a, a.samples[10].t_s + 0.001).x, a.samples[10].truth.x, 1e-12);
}

}  // namespace
}  // namespace metawall::wall

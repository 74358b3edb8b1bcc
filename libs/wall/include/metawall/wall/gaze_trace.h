// Synthetic eye-movement traces, for tests and benchmarks of gaze prediction: what an eye
// tracker reports at its own rate (e.g. 120-250 Hz) while a viewer looks over a wall, with the
// truth beside every sample. Deterministic for a seed (on one standard library).
//
// The eye alternates fixations and movements. A fixation (0.15-0.6 s) drifts (a random walk)
// and makes microsaccades (0.1-0.4°, about 1.5 a second). It is followed by a saccade (2-40°,
// log-uniform, to a point on the wall), or by smooth pursuit (4-20°/s for 0.3-1 s), or by a
// blink (0.1-0.3 s without samples). A saccade follows the main sequence (gaze_motion.h): its
// peak velocity is MainSequence::peakVelocity of its amplitude, varied by ±peak_variation, and
// its profile is minimum-jerk (position A·(10τ³ − 15τ⁴ + 6τ⁵), peak 1.875·A/D), so its duration
// is D = 1.875·A / Vp. Every sample has the tracker's noise added (Gaussian, noise_deg RMS per
// axis); the truth is without it.
#pragma once

#include <cstdint>
#include <vector>

#include "metawall/wall/gaze_motion.h"
#include "metawall/wall/geometry.h"

namespace metawall::wall {

struct EyeTraceOptions {
  double rate_hz = 250;
  double seconds = 60;
  uint64_t seed = 1;
  double noise_deg = 0.02;
  double fixation_min_s = 0.15, fixation_max_s = 0.6;
  double drift_deg_per_sqrt_s = 0.3;
  double microsaccades_per_s = 1.5;
  double microsaccade_min_deg = 0.1, microsaccade_max_deg = 0.4;
  double saccade_min_deg = 2, saccade_max_deg = 40;
  double peak_variation = 0.1;
  // After a fixation: the chance of pursuit and of a blink; a saccade otherwise.
  double pursuit_chance = 0.15, blink_chance = 0.05;
  double pursuit_min_deg_s = 4, pursuit_max_deg_s = 20;
  double pursuit_min_s = 0.3, pursuit_max_s = 1.0;
  double blink_min_s = 0.1, blink_max_s = 0.3;
  // The eye stays this far inside the wall's edges (normalized units).
  double margin = 0.05;
  MainSequence main_sequence;
};

struct EyeTraceSample {
  double t_s = 0;
  GazePoint gaze;                                 // as the tracker reports it (with noise)
  GazePoint truth;                                // where the eye was
  EyeMovement movement = EyeMovement::kFixation;  // what it was doing (microsaccades: fixation)
};

struct EyeTraceSaccade {
  double onset_t_s = 0, end_t_s = 0;
  GazePoint onset, landing;
  double amplitude_deg = 0;
  double peak_deg_s = 0;
};

struct EyeTrace {
  std::vector<EyeTraceSample> samples;  // in time order; none during blinks
  std::vector<EyeTraceSaccade> saccades;
  struct Interval {
    double start_s = 0, end_s = 0;
  };
  std::vector<Interval> blinks;
  std::vector<Interval> pursuits;
};

// Precondition: validateGeometry(geometry) is ok, rate_hz > 0, seconds >= 0, and each min <= max.
EyeTrace generateEyeTrace(const WallGeometry& geometry, const EyeTraceOptions& options);

// Where the eye was at `t_s` (truth), by the samples around it: the nearest sample's truth (the
// eye moves little in half a sample); the first or last sample outside the trace.
// Precondition: trace.samples is not empty.
GazePoint eyeTraceTruthAt(const EyeTrace& trace, double t_s);

}  // namespace metawall::wall

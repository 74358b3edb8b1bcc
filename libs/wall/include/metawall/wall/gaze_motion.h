// Where the eye will be: eye movements classified from gaze samples, and the gaze predicted for a
// moment ahead (the frame's swap), so that the fovea is drawn where the eye is when the photons
// leave the wall rather than where it was when the packet left the tracker.
//
// Angles. A gaze point is in normalized wall coordinates (x right, y down, [0, 1]², as in a
// handheld packet). The eye lies on the normal through the wall's centre at viewer_distance_m
// (geometry.h), so a point's direction is (x_m, y_m, d) with x_m = (x − ½)·width_m and
// y_m = (y − ½)·height_m, and the angle between two gaze points is the angle between their
// directions, in degrees. Velocities are in degrees per second of that angle.
//
// Eye movements (Holmqvist et al., "Eye Tracking", 2011, ch. 5):
//   fixation        the eye holds still, bar drift (< 1°/s) and microsaccades (< 1°);
//   saccade         a jump of 1-40° at up to about 600°/s, 20-150 ms, during which vision is
//                   suppressed: what matters is where it lands;
//   smooth pursuit  the eye follows a moving target at 2-30°/s.
// A velocity threshold with hysteresis (I-VT) finds saccades; the onset is then traced back to
// where the velocity first rose, so it is placed within a sample or two of the true onset.
//
// Landing. A saccade's velocity profile is close to symmetric, and its peak velocity grows with
// its amplitude along the main sequence, Vp = Vmax·(1 − e^(−A/C)) (Baloh et al. 1975; the
// prediction of landing points from it: Arabadzhiyska et al., SIGGRAPH 2017). Once the velocity
// has passed its peak, the amplitude is twice the distance travelled at the peak. Before the
// peak two lower bounds hold, and the larger is taken: twice the distance travelled, and the
// amplitude whose peak velocity is the highest seen so far (less the 10% by which peaks scatter
// about the main sequence). The landing point lies that far from the onset along the direction
// travelled. (The duration is no help: it grows too slowly with the amplitude for an onset
// known to a sample to tell amplitudes apart.)
#pragma once

#include <cstddef>
#include <deque>
#include <optional>

#include "metawall/wall/geometry.h"

namespace metawall::wall {

struct GazePoint {
  double x = 0.5, y = 0.5;  // normalized wall coordinates, x right, y down
};

// The angle, in degrees, between the eye's directions to `a` and to `b` (see above). In [0, 180).
// Precondition: validateGeometry(geometry) is ok.
double gazeAngleDeg(const WallGeometry& geometry, GazePoint a, GazePoint b);

// The point `angle_deg` from `from` along the wall in the direction of `toward` (on the great
// circle through both, so that gazeAngleDeg(from, result) == angle_deg while the result stays on
// the wall's plane; points behind the eye are clamped to 89.9° from the wall's normal). `toward`
// equal to `from` gives `from`.
GazePoint gazeAlong(const WallGeometry& geometry, GazePoint from, GazePoint toward,
                    double angle_deg);

// The main sequence: peak velocity, in °/s, of a saccade of `amplitude_deg`, and its inverse
// (the amplitude whose peak velocity is `peak_deg_s`; near vmax the curve is too flat to tell
// amplitudes apart, so peaks at or above 0.9·vmax give the amplitude of 0.9·vmax, 32°).
struct MainSequence {
  double vmax_deg_s = 600;  // asymptotic peak velocity
  double c_deg = 14;        // amplitude scale

  double peakVelocity(double amplitude_deg) const;
  double amplitude(double peak_deg_s) const;
};

enum class EyeMovement {
  kUnknown,  // too few samples since the start or since a gap (a blink, the tracker lost)
  kFixation,
  kSaccade,
  kPursuit,
};

const char* eyeMovementName(EyeMovement movement);

struct GazeMotionOptions {
  // I-VT: a saccade begins where the velocity exceeds onset above the eye's smooth velocity (0 in
  // a fixation, the pursuit's in pursuit, so that a fast pursuit with noise on it is no saccade)
  // and ends where it falls below end.
  double saccade_onset_deg_s = 30;
  double saccade_end_deg_s = 20;
  // A saccade's onset is traced back to where the velocity first rose above this (above the
  // noise of a fixation, which a tracker's 0.02° gives some 5°/s at 250 Hz).
  double saccade_rise_deg_s = 15;
  // Smooth pursuit: the mean velocity over pursuit_window_s is above this (and not a saccade).
  double pursuit_min_deg_s = 4;
  double pursuit_window_s = 0.06;
  // A pause between samples longer than this (a blink, a lost eye) starts afresh.
  double max_gap_s = 0.05;
  // Pursuit is extrapolated this far ahead at most.
  double max_extrapolation_s = 0.1;
  MainSequence main_sequence;
};

// One gaze device's recent samples: what the eye does now and where it will be.
// Feed it samples in time order (an older or equal time is ignored); t is seconds on any clock.
class GazeMotion {
 public:
  explicit GazeMotion(const WallGeometry& geometry, GazeMotionOptions options = {});

  void add(double t_s, GazePoint gaze);

  EyeMovement movement() const { return movement_; }
  // The newest sample; nullopt before the first.
  std::optional<GazePoint> last() const;
  std::optional<double> lastTime() const;
  // The velocity between the newest sample and the one two before it, °/s (0 with fewer).
  double velocityDegS() const { return velocity_; }

  struct Saccade {
    double onset_t_s = 0;
    GazePoint onset;
    double peak_deg_s = 0;     // the highest velocity so far
    bool peak_passed = false;  // the velocity has fallen below 95% of the peak since
    double amplitude_deg = 0;  // the estimate of the whole saccade's amplitude
    GazePoint landing;         // where it is expected to end
  };
  // The saccade in progress, or the last one (until the next begins); nullopt when none yet.
  const std::optional<Saccade>& saccade() const { return saccade_; }

  // The gaze expected at `t_s` (normally ahead of the newest sample): during a saccade its
  // landing point; in pursuit the newest sample moved on at the pursuit's velocity, for at most
  // max_extrapolation_s; otherwise the newest sample. Always on the wall ([0, 1]²). The centre
  // of the wall before the first sample.
  GazePoint predict(double t_s) const;

 private:
  struct Sample {
    double t_s;
    GazePoint p;
    double v_deg_s;  // velocity at this sample (see velocityDegS)
  };
  void classify();
  void updateSaccade();

  WallGeometry geometry_;
  GazeMotionOptions options_;
  std::deque<Sample> samples_;  // the last pursuit_window_s and a few more
  EyeMovement movement_ = EyeMovement::kUnknown;
  double velocity_ = 0;
  std::optional<Saccade> saccade_;
  double peak_distance_deg_ = 0;  // the saccade's distance from its onset at its peak velocity
  double saccade_end_t_s_ = -1e300;
  // Pursuit: velocity in normalized wall units per second, per axis, and in °/s.
  double pursuit_vx_ = 0, pursuit_vy_ = 0;
  double smooth_deg_s_ = 0;
};

}  // namespace metawall::wall

#include "metawall/wall/gaze_motion.h"

#include <algorithm>
#include <cmath>

#include <glm/glm.hpp>

namespace metawall::wall {
namespace {

constexpr double kDegPerRad = 180.0 / M_PI;
// Peak velocities scatter about the main sequence by some 10% from saccade to saccade and viewer
// to viewer: a peak is taken 10% slower than it was for the amplitude it bounds from below.
constexpr double kPeakSpread = 0.9;

glm::dvec3 direction(const WallGeometry& g, GazePoint p) {
  return {(p.x - 0.5) * g.width_m, (p.y - 0.5) * g.height_m, g.viewer_distance_m};
}

GazePoint onWall(const WallGeometry& g, const glm::dvec3& d) {
  // Directions at or behind the wall's plane are taken as nearly parallel to it.
  const double z = std::max(d.z, 1e-6 * glm::length(d));
  const double s = g.viewer_distance_m / z;
  return {d.x * s / g.width_m + 0.5, d.y * s / g.height_m + 0.5};
}

GazePoint clampToWall(GazePoint p) {
  return {std::clamp(p.x, 0.0, 1.0), std::clamp(p.y, 0.0, 1.0)};
}

}  // namespace

double gazeAngleDeg(const WallGeometry& geometry, GazePoint a, GazePoint b) {
  const glm::dvec3 u = direction(geometry, a), v = direction(geometry, b);
  return std::atan2(glm::length(glm::cross(u, v)), glm::dot(u, v)) * kDegPerRad;
}

GazePoint gazeAlong(const WallGeometry& geometry, GazePoint from, GazePoint toward,
                    double angle_deg) {
  const glm::dvec3 u = glm::normalize(direction(geometry, from));
  const glm::dvec3 t = direction(geometry, toward);
  const glm::dvec3 across = t - glm::dot(t, u) * u;
  if (glm::length(across) < 1e-12 * glm::length(t)) return from;
  const glm::dvec3 w = glm::normalize(across);
  const double a = angle_deg / kDegPerRad;
  return onWall(geometry, std::cos(a) * u + std::sin(a) * w);
}

double MainSequence::peakVelocity(double amplitude_deg) const {
  return vmax_deg_s * (1 - std::exp(-std::max(amplitude_deg, 0.0) / c_deg));
}

double MainSequence::amplitude(double peak_deg_s) const {
  const double ratio = std::clamp(peak_deg_s / vmax_deg_s, 0.0, 0.9);
  return -c_deg * std::log1p(-ratio);
}

const char* eyeMovementName(EyeMovement movement) {
  switch (movement) {
    case EyeMovement::kUnknown:
      return "unknown";
    case EyeMovement::kFixation:
      return "fixation";
    case EyeMovement::kSaccade:
      return "saccade";
    case EyeMovement::kPursuit:
      return "pursuit";
  }
  return "unknown";
}

GazeMotion::GazeMotion(const WallGeometry& geometry, GazeMotionOptions options)
    : geometry_(geometry), options_(options) {}

std::optional<GazePoint> GazeMotion::last() const {
  if (samples_.empty()) return std::nullopt;
  return samples_.back().p;
}

std::optional<double> GazeMotion::lastTime() const {
  if (samples_.empty()) return std::nullopt;
  return samples_.back().t_s;
}

void GazeMotion::add(double t_s, GazePoint gaze) {
  if (!std::isfinite(t_s) || !std::isfinite(gaze.x) || !std::isfinite(gaze.y)) return;
  if (!samples_.empty() && t_s <= samples_.back().t_s) return;
  if (!samples_.empty() && t_s - samples_.back().t_s > options_.max_gap_s) {
    // A blink or a lost eye: what came before says nothing about where the eye went.
    samples_.clear();
    movement_ = EyeMovement::kUnknown;
    pursuit_vx_ = pursuit_vy_ = smooth_deg_s_ = 0;
  }
  double v = 0;
  if (!samples_.empty()) {
    const Sample& back = samples_.size() >= 2 ? samples_[samples_.size() - 2] : samples_.back();
    v = gazeAngleDeg(geometry_, back.p, gaze) / (t_s - back.t_s);
  }
  samples_.push_back({t_s, gaze, v});
  velocity_ = v;
  // Keep the pursuit window and enough before it to trace a saccade's onset back.
  while (samples_.size() > 8 &&
         samples_.back().t_s - samples_.front().t_s > 2 * options_.pursuit_window_s) {
    samples_.pop_front();
  }
  classify();
}

void GazeMotion::classify() {
  if (samples_.size() < 3) {
    movement_ = EyeMovement::kUnknown;
    return;
  }
  const Sample& now = samples_.back();
  if (movement_ != EyeMovement::kSaccade &&
      now.v_deg_s > options_.saccade_onset_deg_s + smooth_deg_s_) {
    // The onset: where the span of the first fast sample begins. A sample's velocity spans the
    // two samples before it, so that is one sample before the last one that was still slow.
    size_t j = samples_.size() - 1;
    while (j > 0 && samples_[j].v_deg_s >= options_.saccade_rise_deg_s + smooth_deg_s_) --j;
    if (j > 0) --j;
    Saccade s;
    s.onset_t_s = samples_[j].t_s;
    s.onset = samples_[j].p;
    saccade_ = s;
    movement_ = EyeMovement::kSaccade;
  }
  if (movement_ == EyeMovement::kSaccade) {
    updateSaccade();
    if (now.v_deg_s < options_.saccade_end_deg_s) {
      movement_ = EyeMovement::kFixation;
      saccade_end_t_s_ = now.t_s;
    } else {
      return;
    }
  }
  // Fixation or pursuit, from the mean velocity over the window (since the last saccade ended,
  // whose jump would otherwise read as pursuit).
  const double since = std::max(now.t_s - options_.pursuit_window_s, saccade_end_t_s_);
  size_t first = samples_.size() - 1;
  while (first > 0 && samples_[first - 1].t_s >= since) --first;
  const Sample& old = samples_[first];
  const double dt = now.t_s - old.t_s;
  movement_ = EyeMovement::kFixation;
  pursuit_vx_ = pursuit_vy_ = smooth_deg_s_ = 0;
  if (dt < 0.5 * options_.pursuit_window_s) return;
  const double mean_deg_s = gazeAngleDeg(geometry_, old.p, now.p) / dt;
  if (mean_deg_s > options_.pursuit_min_deg_s) {
    movement_ = EyeMovement::kPursuit;
    pursuit_vx_ = (now.p.x - old.p.x) / dt;
    pursuit_vy_ = (now.p.y - old.p.y) / dt;
    smooth_deg_s_ = mean_deg_s;
  }
}

void GazeMotion::updateSaccade() {
  Saccade& s = *saccade_;
  const Sample& now = samples_.back();
  // The velocity at the newest sample spans the two before it: it is the velocity at the middle
  // one, and so is the distance travelled at that moment.
  const GazePoint middle = samples_[samples_.size() - 2].p;
  if (now.v_deg_s > s.peak_deg_s && !s.peak_passed) {
    s.peak_deg_s = now.v_deg_s;
    peak_distance_deg_ = gazeAngleDeg(geometry_, s.onset, middle);
  } else if (now.v_deg_s < 0.95 * s.peak_deg_s) {
    s.peak_passed = true;
  }
  const double travelled = gazeAngleDeg(geometry_, s.onset, now.p);
  const MainSequence& m = options_.main_sequence;
  const double amplitude =
      s.peak_passed ? 2 * peak_distance_deg_
                    : std::max(2 * peak_distance_deg_, m.amplitude(kPeakSpread * s.peak_deg_s));
  s.amplitude_deg = std::max(amplitude, travelled);
  s.landing = gazeAlong(geometry_, s.onset, now.p, s.amplitude_deg);
}

GazePoint GazeMotion::predict(double t_s) const {
  if (samples_.empty()) return {};
  const Sample& now = samples_.back();
  switch (movement_) {
    case EyeMovement::kSaccade:
      return clampToWall(saccade_->landing);
    case EyeMovement::kPursuit: {
      const double dt = std::clamp(t_s - now.t_s, 0.0, options_.max_extrapolation_s);
      return clampToWall({now.p.x + pursuit_vx_ * dt, now.p.y + pursuit_vy_ * dt});
    }
    case EyeMovement::kUnknown:
    case EyeMovement::kFixation:
      break;
  }
  return clampToWall(now.p);
}

}  // namespace metawall::wall

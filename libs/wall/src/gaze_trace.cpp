#include "metawall/wall/gaze_trace.h"

#include <algorithm>
#include <cmath>
#include <iterator>
#include <optional>
#include <random>

namespace metawall::wall {
namespace {

constexpr double kRadPerDeg = M_PI / 180.0;

double minimumJerk(double tau) {
  tau = std::clamp(tau, 0.0, 1.0);
  return tau * tau * tau * (10 + tau * (-15 + 6 * tau));
}

class Generator {
 public:
  Generator(const WallGeometry& g, const EyeTraceOptions& o) : g_(g), o_(o), rng_(o.seed) {}

  EyeTrace run() {
    eye_ = {uniform(o_.margin, 1 - o_.margin), uniform(o_.margin, 1 - o_.margin)};
    startFixation(0);
    const auto n = static_cast<int64_t>(std::floor(o_.seconds * o_.rate_hz));
    for (int64_t k = 0; k <= n; ++k) {
      const double t = static_cast<double>(k) / o_.rate_hz;
      while (t >= segment_end_) nextSegment();
      step(t);
      if (kind_ == Kind::kBlink) continue;
      trace_.samples.push_back({t, addNoise(eye_), eye_, movement()});
    }
    return std::move(trace_);
  }

 private:
  enum class Kind { kFixation, kSaccade, kPursuit, kBlink };

  double uniform(double lo, double hi) { return std::uniform_real_distribution<>(lo, hi)(rng_); }
  double logUniform(double lo, double hi) { return std::exp(uniform(std::log(lo), std::log(hi))); }
  bool inside(GazePoint p) const {
    return p.x >= o_.margin && p.x <= 1 - o_.margin && p.y >= o_.margin && p.y <= 1 - o_.margin;
  }
  // A point `deg` from `from` in a random direction that stays inside the margins; nullopt when
  // twenty directions all leave the wall.
  std::optional<GazePoint> pointAway(GazePoint from, double deg) {
    for (int attempt = 0; attempt < 20; ++attempt) {
      const double phi = uniform(0, 2 * M_PI);
      const GazePoint toward{from.x + 0.01 * std::cos(phi), from.y + 0.01 * std::sin(phi)};
      const GazePoint p = gazeAlong(g_, from, toward, deg);
      if (inside(p)) return p;
    }
    return std::nullopt;
  }
  // Degrees to normalized units near the wall's centre, per axis.
  double degToX(double deg) const {
    return std::tan(deg * kRadPerDeg) * g_.viewer_distance_m / g_.width_m;
  }
  double degToY(double deg) const {
    return std::tan(deg * kRadPerDeg) * g_.viewer_distance_m / g_.height_m;
  }

  GazePoint addNoise(GazePoint p) {
    std::normal_distribution<> n(0, o_.noise_deg);
    return {p.x + degToX(n(rng_)), p.y + degToY(n(rng_))};
  }

  EyeMovement movement() const {
    switch (kind_) {
      case Kind::kSaccade:
        return EyeMovement::kSaccade;
      case Kind::kPursuit:
        return EyeMovement::kPursuit;
      case Kind::kFixation:
      case Kind::kBlink:
        break;
    }
    return EyeMovement::kFixation;
  }

  void startFixation(double t) {
    kind_ = Kind::kFixation;
    base_ = eye_;
    segment_start_ = t;
    segment_end_ = t + uniform(o_.fixation_min_s, o_.fixation_max_s);
    last_t_ = t;
    micro_.reset();
    next_micro_ = t + std::exponential_distribution<>(o_.microsaccades_per_s)(rng_);
  }

  void nextSegment() {
    const double t = segment_end_;
    if (kind_ == Kind::kSaccade) eye_ = saccade_.landing;
    if (kind_ != Kind::kFixation) {
      startFixation(t);
      return;
    }
    const double r = uniform(0, 1);
    if (r < o_.blink_chance) {
      kind_ = Kind::kBlink;
      segment_start_ = t;
      segment_end_ = t + uniform(o_.blink_min_s, o_.blink_max_s);
      trace_.blinks.push_back({segment_start_, segment_end_});
      return;
    }
    if (r < o_.blink_chance + o_.pursuit_chance) {
      const double speed = uniform(o_.pursuit_min_deg_s, o_.pursuit_max_deg_s);
      const double length = uniform(o_.pursuit_min_s, o_.pursuit_max_s);
      if (auto to = pointAway(eye_, speed * length)) {
        kind_ = Kind::kPursuit;
        segment_start_ = t;
        segment_end_ = t + length;
        pursuit_from_ = eye_;
        pursuit_to_ = *to;
        pursuit_speed_ = speed;
        trace_.pursuits.push_back({segment_start_, segment_end_});
        return;
      }
    }
    for (double amplitude = logUniform(o_.saccade_min_deg, o_.saccade_max_deg);
         amplitude >= o_.saccade_min_deg; amplitude *= 0.7) {
      if (auto to = pointAway(eye_, amplitude)) {
        const double peak = o_.main_sequence.peakVelocity(amplitude) *
                            uniform(1 - o_.peak_variation, 1 + o_.peak_variation);
        const double duration = 1.875 * amplitude / peak;
        kind_ = Kind::kSaccade;
        segment_start_ = t;
        segment_end_ = t + duration;
        saccade_ = {t, t + duration, eye_, *to, amplitude, peak};
        trace_.saccades.push_back(saccade_);
        return;
      }
    }
    startFixation(t);  // nowhere to jump to: the eye stays
  }

  // The eye's position at `t` within the current segment.
  void step(double t) {
    switch (kind_) {
      case Kind::kSaccade: {
        const double tau = (t - saccade_.onset_t_s) / (saccade_.end_t_s - saccade_.onset_t_s);
        eye_ = gazeAlong(g_, saccade_.onset, saccade_.landing,
                         saccade_.amplitude_deg * minimumJerk(tau));
        return;
      }
      case Kind::kPursuit:
        eye_ = gazeAlong(g_, pursuit_from_, pursuit_to_, pursuit_speed_ * (t - segment_start_));
        return;
      case Kind::kBlink:
        return;
      case Kind::kFixation:
        break;
    }
    // Drift: a random walk of drift_deg_per_sqrt_s·√dt per step, kept inside the wall.
    const double dt = t - last_t_;
    last_t_ = t;
    if (dt > 0) {
      std::normal_distribution<> n(0, o_.drift_deg_per_sqrt_s * std::sqrt(dt));
      const GazePoint drifted{base_.x + degToX(n(rng_)), base_.y + degToY(n(rng_))};
      if (inside(drifted)) base_ = drifted;
    }
    if (!micro_ && t >= next_micro_) {
      const double amplitude = uniform(o_.microsaccade_min_deg, o_.microsaccade_max_deg);
      if (auto to = pointAway(base_, amplitude)) {
        const double peak = o_.main_sequence.peakVelocity(amplitude);
        micro_ = EyeTraceSaccade{t, t + 1.875 * amplitude / peak, base_, *to, amplitude, peak};
      }
      next_micro_ = t + std::exponential_distribution<>(o_.microsaccades_per_s)(rng_);
    }
    if (micro_) {
      const double tau = (t - micro_->onset_t_s) / (micro_->end_t_s - micro_->onset_t_s);
      eye_ =
          gazeAlong(g_, micro_->onset, micro_->landing, micro_->amplitude_deg * minimumJerk(tau));
      if (tau >= 1) {
        base_ = micro_->landing;
        micro_.reset();
      }
      return;
    }
    eye_ = base_;
  }

  const WallGeometry& g_;
  const EyeTraceOptions& o_;
  std::mt19937_64 rng_;
  EyeTrace trace_;
  Kind kind_ = Kind::kFixation;
  double segment_start_ = 0, segment_end_ = 0;
  GazePoint eye_, base_;
  double last_t_ = 0;
  std::optional<EyeTraceSaccade> micro_;
  double next_micro_ = 0;
  EyeTraceSaccade saccade_;
  GazePoint pursuit_from_, pursuit_to_;
  double pursuit_speed_ = 0;
};

}  // namespace

EyeTrace generateEyeTrace(const WallGeometry& geometry, const EyeTraceOptions& options) {
  return Generator(geometry, options).run();
}

GazePoint eyeTraceTruthAt(const EyeTrace& trace, double t_s) {
  const auto& s = trace.samples;
  auto it = std::lower_bound(s.begin(), s.end(), t_s,
                             [](const EyeTraceSample& a, double t) { return a.t_s < t; });
  if (it == s.end()) return s.back().truth;
  if (it != s.begin() && t_s - std::prev(it)->t_s < it->t_s - t_s) --it;
  return it->truth;
}

}  // namespace metawall::wall

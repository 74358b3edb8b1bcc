#include "metawall/handheld/orbit.h"

#include <cmath>
#include <glm/gtc/matrix_transform.hpp>
#include <numbers>

namespace metawall::handheld {

namespace {

constexpr double kTwoPi = 2.0 * std::numbers::pi;
// Gaze circles per orbit: 60 frames each at 60 Hz. With 12 the drifting figure passes every
// corner within 0.6% (a whole number of circles per orbit keeps the path periodic).
constexpr int kGazeCycles = 12;
constexpr double kTiltRad = 0.6;
constexpr double kRollRad = 0.3;

}  // namespace

HandheldState orbitState(int frame) {
  const int f = ((frame % kOrbitFrames) + kOrbitFrames) % kOrbitFrames;
  const double u = static_cast<double>(f) / kOrbitFrames;  // [0, 1) round the orbit

  HandheldState state;
  // x = sin(w), y = sin(w + phase): the phase drifts once round per orbit. Its offset puts phase
  // 0 (the figure is the diagonal) exactly where x peaks in the first circle, so that circle
  // touches a corner exactly; the corners of the other diagonal come half an orbit later.
  const double w = kTwoPi * kGazeCycles * u;
  const double phase = kTwoPi * u - kTwoPi * 0.25 / kGazeCycles;
  state.gaze_x = 0.5 + 0.5 * std::sin(w);
  state.gaze_y = 0.5 - 0.5 * std::sin(w + phase);

  // Turn first about the model's vertical axis, then tilt about x and roll about the view axis.
  const double yaw = kTwoPi * u;
  const double tilt = kTiltRad * std::sin(kTwoPi * 2 * u);
  const double roll = kRollRad * std::sin(kTwoPi * 3 * u);
  glm::dmat4 r(1.0);
  r = glm::rotate(r, roll, glm::dvec3(0, 0, 1));
  r = glm::rotate(r, tilt, glm::dvec3(1, 0, 0));
  r = glm::rotate(r, yaw, glm::dvec3(0, 1, 0));
  for (int i = 0; i < 3; ++i) state.axes[static_cast<size_t>(i)] = {r[i][0], r[i][1]};

  state.zoom = std::exp2(std::sin(kTwoPi * 2 * u));
  return state;
}

}  // namespace metawall::handheld

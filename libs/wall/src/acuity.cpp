#include "metawall/wall/acuity.h"

#include <cassert>
#include <cmath>
#include <numbers>

namespace metawall::wall {

AcuityModel AcuityModel::coren() {
  return AcuityModel{2.3};
}

AcuityModel AcuityModel::guenter2012() {
  constexpr double kOmega0Deg = 1.0 / 48.0;  // minimum angle of resolution at the fovea
  constexpr double kSlope = 0.022;           // growth of that angle per degree of eccentricity
  return AcuityModel{kOmega0Deg / kSlope};
}

double AcuityModel::relativeAcuity(double eccentricity_deg) const {
  assert(e2_deg > 0);
  if (!(eccentricity_deg > 0)) return 1.0;
  return e2_deg / (e2_deg + eccentricity_deg);
}

double eccentricityDeg(const WallGeometry& geometry, double dx_m, double dy_m) {
  assert(geometry.viewer_distance_m > 0);
  const double radians = std::atan(std::hypot(dx_m, dy_m) / geometry.viewer_distance_m);
  return radians * (180.0 / std::numbers::pi);
}

}  // namespace metawall::wall

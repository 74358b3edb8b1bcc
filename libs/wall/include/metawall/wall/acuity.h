// Visual acuity as a function of eccentricity (docs/ARCHITECTURE.md "Acuity"). The minimum angle of
// resolution grows linearly away from the fovea, ω(e) = ω0 + m·e, so the relative acuity is
// A(e) = ω0 / ω(e) = e2 / (e2 + e) with e2 = ω0 / m: the eccentricity, in degrees, at which acuity
// has halved. Only e2 matters for relative acuity.
#pragma once

#include "metawall/wall/geometry.h"

namespace metawall::wall {

struct AcuityModel {
  double e2_deg = 2.3;  // eccentricity of half acuity, degrees; > 0 and finite

  // e2 = 2.3°: matches Coren's curve as the paper uses it, about −80% by 10° (A(10°) ≈ 0.19).
  static AcuityModel coren();
  // ω0 = 1/48° and m = 0.022 (Guenter et al. 2012, "Foveated 3D graphics", user-validated), so
  // e2 = ω0 / m ≈ 0.947°: more aggressive than Coren.
  static AcuityModel guenter2012();

  // A(e) = e2 / (e2 + e) for an eccentricity in degrees: 1 for e <= 0 (the fovea), decreasing
  // towards 0 as e grows, always in (0, 1] for finite e. Precondition: e2_deg > 0, e not NaN.
  double relativeAcuity(double eccentricity_deg) const;
};

// Eccentricity, in degrees, of the point `dx_m`, `dy_m` metres (any sign) from the gaze point on
// the wall plane, when the gaze point is the wall's centre, i.e. the foot of the normal through the
// eye (the planner's convention): atan(√(dx² + dy²) / viewer_distance_m). In [0°, 90°).
// Precondition: geometry.viewer_distance_m > 0.
double eccentricityDeg(const WallGeometry& geometry, double dx_m, double dy_m);

}  // namespace metawall::wall

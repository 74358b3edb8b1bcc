#include "metawall/wall/hypervolume.h"

#include <algorithm>
#include <cmath>
#include <glm/geometric.hpp>

namespace metawall::wall {

namespace {

// Images whose second singular value is below this fraction of the first are taken as rank 1
// (parallel or zero vectors): their rotation about the remaining direction is arbitrary.
constexpr double kRankTolerance = 1e-9;
constexpr size_t kAxesUsed = 3;

HypervolumeView degenerateView() {
  return HypervolumeView{glm::dmat3(1.0), 1.0, true};
}

bool finite(double v) {
  return std::isfinite(v);
}

}  // namespace

HypervolumeView hypervolumeView(std::span<const Axis2> axes) {
  if (axes.size() < 2) return degenerateView();
  const size_t used = std::min(axes.size(), kAxesUsed);
  double max_abs = 0;
  for (size_t i = 0; i < used; ++i) {
    if (!finite(axes[i].x) || !finite(axes[i].y)) return degenerateView();
    max_abs = std::max({max_abs, std::abs(axes[i].x), std::abs(axes[i].y)});
  }
  if (!(max_abs > 0)) return degenerateView();

  // Rows of M / max_abs: p = screen x of each axis, q = screen y. Normalising keeps the squares
  // below in range for any finite input.
  glm::dvec3 p(0.0), q(0.0);
  for (size_t i = 0; i < used; ++i) {
    p[static_cast<glm::length_t>(i)] = axes[i].x / max_abs;
    q[static_cast<glm::length_t>(i)] = axes[i].y / max_abs;
  }
  // S = M M^T = [[pp, pq], [pq, qq]]; det S = |p x q|^2 = (s1 s2)^2, tr S = s1^2 + s2^2.
  const double pp = glm::dot(p, p), qq = glm::dot(q, q), pq = glm::dot(p, q);
  const double delta = glm::length(glm::cross(p, q));  // s1 s2, without cancellation
  const double trace = pp + qq;
  const double half = 0.5 * trace;
  const double lambda1 = half + std::sqrt(std::max(0.0, half * half - delta * delta));  // s1^2
  if (!(lambda1 > 0) || delta <= kRankTolerance * lambda1) return degenerateView();     // s2 / s1

  // sqrt(S) = (S + delta I) / t with t = sqrt(tr S + 2 delta) = s1 + s2, so
  // Q = S^(-1/2) M = adj(S + delta I) M / (delta t), since det(S + delta I) = delta t^2.
  const double t = std::sqrt(trace + 2.0 * delta);
  const double a = pp + delta, c = qq + delta;
  const glm::dvec3 row0 = (c * p - pq * q) / (delta * t);
  const glm::dvec3 row1 = (a * q - pq * p) / (delta * t);
  // Q's rows are orthonormal up to rounding; Gram-Schmidt makes them so to the last bit.
  const glm::dvec3 r0 = glm::normalize(row0);
  const glm::dvec3 r1 = glm::normalize(row1 - glm::dot(row1, r0) * r0);
  const glm::dvec3 r2 = glm::cross(r0, r1);

  const double scale = max_abs * 0.5 * t;
  if (!finite(scale) || !(scale > 0)) return degenerateView();
  for (int i = 0; i < 3; ++i) {
    if (!finite(r0[i]) || !finite(r1[i]) || !finite(r2[i])) return degenerateView();
  }

  HypervolumeView view;
  for (int col = 0; col < 3; ++col) {  // glm: rotation[column][row]
    view.rotation[col][0] = r0[col];
    view.rotation[col][1] = r1[col];
    view.rotation[col][2] = r2[col];
  }
  view.scale = scale;
  return view;
}

glm::dmat4 modelViewMatrix(const HypervolumeView& view, double zoom, const glm::dvec3& center,
                           double radius, const WallGeometry& geometry) {
  const auto positiveOr1 = [](double v) { return finite(v) && v > 0 ? v : 1.0; };
  zoom = positiveOr1(zoom);
  radius = positiveOr1(radius);
  const double scale = positiveOr1(view.scale);
  const glm::dvec3 c =
      finite(center.x) && finite(center.y) && finite(center.z) ? center : glm::dvec3(0.0);

  // A sphere of `radius` spans 2 * radius * k = 0.8 * height_m at scale * zoom == 1.
  const double k = 0.4 * geometry.height_m * scale * zoom / radius;
  const glm::dmat3 linear = k * view.rotation;
  const glm::dvec3 translation = -(linear * c) + glm::dvec3(0.0, 0.0, -geometry.viewer_distance_m);
  glm::dmat4 m(1.0);
  for (int col = 0; col < 3; ++col) m[col] = glm::dvec4(linear[col], 0.0);
  m[3] = glm::dvec4(translation, 1.0);
  return m;
}

}  // namespace metawall::wall

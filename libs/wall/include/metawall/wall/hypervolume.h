// Hypervolume control (docs/ARCHITECTURE.md "Hypervolume control", after Bajaj et al. 1998 as the
// paper's handheld uses it): the handheld shows one 2-D vector per data dimension, the screen image
// of that axis. For 3-D the 2 x 3 matrix of the X, Y, Z images (rows = screen x, y) is completed to
// the nearest rotation times a uniform scale, which gives the model-view matrix. Pure and
// deterministic: every renderer computes the same matrix from the same snapshot.
#pragma once

#include <glm/mat3x3.hpp>
#include <glm/mat4x4.hpp>
#include <glm/vec3.hpp>
#include <span>

#include "metawall/wall/geometry.h"

namespace metawall::wall {

struct Axis2 {
  double x = 0, y = 0;  // screen image of one data axis, x right, y up

  bool operator==(const Axis2&) const = default;
};

// The view the axes ask for. `rotation` maps model coordinates to eye coordinates (x right, y up,
// z towards the viewer); its column i is where data axis i points, and its first two rows are the
// nearest orthonormal rows to the axis images. `scale` is the uniform scale that goes with it.
struct HypervolumeView {
  glm::dmat3 rotation{1.0};
  double scale = 1.0;
  bool degenerate = false;
};

// Nearest rotation times uniform scale to the 2 x n matrix M of axis images (column i = axes[i]).
// M = U S V^T (SVD); the nearest matrix with orthonormal rows is Q = U V^T = (M M^T)^(-1/2) M, and
// the scale minimising |M - s Q| (Frobenius) is s = (s1 + s2) / 2. The rotation's rows are Q's
// two rows and their cross product, so its determinant is +1 (a projection cannot tell a model
// from its mirror image; a rotation can).
//
// Dimensions: the first three axes are used (X, Y, Z); a missing Z (n = 2, planar data) counts as
// the zero vector, so the model's z stays the eye's z; axes beyond the third are ignored (the
// renderers draw 3-D models; n-D data would be projected to 3-D before it reaches them).
//
// Degenerate input never yields NaN: fewer than 2 axes, a non-finite component among the axes
// used, all-zero axes, or images of rank < 2 (parallel or zero vectors, s2 <= 1e-9 s1) give
// the identity rotation, scale 1 and `degenerate` = true. Any finite non-degenerate input,
// however large or small, is handled without overflow (M is normalised first); a scale that would
// not be a finite positive double is also degenerate.
HypervolumeView hypervolumeView(std::span<const Axis2> axes);

// Model-view matrix for the wall's frustum (eye at the origin looking down -z, wall plane at
// z = -viewer_distance_m, OpenGL eye coordinates, metres): translate the model's `center` to the
// origin, rotate by view.rotation, scale so that a bounding sphere of `radius` model units with
// view.scale * zoom == 1 has a diameter of 0.8 x the wall's physical height, and put it on the
// wall plane: MV = T(0, 0, -viewer_distance_m) * S(k) * R * T(-center) with
// k = 0.4 * height_m * view.scale * zoom / radius.
//
// zoom <= 0 or non-finite reads as 1; likewise view.scale, and `radius` (a bounding sphere of
// radius 1). A non-finite `center` reads as the origin. Precondition: validateGeometry(geometry)
// is ok.
glm::dmat4 modelViewMatrix(const HypervolumeView& view, double zoom, const glm::dvec3& center,
                           double radius, const WallGeometry& geometry);

}  // namespace metawall::wall

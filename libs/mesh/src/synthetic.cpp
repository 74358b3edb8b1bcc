#include "metawall/mesh/synthetic.h"

#include <algorithm>
#include <cmath>
#include <iterator>
#include <numbers>
#include <optional>

#include <fmt/format.h>
#include <glm/geometric.hpp>
#include <glm/vec2.hpp>

#include "metawall/core/log.h"

namespace metawall::mesh {
namespace {

using core::Error;
using core::Result;

// ---------------------------------------------------------------------------------------------
// Scenes: a left fold of CSG operations on signed distance fields (negative inside). The field
// handed to marching cubes is the negated distance, so the solid is where field >= 0.

enum class Shape { kSphere, kEllipsoid, kCapsule, kBox, kCylinderX, kCylinderY, kCylinderZ };
enum class Blend { kUnion, kSmoothUnion, kSubtract };

struct Op {
  Shape shape;
  Blend blend;
  float k;      // smoothing radius of kSmoothUnion
  glm::vec3 a;  // centre, or the first end of a capsule
  glm::vec3 b;  // the second end of a capsule
  glm::vec3 r;  // radius (x) of sphere, capsule, cylinder; radii of an ellipsoid; half extents of
                // a box; half length (y) of a cylinder
};

class Scene {
 public:
  void sphere(glm::vec3 c, float r, float k = 0.0f) {
    add({Shape::kSphere, blendOf(k), k, c, c, glm::vec3(r)});
  }
  void ellipsoid(glm::vec3 c, glm::vec3 r, float k = 0.0f) {
    add({Shape::kEllipsoid, blendOf(k), k, c, c, r});
  }
  void capsule(glm::vec3 a, glm::vec3 b, float r, float k = 0.0f) {
    add({Shape::kCapsule, blendOf(k), k, a, b, glm::vec3(r)});
  }
  // A tube through `points`, one capsule per segment.
  void tube(const std::vector<glm::vec3>& points, float r, float k = 0.0f) {
    for (size_t i = 0; i + 1 < points.size(); ++i) capsule(points[i], points[i + 1], r, k);
  }
  void box(glm::vec3 c, glm::vec3 half, float k = 0.0f) {
    add({Shape::kBox, blendOf(k), k, c, c, half});
  }
  // Cylinder along `axis` (0 x, 1 y, 2 z) of radius r and half length hl.
  void cylinder(int axis, glm::vec3 c, float r, float hl, float k = 0.0f) {
    add({cylinderShape(axis), blendOf(k), k, c, c, glm::vec3(r, hl, 0.0f)});
  }
  void subtractSphere(glm::vec3 c, float r) {
    add({Shape::kSphere, Blend::kSubtract, 0.0f, c, c, glm::vec3(r)});
  }
  void subtractEllipsoid(glm::vec3 c, glm::vec3 r) {
    add({Shape::kEllipsoid, Blend::kSubtract, 0.0f, c, c, r});
  }
  void subtractBox(glm::vec3 c, glm::vec3 half) {
    add({Shape::kBox, Blend::kSubtract, 0.0f, c, c, half});
  }
  void subtractCylinder(int axis, glm::vec3 c, float r, float hl) {
    add({cylinderShape(axis), Blend::kSubtract, 0.0f, c, c, glm::vec3(r, hl, 0.0f)});
  }

  const std::vector<Op>& ops() const { return ops_; }
  // Triangles per unit of bounding-box area at voxel size 1: count ≈ density · area / h², the first
  // guess of the sizing loop (measured: the skeleton is mostly empty space, the engine is not).
  double density = 6.0;

 private:
  static Blend blendOf(float k) { return k > 0.0f ? Blend::kSmoothUnion : Blend::kUnion; }
  static Shape cylinderShape(int axis) {
    return axis == 0 ? Shape::kCylinderX : axis == 1 ? Shape::kCylinderY : Shape::kCylinderZ;
  }
  void add(const Op& op) { ops_.push_back(op); }

  std::vector<Op> ops_;
};

// Axis-aligned box of the solid of one shape (not expanded).
void shapeBounds(const Op& op, glm::vec3& lo, glm::vec3& hi) {
  switch (op.shape) {
    case Shape::kSphere:
    case Shape::kEllipsoid:
    case Shape::kBox:
      lo = op.a - op.r;
      hi = op.a + op.r;
      return;
    case Shape::kCapsule:
      lo = glm::min(op.a, op.b) - op.r.x;
      hi = glm::max(op.a, op.b) + op.r.x;
      return;
    case Shape::kCylinderX:
    case Shape::kCylinderY:
    case Shape::kCylinderZ: {
      const int axis = op.shape == Shape::kCylinderX ? 0 : op.shape == Shape::kCylinderY ? 1 : 2;
      glm::vec3 half(op.r.x);
      half[axis] = op.r.y;
      lo = op.a - half;
      hi = op.a + half;
      return;
    }
  }
}

// ---------------------------------------------------------------------------------------------
// The skeleton: model units are metres, z up, the figure faces -y, feet at z = 0.

void addSkull(Scene& s) {
  const glm::vec3 c(0.0f, 0.01f, 1.62f);
  s.ellipsoid(c, {0.075f, 0.095f, 0.100f});
  s.ellipsoid({0.0f, -0.05f, 1.545f}, {0.052f, 0.045f, 0.045f}, 0.02f);  // face
  s.ellipsoid({0.0f, 0.075f, 1.55f}, {0.045f, 0.03f, 0.035f}, 0.02f);    // occiput
  for (float sx : {-1.0f, 1.0f}) {
    s.ellipsoid({sx * 0.064f, -0.035f, 1.565f}, {0.016f, 0.03f, 0.011f}, 0.01f);  // cheek bones
  }
  // Hollow: the brain case, then eye sockets and the nose opening into it.
  s.subtractEllipsoid(c + glm::vec3(0.0f, 0.005f, 0.008f), {0.064f, 0.083f, 0.086f});
  for (float sx : {-1.0f, 1.0f}) s.subtractSphere({sx * 0.031f, -0.088f, 1.575f}, 0.021f);
  s.subtractEllipsoid({0.0f, -0.095f, 1.54f}, {0.011f, 0.03f, 0.017f});
  // Jaw: a U of tubes from below the ears to the chin, with teeth along the top.
  std::vector<glm::vec3> jaw;
  for (int i = 0; i <= 12; ++i) {
    const float t = static_cast<float>(i) / 12.0f;
    const float ang = std::numbers::pi_v<float> * t;
    jaw.push_back(
        {0.052f * std::cos(ang), 0.01f - 0.085f * std::sin(ang), 1.495f - 0.02f * std::sin(ang)});
  }
  s.tube(jaw, 0.009f, 0.006f);
  for (float sx : {-1.0f, 1.0f})
    s.capsule({sx * 0.052f, 0.01f, 1.495f}, {sx * 0.058f, 0.02f, 1.55f}, 0.008f, 0.006f);
  for (int i = 1; i < 12; ++i) {
    const glm::vec3 p = jaw[static_cast<size_t>(i)];
    s.capsule(p + glm::vec3(0.0f, 0.0f, 0.008f), p + glm::vec3(0.0f, 0.0f, 0.02f), 0.0035f);
  }
}

// The spine's centre line: a gentle S in the sagittal plane.
glm::vec3 spineAt(float z) {
  const float y = 0.035f + 0.018f * std::sin((z - 1.0f) * 11.0f);
  return {0.0f, y, z};
}

void addSpine(Scene& s) {
  // 24 vertebrae from below the skull to the sacrum, growing downwards.
  const float top = 1.455f, bottom = 1.0f;
  const int n = 24;
  for (int i = 0; i < n; ++i) {
    const float t = static_cast<float>(i) / static_cast<float>(n - 1);
    const float pitch = (top - bottom) / static_cast<float>(n);
    const float z = top - pitch * (static_cast<float>(i) + 0.5f);
    const glm::vec3 c = spineAt(z);
    const float rb = 0.011f + 0.013f * t;  // body radius
    const float hb = pitch * 0.34f;        // body half height: discs leave gaps
    s.ellipsoid(c, {rb, rb * 0.8f, hb});
    // The arch behind the body: pedicles, spinous process, transverse processes.
    const glm::vec3 arch = c + glm::vec3(0.0f, rb * 0.8f + 0.012f, 0.0f);
    for (float sx : {-1.0f, 1.0f}) {
      s.capsule(c + glm::vec3(sx * rb * 0.6f, rb * 0.5f, 0.0f),
                arch + glm::vec3(sx * 0.006f, 0.0f, 0.0f), 0.0035f, 0.004f);
      s.capsule(arch + glm::vec3(sx * 0.006f, 0.0f, 0.0f),
                arch + glm::vec3(sx * (0.024f + 0.012f * t), 0.004f, 0.002f), 0.0035f + 0.002f * t,
                0.004f);
    }
    s.capsule(arch, arch + glm::vec3(0.0f, 0.022f + 0.012f * t, -0.012f), 0.004f + 0.002f * t,
              0.004f);
  }
  // Sacrum and coccyx.
  const glm::vec3 sac = spineAt(0.95f);
  s.ellipsoid(sac + glm::vec3(0.0f, 0.005f, 0.0f), {0.045f, 0.02f, 0.06f}, 0.008f);
  s.capsule(sac + glm::vec3(0.0f, 0.01f, -0.05f), sac + glm::vec3(0.0f, 0.0f, -0.09f), 0.007f,
            0.006f);
}

void addRibcage(Scene& s) {
  const float pi = std::numbers::pi_v<float>;
  for (int i = 0; i < 12; ++i) {
    const float t = static_cast<float>(i) / 11.0f;
    const float z0 = 1.395f - 0.0255f * static_cast<float>(i);
    const glm::vec3 root = spineAt(z0);
    const float w =
        0.075f + 0.085f * std::sin(pi * std::min(1.0f, 0.25f + 0.85f * t));          // half width
    const float d = 0.07f + 0.05f * std::sin(pi * std::min(1.0f, 0.2f + 0.7f * t));  // half depth
    const float yc = root.y - d + 0.01f;
    // True ribs reach round to the sternum, false ribs less far, floating ribs stop at the side.
    const float reach = i < 7 ? 0.9f * pi : i < 10 ? 0.78f * pi : 0.55f * pi;
    const float drop = 0.09f + 0.07f * t;
    const float r = 0.0055f + 0.001f * t;
    for (float sx : {-1.0f, 1.0f}) {
      std::vector<glm::vec3> rib;
      const int segs = 14;
      for (int j = 0; j <= segs; ++j) {
        const float phi =
            0.12f + (reach - 0.12f) * static_cast<float>(j) / static_cast<float>(segs);
        const float u = phi / pi;
        rib.push_back({sx * w * std::sin(phi), yc + d * std::cos(phi),
                       z0 - drop * (1.4f * u - 0.4f * u * u)});
      }
      rib.insert(rib.begin(), root + glm::vec3(sx * 0.02f, 0.006f, 0.0f));
      s.tube(rib, r, 0.003f);
    }
  }
  // Sternum.
  s.ellipsoid({0.0f, spineAt(1.25f).y - 0.205f, 1.27f}, {0.02f, 0.008f, 0.095f}, 0.01f);
}

void addShouldersAndArms(Scene& s) {
  for (float sx : {-1.0f, 1.0f}) {
    // Clavicle: an S from the sternum to the shoulder.
    s.tube({{sx * 0.02f, -0.12f, 1.37f},
            {sx * 0.08f, -0.11f, 1.39f},
            {sx * 0.14f, -0.07f, 1.40f},
            {sx * 0.175f, -0.03f, 1.405f}},
           0.0065f, 0.004f);
    // Shoulder blade: a flat plate with a spine.
    s.ellipsoid({sx * 0.11f, 0.1f, 1.30f}, {0.048f, 0.009f, 0.07f}, 0.01f);
    s.capsule({sx * 0.07f, 0.112f, 1.34f}, {sx * 0.17f, 0.05f, 1.39f}, 0.006f, 0.008f);
    // Humerus: head, shaft, condyles.
    const glm::vec3 head(sx * 0.185f, 0.01f, 1.385f);
    const glm::vec3 elbow(sx * 0.205f, 0.025f, 1.10f);
    s.sphere(head, 0.024f);
    s.capsule(head, elbow + glm::vec3(0.0f, 0.0f, 0.02f), 0.0115f, 0.012f);
    s.sphere(elbow + glm::vec3(sx * 0.017f, 0.0f, 0.0f), 0.014f, 0.01f);
    s.sphere(elbow - glm::vec3(sx * 0.015f, 0.0f, 0.0f), 0.013f, 0.01f);
    // Radius and ulna to the wrist.
    const glm::vec3 wrist(sx * 0.22f, -0.005f, 0.84f);
    s.capsule(elbow + glm::vec3(sx * 0.014f, -0.004f, -0.016f),
              wrist + glm::vec3(sx * 0.016f, 0.0f, 0.0f), 0.0072f, 0.008f);
    s.capsule(elbow + glm::vec3(-sx * 0.012f, 0.006f, -0.012f),
              wrist + glm::vec3(-sx * 0.012f, 0.002f, 0.0f), 0.0068f, 0.008f);
    s.sphere(wrist + glm::vec3(sx * 0.017f, 0.0f, 0.0f), 0.011f, 0.006f);
    s.sphere(wrist + glm::vec3(-sx * 0.012f, 0.002f, 0.0f), 0.009f, 0.006f);
    // Hand: carpals, five metacarpals and fingers hanging down.
    const glm::vec3 palm = wrist + glm::vec3(0.0f, 0.0f, -0.025f);
    s.ellipsoid(palm, {0.022f, 0.01f, 0.014f}, 0.006f);
    for (int f = 0; f < 5; ++f) {
      const float off = (static_cast<float>(f) - 2.0f) * 0.0105f;
      const bool thumb = f == 0;
      glm::vec3 p = palm + glm::vec3(sx * off, thumb ? -0.012f : 0.0f, -0.008f);
      glm::vec3 dir = glm::normalize(
          glm::vec3(sx * off * (thumb ? 2.5f : 0.6f), thumb ? -0.5f : -0.05f, -1.0f));
      const float lengths[4] = {0.055f, 0.035f, 0.022f, 0.016f};
      for (int b = thumb ? 1 : 0; b < 4; ++b) {
        const glm::vec3 q = p + dir * lengths[b] * (thumb ? 0.9f : 1.0f);
        s.capsule(p, q, 0.0042f - 0.0004f * static_cast<float>(b), 0.002f);
        s.sphere(q, 0.0052f - 0.0005f * static_cast<float>(b), 0.002f);
        p = q + dir * 0.003f;
        dir = glm::normalize(dir + glm::vec3(0.0f, -0.12f, 0.0f));
      }
    }
  }
}

void addPelvisAndLegs(Scene& s) {
  for (float sx : {-1.0f, 1.0f}) {
    // Hip bone: the iliac wing, the rim, the ring down to the pubis and the ischium.
    s.ellipsoid({sx * 0.095f, 0.03f, 1.0f}, {0.055f, 0.02f, 0.06f}, 0.015f);
    s.tube({{sx * 0.045f, 0.06f, 1.04f},
            {sx * 0.11f, 0.045f, 1.065f},
            {sx * 0.15f, 0.0f, 1.04f},
            {sx * 0.14f, -0.04f, 1.0f}},
           0.008f, 0.01f);
    s.sphere({sx * 0.09f, -0.005f, 0.925f}, 0.03f, 0.015f);  // the socket of the hip joint
    s.tube(
        {{sx * 0.09f, -0.02f, 0.92f}, {sx * 0.06f, -0.07f, 0.885f}, {sx * 0.015f, -0.078f, 0.875f}},
        0.009f, 0.008f);
    s.tube({{sx * 0.09f, 0.0f, 0.91f},
            {sx * 0.075f, 0.01f, 0.855f},
            {sx * 0.04f, -0.04f, 0.85f},
            {sx * 0.02f, -0.07f, 0.865f}},
           0.009f, 0.008f);
    // Femur: head, neck, greater trochanter, shaft, condyles; the knee cap in front.
    const glm::vec3 head(sx * 0.088f, -0.01f, 0.925f);
    const glm::vec3 knee(sx * 0.095f, 0.005f, 0.49f);
    s.sphere(head, 0.024f);
    s.capsule(head, {sx * 0.135f, 0.0f, 0.895f}, 0.014f, 0.008f);
    s.sphere({sx * 0.14f, 0.005f, 0.905f}, 0.018f, 0.01f);
    s.capsule({sx * 0.13f, 0.0f, 0.89f}, knee + glm::vec3(0.0f, 0.0f, 0.03f), 0.0145f, 0.015f);
    s.sphere(knee + glm::vec3(sx * 0.022f, 0.004f, 0.0f), 0.023f, 0.012f);
    s.sphere(knee - glm::vec3(sx * 0.02f, -0.004f, 0.0f), 0.022f, 0.012f);
    s.ellipsoid(knee + glm::vec3(0.0f, -0.04f, 0.005f), {0.02f, 0.009f, 0.024f});
    // Tibia and fibula down to the ankle.
    const glm::vec3 ankle(sx * 0.09f, 0.015f, 0.075f);
    s.ellipsoid(knee + glm::vec3(0.0f, 0.0f, -0.04f), {0.038f, 0.03f, 0.017f}, 0.01f);
    s.capsule(knee + glm::vec3(0.0f, 0.0f, -0.05f), ankle + glm::vec3(0.0f, 0.0f, 0.02f), 0.013f,
              0.015f);
    s.sphere(ankle + glm::vec3(-sx * 0.016f, 0.0f, 0.0f), 0.015f, 0.01f);
    s.capsule(knee + glm::vec3(sx * 0.036f, 0.012f, -0.055f),
              ankle + glm::vec3(sx * 0.027f, 0.012f, -0.005f), 0.006f, 0.005f);
    s.sphere(knee + glm::vec3(sx * 0.036f, 0.012f, -0.055f), 0.01f, 0.006f);
    s.sphere(ankle + glm::vec3(sx * 0.027f, 0.012f, -0.005f), 0.0105f, 0.006f);
    // Foot: heel and ankle bones, five metatarsals and toes pointing forward (-y).
    s.ellipsoid(ankle + glm::vec3(0.0f, 0.01f, -0.04f), {0.022f, 0.045f, 0.022f}, 0.01f);
    s.ellipsoid(ankle + glm::vec3(0.0f, -0.035f, -0.04f), {0.03f, 0.025f, 0.018f}, 0.01f);
    for (int f = 0; f < 5; ++f) {
      const float off = (static_cast<float>(f) - 1.0f) * 0.011f;
      glm::vec3 p = ankle + glm::vec3(-sx * off, -0.06f, -0.045f);
      const glm::vec3 dir = glm::normalize(glm::vec3(-sx * off * 0.5f, -1.0f, -0.35f));
      const float lengths[3] = {0.06f, 0.025f, 0.016f};
      for (int b = 0; b < 3; ++b) {
        const glm::vec3 q = p + dir * lengths[b] * (f == 0 ? 1.1f : 1.0f);
        s.capsule(p, q, (f == 0 ? 0.0065f : 0.0048f) - 0.0005f * static_cast<float>(b), 0.002f);
        s.sphere(q, (f == 0 ? 0.0075f : 0.0058f) - 0.0005f * static_cast<float>(b), 0.002f);
        p = q + glm::vec3(dir.x, dir.y, 0.0f) * 0.003f;
      }
    }
  }
}

Scene makeSkeleton() {
  Scene s;
  s.density = 1.2;
  addSkull(s);
  addSpine(s);
  addRibcage(s);
  addShouldersAndArms(s);
  addPelvisAndLegs(s);
  return s;
}

// ---------------------------------------------------------------------------------------------
// The engine: an air-cooled inline four, about 1 unit long (x), z up.

Scene makeEngine() {
  Scene s;
  s.density = 6.0;
  const int cylinders = 4;
  const float pitch = 0.2f;
  const float x0 = -pitch * 1.5f;
  const float bore = 0.058f, barrel = 0.074f;
  // Crankcase with a sump, bearing bosses and a flange along the bottom.
  s.box({0.0f, 0.0f, -0.12f}, {0.44f, 0.16f, 0.12f}, 0.0f);
  s.box({0.0f, 0.0f, -0.275f}, {0.36f, 0.12f, 0.045f}, 0.02f);
  s.box({0.0f, 0.0f, -0.22f}, {0.47f, 0.2f, 0.014f}, 0.01f);
  for (float sx : {-1.0f, 1.0f}) s.cylinder(0, {sx * 0.445f, 0.0f, -0.12f}, 0.075f, 0.03f, 0.01f);
  // Ribs on the crankcase sides.
  for (int i = 0; i <= 8; ++i) {
    const float x = -0.4f + 0.1f * static_cast<float>(i);
    for (float sy : {-1.0f, 1.0f})
      s.box({x, sy * 0.165f, -0.12f}, {0.008f, 0.012f, 0.095f}, 0.008f);
  }
  // Cylinder barrels with cooling fins, and finned heads.
  for (int c = 0; c < cylinders; ++c) {
    const float x = x0 + pitch * static_cast<float>(c);
    s.cylinder(2, {x, 0.0f, 0.13f}, barrel, 0.13f, 0.01f);
    for (int f = 0; f < 11; ++f) {
      const float z = 0.03f + 0.019f * static_cast<float>(f);
      s.box({x, 0.0f, z}, {0.096f, 0.13f, 0.0035f}, 0.004f);
    }
    s.box({x, 0.0f, 0.29f}, {0.095f, 0.135f, 0.03f}, 0.006f);  // head
    for (int f = 0; f < 5; ++f) {
      const float yf = -0.1f + 0.05f * static_cast<float>(f);
      s.box({x, yf, 0.345f}, {0.09f, 0.005f, 0.025f}, 0.004f);  // head fins
    }
    s.cylinder(1, {x, -0.15f, 0.3f}, 0.022f, 0.03f, 0.006f);  // exhaust port boss
  }
  // Bores through barrel and head, the crankshaft tunnel, a cam tunnel.
  for (int c = 0; c < cylinders; ++c) {
    const float x = x0 + pitch * static_cast<float>(c);
    s.subtractCylinder(2, {x, 0.0f, 0.12f}, bore, 0.2f);
    s.subtractCylinder(1, {x, -0.16f, 0.3f}, 0.013f, 0.05f);  // exhaust port
    for (float sx : {-1.0f, 1.0f}) {
      for (float sy : {-1.0f, 1.0f}) {
        s.subtractCylinder(2, {x + sx * 0.07f, sy * 0.1f, 0.3f}, 0.007f, 0.1f);  // head studs
      }
    }
  }
  s.subtractCylinder(0, {0.0f, 0.0f, -0.12f}, 0.05f, 0.5f);
  s.subtractCylinder(0, {0.0f, 0.09f, -0.04f}, 0.018f, 0.5f);
  // Bolt holes through the flange.
  for (int i = 0; i < 10; ++i) {
    const float x = -0.43f + 0.86f * static_cast<float>(i) / 9.0f;
    for (float sy : {-1.0f, 1.0f}) s.subtractCylinder(2, {x, sy * 0.182f, -0.22f}, 0.008f, 0.03f);
  }
  return s;
}

Result<Scene> sceneByName(std::string_view name) {
  if (name == "skeleton") return makeSkeleton();
  if (name == "engine") return makeEngine();
  std::string names;
  for (const auto& n : syntheticNames()) names += (names.empty() ? "" : ", ") + n;
  return Error(fmt::format("unknown synthetic data set '{}' ({})", name, names));
}

// ---------------------------------------------------------------------------------------------
// The field of a scene on a grid of voxel size h: each operation is rasterized into a slice only
// where it can change the samples that marching cubes interpolates (within a band of a few voxels
// of the surface), so a slice costs the area of the shapes that cross it, not dozens of distance
// evaluations per sample.

// Samples no shape reaches; far below any distance in a scene.
constexpr float kBackground = -1.0e4f;

struct SliceRect {
  int x0, x1, y0, y1;  // inclusive; empty when x0 > x1 or y0 > y1
};

class SceneField final : public ScalarField {
 public:
  // `shift` (in voxels, each component in [0, 1)) moves the grid against the shapes; the sizing
  // search uses it where the count jumps over the target as h changes.
  SceneField(const Scene& scene, float h, glm::vec3 shift = glm::vec3(0.0f))
      : ops_(scene.ops()), h_(h) {
    glm::vec3 lo(1e30f), hi(-1e30f);
    float max_k = 0.0f;
    for (const Op& op : ops_) {
      if (op.blend == Blend::kSubtract) continue;
      glm::vec3 l, u;
      shapeBounds(op, l, u);
      lo = glm::min(lo, l);
      hi = glm::max(hi, u);
      max_k = std::max(max_k, op.k);
    }
    // Two voxels of margin (plus the k/4 a smooth union may bulge) keep the surface off the
    // grid's boundary, so it is closed.
    const float margin = 2.0f * h + 0.25f * max_k;
    lo -= margin;
    hi += margin;
    lo -= shift * h;
    for (int i = 0; i < 3; ++i) dims_[i] = static_cast<int>(std::ceil((hi[i] - lo[i]) / h)) + 1;
    // Anchored at the low corner, so that the grid slides continuously with h (centring it would
    // shift it by half a voxel whenever a dimension changes parity, and the count with it).
    origin_ = lo;
    reach_.resize(ops_.size());
    zrange_.resize(ops_.size());
    for (size_t i = 0; i < ops_.size(); ++i) {
      const Op& op = ops_[i];
      // Samples within 2.5 voxels of the surface are the ones marching cubes interpolates; a
      // smooth union changes the field up to its radius k further out, and its bump of k/4 must
      // stay below the band (see the note in sampleSlice).
      const float band = 2.5f * h + (op.blend == Blend::kSmoothUnion ? 0.25f * op.k : 0.0f);
      reach_[i] = band + (op.blend == Blend::kSmoothUnion ? op.k : 0.0f);
      glm::vec3 l, u;
      shapeBounds(op, l, u);
      zrange_[i] = {
          std::max(0, static_cast<int>(std::ceil((l.z - reach_[i] - origin_.z) / h))),
          std::min(dims_.z - 1, static_cast<int>(std::floor((u.z + reach_[i] - origin_.z) / h)))};
    }
  }

  glm::ivec3 dims() const override { return dims_; }
  glm::vec3 spacing() const override { return glm::vec3(h_); }

  // A note on exactness: an operation is skipped where its distance is beyond its reach. For a
  // sharp union or a subtraction that changes nothing within the band. A smooth union could still
  // add up to k/4 where the running value is already below the band; that value then stays below
  // the band either way, so every sample marching cubes interpolates is exact.
  void sampleSlice(int z, std::span<float> out) const override {
    std::fill(out.begin(), out.end(), kBackground);
    const float pz = origin_.z + static_cast<float>(z) * h_;
    for (size_t i = 0; i < ops_.size(); ++i) {
      if (z < zrange_[i].first || z > zrange_[i].second) continue;
      const Op& op = ops_[i];
      const SliceRect rc = sliceRect(op, reach_[i], pz);
      if (rc.x0 > rc.x1 || rc.y0 > rc.y1) continue;
      rasterize(op, rc, pz, out.data());
    }
  }

 private:
  // Voxels of slice pz that lie within `reach` of the shape (conservatively).
  SliceRect sliceRect(const Op& op, float reach, float pz) const {
    glm::vec2 lo, hi;
    switch (op.shape) {
      case Shape::kSphere:
      case Shape::kEllipsoid: {
        const glm::vec3 r = op.r + reach;
        const float dz = (pz - op.a.z) / r.z;
        if (std::abs(dz) >= 1.0f) return {1, 0, 1, 0};
        const float s = std::sqrt(1.0f - dz * dz);
        lo = glm::vec2(op.a) - glm::vec2(r) * s;
        hi = glm::vec2(op.a) + glm::vec2(r) * s;
        break;
      }
      case Shape::kCapsule: {
        const float r = op.r.x + reach;
        // The part of the segment within r of the plane, widened by r.
        float t0 = 0.0f, t1 = 1.0f;
        const float dz = op.b.z - op.a.z;
        if (std::abs(dz) > 1e-9f) {
          float ta = (pz - r - op.a.z) / dz, tb = (pz + r - op.a.z) / dz;
          if (ta > tb) std::swap(ta, tb);
          t0 = std::max(t0, ta);
          t1 = std::min(t1, tb);
          if (t0 > t1) return {1, 0, 1, 0};
        } else if (std::abs(pz - op.a.z) >= r) {
          return {1, 0, 1, 0};
        }
        const glm::vec3 p0 = op.a + (op.b - op.a) * t0, p1 = op.a + (op.b - op.a) * t1;
        lo = glm::min(glm::vec2(p0), glm::vec2(p1)) - r;
        hi = glm::max(glm::vec2(p0), glm::vec2(p1)) + r;
        break;
      }
      case Shape::kBox:
      case Shape::kCylinderZ: {
        glm::vec3 half = op.shape == Shape::kBox ? op.r : glm::vec3(op.r.x, op.r.x, op.r.y);
        half += reach;
        if (std::abs(pz - op.a.z) >= half.z) return {1, 0, 1, 0};
        lo = glm::vec2(op.a) - glm::vec2(half);
        hi = glm::vec2(op.a) + glm::vec2(half);
        break;
      }
      case Shape::kCylinderX:
      case Shape::kCylinderY: {
        const float r = op.r.x + reach, hl = op.r.y + reach;
        const float dz = pz - op.a.z;
        if (std::abs(dz) >= r) return {1, 0, 1, 0};
        const float w = std::sqrt(r * r - dz * dz);
        const glm::vec2 half = op.shape == Shape::kCylinderX ? glm::vec2(hl, w) : glm::vec2(w, hl);
        lo = glm::vec2(op.a) - half;
        hi = glm::vec2(op.a) + half;
        break;
      }
    }
    SliceRect rc;
    rc.x0 = std::max(0, static_cast<int>(std::ceil((lo.x - origin_.x) / h_)));
    rc.x1 = std::min(dims_.x - 1, static_cast<int>(std::floor((hi.x - origin_.x) / h_)));
    rc.y0 = std::max(0, static_cast<int>(std::ceil((lo.y - origin_.y) / h_)));
    rc.y1 = std::min(dims_.y - 1, static_cast<int>(std::floor((hi.y - origin_.y) / h_)));
    return rc;
  }

  template <class Distance>
  void blendRect(const Op& op, const SliceRect& rc, float* out, Distance dist) const {
    const int nx = dims_.x;
    const float h = h_, ox = origin_.x, oy = origin_.y;
    const float k = op.k, inv4k = op.k > 0.0f ? 0.25f / op.k : 0.0f;
    for (int y = rc.y0; y <= rc.y1; ++y) {
      const float py = oy + static_cast<float>(y) * h;
      float* row = out + static_cast<size_t>(y) * static_cast<size_t>(nx);
      switch (op.blend) {
        case Blend::kUnion:
          for (int x = rc.x0; x <= rc.x1; ++x) {
            const float g = -dist(ox + static_cast<float>(x) * h, py);
            row[x] = row[x] > g ? row[x] : g;
          }
          break;
        case Blend::kSmoothUnion:
          for (int x = rc.x0; x <= rc.x1; ++x) {
            const float g = -dist(ox + static_cast<float>(x) * h, py);
            const float f = row[x];
            const float m = f > g ? f : g;
            const float diff = f > g ? f - g : g - f;
            const float w = k - diff > 0.0f ? k - diff : 0.0f;
            row[x] = m + w * w * inv4k;
          }
          break;
        case Blend::kSubtract:
          for (int x = rc.x0; x <= rc.x1; ++x) {
            const float d = dist(ox + static_cast<float>(x) * h, py);
            row[x] = row[x] < d ? row[x] : d;
          }
          break;
      }
    }
  }

  void rasterize(const Op& op, const SliceRect& rc, float pz, float* out) const {
    switch (op.shape) {
      case Shape::kSphere: {
        const float cx = op.a.x, cy = op.a.y, dz2 = (pz - op.a.z) * (pz - op.a.z), r = op.r.x;
        blendRect(op, rc, out, [=](float px, float py) {
          const float dx = px - cx, dy = py - cy;
          return std::sqrt(dx * dx + dy * dy + dz2) - r;
        });
        return;
      }
      case Shape::kEllipsoid: {
        // Inigo Quilez's bound: k0 (k0 - 1) / k1 with k0 = |p / r|, k1 = |p / r²|.
        const float cx = op.a.x, cy = op.a.y, dz = pz - op.a.z;
        const float ix = 1.0f / op.r.x, iy = 1.0f / op.r.y, iz = 1.0f / op.r.z;
        const float z1 = dz * iz, z2 = dz * iz * iz;
        blendRect(op, rc, out, [=](float px, float py) {
          const float dx = px - cx, dy = py - cy;
          const float ax = dx * ix, ay = dy * iy, bx = dx * ix * ix, by = dy * iy * iy;
          const float k0 = std::sqrt(ax * ax + ay * ay + z1 * z1);
          const float k1 = std::sqrt(bx * bx + by * by + z2 * z2);
          return k0 * (k0 - 1.0f) / (k1 > 1e-12f ? k1 : 1e-12f);
        });
        return;
      }
      case Shape::kCapsule: {
        const glm::vec3 ba = op.b - op.a;
        const float bb = glm::dot(ba, ba);
        const float inv_bb = bb > 0.0f ? 1.0f / bb : 0.0f;
        const float ax = op.a.x, ay = op.a.y, paz = pz - op.a.z, r = op.r.x;
        const float bax = ba.x, bay = ba.y, baz = ba.z;
        blendRect(op, rc, out, [=](float px, float py) {
          const float pax = px - ax, pay = py - ay;
          float t = (pax * bax + pay * bay + paz * baz) * inv_bb;
          t = t < 0.0f ? 0.0f : (t > 1.0f ? 1.0f : t);
          const float qx = pax - bax * t, qy = pay - bay * t, qz = paz - baz * t;
          return std::sqrt(qx * qx + qy * qy + qz * qz) - r;
        });
        return;
      }
      case Shape::kBox: {
        const float cx = op.a.x, cy = op.a.y, hx = op.r.x, hy = op.r.y;
        const float qz = std::abs(pz - op.a.z) - op.r.z;
        const float oz = qz > 0.0f ? qz : 0.0f;
        blendRect(op, rc, out, [=](float px, float py) {
          const float qx = std::abs(px - cx) - hx, qy = std::abs(py - cy) - hy;
          const float ox = qx > 0.0f ? qx : 0.0f, oy = qy > 0.0f ? qy : 0.0f;
          const float m = qx > qy ? (qx > qz ? qx : qz) : (qy > qz ? qy : qz);
          return std::sqrt(ox * ox + oy * oy + oz * oz) + (m < 0.0f ? m : 0.0f);
        });
        return;
      }
      case Shape::kCylinderX:
      case Shape::kCylinderY:
      case Shape::kCylinderZ: {
        const float cx = op.a.x, cy = op.a.y, dz = pz - op.a.z, r = op.r.x, hl = op.r.y;
        const Shape shape = op.shape;
        // Radial distance and distance along the axis, then the usual capped-cylinder combination.
        auto capped = [=](float radial, float axial) {
          const float qa = radial - r, qb = axial - hl;
          const float oa = qa > 0.0f ? qa : 0.0f, ob = qb > 0.0f ? qb : 0.0f;
          const float m = qa > qb ? qa : qb;
          return std::sqrt(oa * oa + ob * ob) + (m < 0.0f ? m : 0.0f);
        };
        if (shape == Shape::kCylinderZ) {
          const float axial = std::abs(dz);
          blendRect(op, rc, out, [=](float px, float py) {
            const float dx = px - cx, dy = py - cy;
            return capped(std::sqrt(dx * dx + dy * dy), axial);
          });
        } else if (shape == Shape::kCylinderX) {
          blendRect(op, rc, out, [=](float px, float py) {
            const float dy = py - cy;
            return capped(std::sqrt(dy * dy + dz * dz), std::abs(px - cx));
          });
        } else {
          blendRect(op, rc, out, [=](float px, float py) {
            const float dx = px - cx;
            return capped(std::sqrt(dx * dx + dz * dz), std::abs(py - cy));
          });
        }
        return;
      }
    }
  }

  const std::vector<Op>& ops_;
  float h_;
  glm::ivec3 dims_{0};
  glm::vec3 origin_{0.0f};
  std::vector<float> reach_;
  std::vector<std::pair<int, int>> zrange_;
};

// Surface area of the scene's bounding box.
double boundsArea(const Scene& scene) {
  glm::vec3 lo(1e30f), hi(-1e30f);
  for (const Op& op : scene.ops()) {
    if (op.blend == Blend::kSubtract) continue;
    glm::vec3 l, u;
    shapeBounds(op, l, u);
    lo = glm::min(lo, l);
    hi = glm::max(hi, u);
  }
  const glm::dvec3 e(hi - lo);
  return 2.0 * (e.x * e.y + e.y * e.z + e.z * e.x);
}

}  // namespace

std::vector<std::string> syntheticNames() {
  return {"engine", "skeleton"};
}

Result<TriangleMesh> makeSynthetic(std::string_view name, uint64_t triangles, unsigned threads,
                                   ProgressFn progress) {
  auto scene = sceneByName(name);
  if (!scene) return scene.error();
  if (triangles < kMinSyntheticTriangles || triangles > kMaxSyntheticTriangles) {
    return Error(fmt::format("triangle count {} is outside {}..{}", triangles,
                             kMinSyntheticTriangles, kMaxSyntheticTriangles));
  }
  const double target = static_cast<double>(triangles);
  // Triangles ≈ c / h^e with e ≈ 2. Start from a guess of c; for a large target, first measure at
  // about a tenth of it (cheap, yet fine enough that the shape is resolved); then aim at the
  // target, fitting c and e to the last two measurements, or interpolating between the closest
  // measurements below and above the target once there are both (small surfaces count noisily).
  struct Sample {
    double h;
    double count;
  };
  std::vector<Sample> samples;
  std::optional<Sample> below, above;  // closest under / over the target so far
  double reported = 0.0;
  auto report = [&](double f) {
    if (progress && f > reported) {
      reported = f;
      progress(f);
    }
  };
  // Extraction time grows with the target; small ones can afford a longer search.
  const int max_extractions = target <= 2e6 ? 24 : 5;
  constexpr glm::vec3 kShifts[] = {
      {0.0f, 0.0f, 0.0f}, {0.5f, 0.5f, 0.5f}, {0.25f, 0.75f, 0.5f}, {0.75f, 0.25f, 0.25f}};
  size_t shift_index = 0;
  TriangleMesh best;
  double best_error = 1e300;
  for (int pass = 0; pass < max_extractions; ++pass) {
    const bool probe = pass == 0 && target > 200'000.0;
    const double want = probe ? target / 10.0 : target;
    double h;
    if (below && above) {
      const double e = std::log(below->count / above->count) / std::log(above->h / below->h);
      h = std::isfinite(e) && e > 0.5 ? above->h * std::pow(above->count / target, 1.0 / e)
                                      : std::sqrt(below->h * above->h);
      // Stay inside the bracket, away from its ends (noise can make the bracket inverted; then
      // any h between the two is as good a try as another).
      const double lo_h = std::min(above->h, below->h), hi_h = std::max(above->h, below->h);
      if (!(h > lo_h + 0.1 * (hi_h - lo_h) && h < hi_h - 0.1 * (hi_h - lo_h))) {
        h = std::sqrt(lo_h * hi_h);
      }
    } else if (samples.size() >= 2) {
      const Sample& s0 = samples[samples.size() - 2];
      const Sample& s1 = samples.back();
      double e = std::log(s0.count / s1.count) / std::log(s1.h / s0.h);
      e = std::isfinite(e) ? std::clamp(e, 1.2, 3.0) : 2.0;
      h = s1.h * std::pow(s1.count / want, 1.0 / e);
    } else if (samples.size() == 1) {
      h = samples[0].h * std::sqrt(samples[0].count / want);
    } else {
      h = std::sqrt(scene->density * boundsArea(*scene) / want);
    }
    // A bracket narrower than this is a jump in the count, not a slope: move the grid instead.
    if (below && above && std::abs(below->h - above->h) < 5e-3 * h) {
      ++shift_index;
      below.reset();
      above.reset();
    }
    const glm::vec3 shift = kShifts[shift_index % std::size(kShifts)];
    SceneField field(*scene, static_cast<float>(h), shift);
    const double lo = probe ? 0.0 : reported;
    const double hi = probe ? 0.1 : std::max(reported, 0.1) + 0.9 * (1.0 - std::max(reported, 0.1));
    auto mesh = extractIsosurface(field, 0.0f, threads,
                                  [&](double f) { report(lo + (hi - lo) * f * 0.999); });
    if (!mesh) return mesh.error().context(fmt::format("synthetic {}", name));
    const double count = static_cast<double>(mesh->triangleCount());
    MW_DEBUG("synthetic {}: voxel {:.6f}, grid {}x{}x{}: {} triangles (target {})", name, h,
             field.dims().x, field.dims().y, field.dims().z, mesh->triangleCount(), triangles);
    samples.push_back({h, count});
    if (!probe) {
      // The bracket in h: the count falls as h grows, up to noise at coarse resolutions, so the
      // smallest h that gave too few triangles and the largest that gave enough.
      if (count < target && (!below || h < below->h)) below = Sample{h, count};
      if (count >= target && (!above || h > above->h)) above = Sample{h, count};
    }
    const double err = std::abs(count - target) / target;
    if (!probe && err < best_error) {
      best_error = err;
      best = std::move(*mesh);
    }
    if (!probe && err <= 0.05) break;
  }
  if (best_error > 0.05) {
    return Error(
        fmt::format("synthetic {}: could not size the surface to {} triangles ±5% (closest {})",
                    name, triangles, best.triangleCount()));
  }
  report(1.0);
  return best;
}

}  // namespace metawall::mesh

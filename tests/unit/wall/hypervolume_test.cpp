#include "metawall/wall/hypervolume.h"

#include <gtest/gtest.h>

#include <cmath>
#include <glm/geometric.hpp>
#include <glm/gtc/matrix_transform.hpp>
#include <limits>
#include <numbers>
#include <random>
#include <vector>

#include "test_walls.h"

namespace metawall::wall {
namespace {

constexpr double kPi = std::numbers::pi;
constexpr double kInf = std::numeric_limits<double>::infinity();
constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

// The handheld's picture of a model turned by `rotation` at `scale`: each axis's screen image is
// the x, y of its rotated direction.
std::vector<Axis2> imagesOf(const glm::dmat3& rotation, double scale = 1.0) {
  std::vector<Axis2> axes;
  for (int i = 0; i < 3; ++i) axes.push_back({scale * rotation[i][0], scale * rotation[i][1]});
  return axes;
}

glm::dmat3 rotationAbout(const glm::dvec3& axis, double angle) {
  return glm::dmat3(glm::rotate(glm::dmat4(1.0), angle, axis));
}

void expectNear(const glm::dmat3& actual, const glm::dmat3& expected, double tolerance) {
  for (int c = 0; c < 3; ++c) {
    for (int r = 0; r < 3; ++r) {
      EXPECT_NEAR(actual[c][r], expected[c][r], tolerance) << "column " << c << " row " << r;
    }
  }
}

void expectRotation(const glm::dmat3& m) {
  const glm::dmat3 should_be_identity = glm::transpose(m) * m;
  expectNear(should_be_identity, glm::dmat3(1.0), 1e-12);
  EXPECT_NEAR(glm::determinant(m), 1.0, 1e-12);
}

void expectFiniteIdentityFallback(const HypervolumeView& view) {
  EXPECT_TRUE(view.degenerate);
  EXPECT_EQ(view.scale, 1.0);
  expectNear(view.rotation, glm::dmat3(1.0), 0.0);
}

TEST(Hypervolume, IdentityAxesGiveIdentityAtScaleOne) {
  const std::vector<Axis2> axes{{1, 0}, {0, 1}, {0, 0}};
  const HypervolumeView view = hypervolumeView(axes);
  EXPECT_FALSE(view.degenerate);
  EXPECT_NEAR(view.scale, 1.0, 1e-15);
  expectNear(view.rotation, glm::dmat3(1.0), 1e-15);
}

TEST(Hypervolume, RecoversQuarterTurnsAboutEachAxis) {
  for (const glm::dvec3 axis : {glm::dvec3(1, 0, 0), glm::dvec3(0, 1, 0), glm::dvec3(0, 0, 1)}) {
    for (const double angle : {kPi / 2, -kPi / 2, kPi}) {
      SCOPED_TRACE(::testing::Message()
                   << "axis " << axis.x << axis.y << axis.z << " angle " << angle);
      const glm::dmat3 rotation = rotationAbout(axis, angle);
      const HypervolumeView view = hypervolumeView(imagesOf(rotation));
      EXPECT_FALSE(view.degenerate);
      EXPECT_NEAR(view.scale, 1.0, 1e-12);
      expectNear(view.rotation, rotation, 1e-12);
    }
  }
}

TEST(Hypervolume, QuarterTurnAboutYSendsXAxisIntoTheScreen) {
  // After 90 degrees about y, the data's X axis points away from the viewer (-z): it shows as a
  // point, while Z lies along the screen's x.
  const std::vector<Axis2> axes{{0, 0}, {0, 1}, {1, 0}};
  const HypervolumeView view = hypervolumeView(axes);
  ASSERT_FALSE(view.degenerate);
  EXPECT_NEAR(view.rotation[0][2], -1.0, 1e-12);  // X -> -z
  EXPECT_NEAR(view.rotation[2][0], 1.0, 1e-12);   // Z -> +x
}

TEST(Hypervolume, RecoversArbitraryRotationFromItsProjection) {
  const glm::dmat3 rotation = rotationAbout(glm::normalize(glm::dvec3(0.3, -0.7, 0.45)), 2.1);
  const HypervolumeView view = hypervolumeView(imagesOf(rotation));
  EXPECT_FALSE(view.degenerate);
  EXPECT_NEAR(view.scale, 1.0, 1e-12);
  expectNear(view.rotation, rotation, 1e-12);
  expectRotation(view.rotation);
}

TEST(Hypervolume, ScaledAxesGiveThatScale) {
  const glm::dmat3 rotation = rotationAbout(glm::normalize(glm::dvec3(1, 2, 3)), 0.8);
  for (const double scale : {0.25, 1.0, 3.5, 1e-200, 1e200}) {
    SCOPED_TRACE(scale);
    const HypervolumeView view = hypervolumeView(imagesOf(rotation, scale));
    EXPECT_FALSE(view.degenerate);
    EXPECT_NEAR(view.scale / scale, 1.0, 1e-12);
    expectNear(view.rotation, rotation, 1e-12);
  }
}

TEST(Hypervolume, NoisyAxesGiveTheNearestRotation) {
  std::mt19937 random(7);
  std::normal_distribution<double> noise(0.0, 0.02);
  const glm::dmat3 rotation = rotationAbout(glm::normalize(glm::dvec3(-0.2, 0.9, 0.4)), 1.3);
  for (int trial = 0; trial < 100; ++trial) {
    std::vector<Axis2> axes = imagesOf(rotation, 2.0);
    for (Axis2& a : axes) {
      a.x += noise(random);
      a.y += noise(random);
    }
    const HypervolumeView view = hypervolumeView(axes);
    ASSERT_FALSE(view.degenerate);
    expectRotation(view.rotation);
    EXPECT_NEAR(view.scale, 2.0, 0.1);
    expectNear(view.rotation, rotation, 0.1);
    // Nearest: no rotation nearby fits the images better. Perturb the answer slightly and check
    // that the residual |M - s Q| only grows.
    const auto residual = [&](const glm::dmat3& r, double s) {
      double sum = 0;
      for (int i = 0; i < 3; ++i) {
        sum += std::pow(axes[i].x - s * r[i][0], 2) + std::pow(axes[i].y - s * r[i][1], 2);
      }
      return sum;
    };
    const double best = residual(view.rotation, view.scale);
    for (const glm::dvec3 axis : {glm::dvec3(1, 0, 0), glm::dvec3(0, 1, 0), glm::dvec3(0, 0, 1)}) {
      for (const double angle : {-1e-3, 1e-3}) {
        EXPECT_GE(residual(rotationAbout(axis, angle) * view.rotation, view.scale), best);
      }
    }
    EXPECT_GE(residual(view.rotation, view.scale * 1.001), best);
    EXPECT_GE(residual(view.rotation, view.scale * 0.999), best);
  }
}

TEST(Hypervolume, ResultIsAlwaysAProperRotation) {
  // A mirrored picture (X and Y swapped) has no rotation that shows it exactly; the answer is
  // still a rotation (determinant +1), not a reflection.
  const std::vector<Axis2> mirrored{{0, 1}, {1, 0}, {0, 0}};
  const HypervolumeView view = hypervolumeView(mirrored);
  EXPECT_FALSE(view.degenerate);
  expectRotation(view.rotation);
}

TEST(Hypervolume, ZeroAxesFallBackToIdentity) {
  expectFiniteIdentityFallback(hypervolumeView(std::vector<Axis2>{{0, 0}, {0, 0}, {0, 0}}));
}

TEST(Hypervolume, ParallelAxesFallBackToIdentity) {
  expectFiniteIdentityFallback(hypervolumeView(std::vector<Axis2>{{1, 1}, {2, 2}, {-0.5, -0.5}}));
  expectFiniteIdentityFallback(hypervolumeView(std::vector<Axis2>{{1, 0}, {0, 0}, {0, 0}}));
  expectFiniteIdentityFallback(hypervolumeView(std::vector<Axis2>{{0, 0}, {0, 0}, {0, 3}}));
}

TEST(Hypervolume, NonFiniteAxesFallBackToIdentity) {
  for (const double bad : {kNaN, kInf, -kInf}) {
    expectFiniteIdentityFallback(hypervolumeView(std::vector<Axis2>{{bad, 0}, {0, 1}, {0, 0}}));
    expectFiniteIdentityFallback(hypervolumeView(std::vector<Axis2>{{1, 0}, {0, 1}, {0, bad}}));
  }
}

TEST(Hypervolume, HugeFiniteAxesDoNotOverflow) {
  const double big = std::numeric_limits<double>::max();
  const HypervolumeView view = hypervolumeView(std::vector<Axis2>{{big, 0}, {0, big}, {0, 0}});
  // The scale, about 1.8e308, is still a double; the rotation is the identity.
  EXPECT_FALSE(view.degenerate);
  EXPECT_TRUE(std::isfinite(view.scale));
  expectNear(view.rotation, glm::dmat3(1.0), 1e-12);
  const HypervolumeView beyond =
      hypervolumeView(std::vector<Axis2>{{big, big}, {-big, big}, {0, 0}});  // scale overflows
  expectFiniteIdentityFallback(beyond);
}

TEST(Hypervolume, FewerThanTwoAxesFallBackToIdentity) {
  expectFiniteIdentityFallback(hypervolumeView({}));
  expectFiniteIdentityFallback(hypervolumeView(std::vector<Axis2>{{1, 0}}));
}

TEST(Hypervolume, TwoAxesTurnPlanarDataInTheScreenPlane) {
  const double angle = 0.6;
  const std::vector<Axis2> axes{{std::cos(angle), std::sin(angle)},
                                {-std::sin(angle), std::cos(angle)}};
  const HypervolumeView view = hypervolumeView(axes);
  EXPECT_FALSE(view.degenerate);
  EXPECT_NEAR(view.scale, 1.0, 1e-12);
  expectNear(view.rotation, rotationAbout({0, 0, 1}, angle), 1e-12);
}

TEST(Hypervolume, AxesBeyondTheThirdAreIgnored) {
  const glm::dmat3 rotation = rotationAbout(glm::normalize(glm::dvec3(1, 1, 0)), 0.5);
  std::vector<Axis2> axes = imagesOf(rotation);
  axes.push_back({kNaN, 5});
  axes.push_back({100, -100});
  const HypervolumeView view = hypervolumeView(axes);
  EXPECT_FALSE(view.degenerate);
  expectNear(view.rotation, rotation, 1e-12);
}

TEST(Hypervolume, NeverNaNOnRandomInput) {
  std::mt19937 random(11);
  std::uniform_real_distribution<double> value(-1, 1);
  std::uniform_int_distribution<int> pick(0, 9);
  const double specials[] = {0.0, 1e-300, -1e-300, 1e300, kNaN, kInf};
  for (int trial = 0; trial < 20000; ++trial) {
    std::vector<Axis2> axes(static_cast<size_t>(pick(random) % 5));
    for (Axis2& a : axes) {
      const int choice = pick(random);
      a.x = choice < 6 && pick(random) == 0 ? specials[choice] : value(random);
      a.y = pick(random) == 0 ? 0.0 : value(random);
    }
    const HypervolumeView view = hypervolumeView(axes);
    ASSERT_TRUE(std::isfinite(view.scale));
    ASSERT_GT(view.scale, 0);
    for (int c = 0; c < 3; ++c) {
      for (int r = 0; r < 3; ++r) ASSERT_TRUE(std::isfinite(view.rotation[c][r]));
    }
    if (!view.degenerate) expectRotation(view.rotation);
  }
}

TEST(ModelViewMatrix, PutsTheCentreOnTheWallPlane) {
  const WallGeometry wall = testing::paperWall();
  const glm::dvec3 center(5, -3, 12);
  const glm::dmat4 mv = modelViewMatrix(HypervolumeView{}, 1.0, center, 2.0, wall);
  const glm::dvec4 eye = mv * glm::dvec4(center, 1.0);
  EXPECT_NEAR(eye.x, 0.0, 1e-12);
  EXPECT_NEAR(eye.y, 0.0, 1e-12);
  EXPECT_NEAR(eye.z, -wall.viewer_distance_m, 1e-12);
  EXPECT_EQ(eye.w, 1.0);
}

TEST(ModelViewMatrix, BoundingSphereSpansFourFifthsOfTheWallHeight) {
  const WallGeometry wall = testing::paperWall();
  const glm::dvec3 center(1, 2, 3);
  const double radius = 10.0;
  const glm::dmat4 mv = modelViewMatrix(HypervolumeView{}, 1.0, center, radius, wall);
  const glm::dvec4 top = mv * glm::dvec4(center + glm::dvec3(0, radius, 0), 1.0);
  const glm::dvec4 bottom = mv * glm::dvec4(center - glm::dvec3(0, radius, 0), 1.0);
  EXPECT_NEAR(top.y - bottom.y, 0.8 * wall.height_m, 1e-12);
}

TEST(ModelViewMatrix, ScaleAndZoomMultiplyTheSize) {
  const WallGeometry wall = testing::bezelWall();
  HypervolumeView view;
  view.scale = 1.5;
  const glm::dmat4 mv = modelViewMatrix(view, 2.0, glm::dvec3(0), 1.0, wall);
  const glm::dvec4 top = mv * glm::dvec4(0, 1, 0, 1);
  EXPECT_NEAR(top.y, 0.4 * wall.height_m * 3.0, 1e-12);
}

TEST(ModelViewMatrix, RotatesAboutTheModelCentre) {
  const WallGeometry wall = testing::singleTile();
  HypervolumeView view;
  view.rotation = rotationAbout({0, 0, 1}, kPi / 2);  // data X shows as screen up
  const glm::dvec3 center(10, 0, 0);
  const glm::dmat4 mv = modelViewMatrix(view, 1.0, center, 1.0, wall);
  const glm::dvec4 tip = mv * glm::dvec4(center + glm::dvec3(1, 0, 0), 1.0);
  const double k = 0.4 * wall.height_m;
  EXPECT_NEAR(tip.x, 0.0, 1e-12);
  EXPECT_NEAR(tip.y, k, 1e-12);
  EXPECT_NEAR(tip.z, -wall.viewer_distance_m, 1e-12);
}

TEST(ModelViewMatrix, BadZoomRadiusAndCentreReadAsDefaults) {
  const WallGeometry wall = testing::paperWall();
  const glm::dmat4 reference = modelViewMatrix(HypervolumeView{}, 1.0, glm::dvec3(0), 1.0, wall);
  for (const double bad : {0.0, -2.0, kNaN, kInf}) {
    HypervolumeView view;
    view.scale = bad;
    const glm::dmat4 mv = modelViewMatrix(view, bad, glm::dvec3(kNaN, 0, 0), bad, wall);
    for (int c = 0; c < 4; ++c) {
      for (int r = 0; r < 4; ++r) EXPECT_EQ(mv[c][r], reference[c][r]);
    }
  }
}

}  // namespace
}  // namespace metawall::wall

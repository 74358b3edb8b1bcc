#include "metawall/wall/acuity.h"

#include <gtest/gtest.h>

#include "test_walls.h"

namespace metawall::wall {
namespace {

TEST(Acuity, IsFullAtAndInsideTheFovea) {
  const AcuityModel a = AcuityModel::coren();
  EXPECT_EQ(a.relativeAcuity(0.0), 1.0);
  EXPECT_EQ(a.relativeAcuity(-5.0), 1.0);
}

TEST(Acuity, HalvesAtE2) {
  for (const AcuityModel& a : {AcuityModel::coren(), AcuityModel::guenter2012()})
    EXPECT_DOUBLE_EQ(a.relativeAcuity(a.e2_deg), 0.5);
}

TEST(Acuity, CorenDropsAboutEightyPercentByTenDegrees) {
  const AcuityModel a = AcuityModel::coren();
  EXPECT_EQ(a.e2_deg, 2.3);
  EXPECT_NEAR(a.relativeAcuity(10.0), 0.19, 0.005);
  EXPECT_NEAR(1.0 - a.relativeAcuity(10.0), 0.8, 0.02);
}

TEST(Acuity, DefaultIsCoren) {
  EXPECT_EQ(AcuityModel{}.e2_deg, AcuityModel::coren().e2_deg);
}

TEST(Acuity, Guenter2012E2IsOmega0OverSlope) {
  EXPECT_DOUBLE_EQ(AcuityModel::guenter2012().e2_deg, (1.0 / 48.0) / 0.022);
  EXPECT_LT(AcuityModel::guenter2012().relativeAcuity(10.0),
            AcuityModel::coren().relativeAcuity(10.0));
}

TEST(Acuity, DecreasesWithEccentricityAndStaysPositive) {
  const AcuityModel a = AcuityModel::coren();
  double previous = 1.0;
  for (double e = 0.5; e <= 90.0; e += 0.5) {
    const double v = a.relativeAcuity(e);
    EXPECT_LT(v, previous);
    EXPECT_GT(v, 0.0);
    previous = v;
  }
}

TEST(Eccentricity, IsTheVisualAngleFromTheWallCentre) {
  const WallGeometry g = testing::paperWall();  // viewer at 2 m
  EXPECT_EQ(eccentricityDeg(g, 0, 0), 0.0);
  EXPECT_NEAR(eccentricityDeg(g, 2.0, 0), 45.0, 1e-12);
  EXPECT_NEAR(eccentricityDeg(g, 0, -2.0), 45.0, 1e-12);
  // 3-4-5: a point 2.5 m away on a diagonal.
  EXPECT_NEAR(eccentricityDeg(g, 1.5, 2.0), eccentricityDeg(g, 2.5, 0), 1e-12);
  EXPECT_NEAR(eccentricityDeg(g, -1.5, 2.0), eccentricityDeg(g, 1.5, -2.0), 1e-12);
}

}  // namespace
}  // namespace metawall::wall

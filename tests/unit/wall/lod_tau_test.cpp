// Tests of the per-level error thresholds of the cluster LOD cut (lod_tau.h).
#include "metawall/wall/lod_tau.h"

#include <cmath>
#include <vector>

#include <gtest/gtest.h>

namespace metawall::wall {
namespace {

TEST(LevelTaus, TheFoveaDrawsAtItsOwnTau) {
  const std::vector<double> f{1.0};
  const std::vector<int> s{1};
  EXPECT_DOUBLE_EQ(levelTausPx(f, s, 0.5).at(0), 0.5);
}

TEST(LevelTaus, ALevelOfFractionFDrawsFTimesTheFoveasDensity) {
  // The paper's 100/20/10% at scales 1/2/4: in wall pixels tau grows as 1/sqrt(f), so the
  // density (1/tau^2) is f of the fovea's; in the level's own pixels that is divided by s.
  const std::vector<double> f{1.0, 0.2, 0.1};
  const std::vector<int> s{1, 2, 4};
  const auto tau = levelTausPx(f, s, 0.5);
  ASSERT_EQ(tau.size(), 3u);
  for (size_t k = 0; k < 3; ++k) {
    const double wall_tau = tau[k] * s[k];
    EXPECT_NEAR(std::pow(0.5 / wall_tau, 2), f[k], 1e-12) << "level " << k;
  }
}

TEST(LevelTaus, ScalesWithTheFoveasTau) {
  const std::vector<double> f{1.0, 0.25};
  const std::vector<int> s{1, 2};
  const auto a = levelTausPx(f, s, 0.5), b = levelTausPx(f, s, 1.0);
  EXPECT_DOUBLE_EQ(b[1], 2 * a[1]);
  EXPECT_DOUBLE_EQ(a[1], 0.5);  // s^2 = 1/f: the level's own pixels carry the whole reduction
}

}  // namespace
}  // namespace metawall::wall

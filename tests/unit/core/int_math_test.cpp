#include "metawall/core/int_math.h"

#include <gtest/gtest.h>

#include <cmath>
#include <cstdint>

namespace metawall::core {
namespace {

TEST(IntMath, RoundsTowardsMinusAndPlusInfinityForEverySign) {
  for (int a = -20; a <= 20; ++a) {
    for (int b : {-7, -3, -2, -1, 1, 2, 3, 7}) {
      const double q = static_cast<double>(a) / b;
      EXPECT_EQ(floorDiv(a, b), static_cast<int>(std::floor(q))) << a << " / " << b;
      EXPECT_EQ(ceilDiv(a, b), static_cast<int>(std::ceil(q))) << a << " / " << b;
    }
  }
}

TEST(IntMath, WorksAtTheEndsOfTheRange) {
  constexpr int64_t kMin = INT64_MIN, kMax = INT64_MAX;
  EXPECT_EQ(floorDiv(kMin, int64_t{2}), kMin / 2);
  EXPECT_EQ(ceilDiv(kMin, int64_t{2}), kMin / 2);
  EXPECT_EQ(floorDiv(kMin + 1, int64_t{2}), kMin / 2);
  EXPECT_EQ(ceilDiv(kMax, int64_t{2}), kMax / 2 + 1);
  EXPECT_EQ(floorDiv(kMax, int64_t{2}), kMax / 2);
  static_assert(floorDiv(-1, 4) == -1 && ceilDiv(1, 4) == 1 && floorDiv(-8, 4) == -2);
}

TEST(IntMath, AddSaturatingNeverWraps) {
  EXPECT_EQ(addSaturating(1000, 250), 1250u);
  EXPECT_EQ(addSaturating(1000, -250), 750u);
  EXPECT_EQ(addSaturating(100, -250), 0u);
  EXPECT_EQ(addSaturating(UINT64_MAX - 1, 5), UINT64_MAX);
  EXPECT_EQ(addSaturating(UINT64_MAX, INT64_MIN), (uint64_t{1} << 63) - 1);
  EXPECT_EQ(addSaturating(5, INT64_MIN), 0u);
  EXPECT_EQ(addSaturating(0, INT64_MAX), static_cast<uint64_t>(INT64_MAX));
}

}  // namespace
}  // namespace metawall::core

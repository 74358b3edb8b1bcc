// The start pacer (libs/pacing start_pacer.h): when the renderers start a granted frame so that
// it reaches the compositors as they become free for it, with every time given by the test.
#include "metawall/pacing/start_pacer.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cstdint>
#include <cstdio>

namespace metawall::pacing {
namespace {

// A wall whose compositors are the bottleneck, simulated frame by frame: a frame takes the
// renderers `lead_us` from its start to the master holding every fragment, the compositors show
// a frame `scanout_us` after its release and can composite the next one only then, and
// compositing takes 1 ms. D = 2. Returns the mean wait of the fragments at the compositor over
// the frames after the first `warm` ones, and the mean interval between releases.
struct Outcome {
  double wait_ms = 0, period_ms = 0;
  int held = 0;  // frames given a start later than their grant
};
// `paced` false: every frame starts at its grant (the pacer still sees the frames).
Outcome simulate(StartPacer& pacer, int frames, int64_t lead_us, int64_t scanout_us,
                 bool paced = true, int warm = 20) {
  constexpr int64_t kComposite = 1000;
  uint64_t release[512] = {}, grant_at[512] = {};
  Outcome run;
  double wait = 0, period = 0;
  int counted = 0;
  for (int n = 1; n <= frames; ++n) {
    // Frame n is granted when frame n - 2 is released (at 0 for the first two).
    grant_at[n] = n <= 2 ? 0 : release[n - 2];
    const uint64_t given = pacer.grant(n, grant_at[n]);
    const uint64_t start = paced ? given : 0;
    if (start != 0) ++run.held;
    const uint64_t from = std::max(start, grant_at[n]);
    const uint64_t assembled = from + static_cast<uint64_t>(lead_us);
    pacer.assembled(n, assembled);
    // The compositors are free for n once n - 1 is shown.
    const uint64_t free_at = n == 1 ? 0 : release[n - 1] + static_cast<uint64_t>(scanout_us);
    const uint64_t composited = std::max(assembled, free_at) + kComposite;
    release[n] = std::max(composited, n == 1 ? 0 : release[n - 1]);
    pacer.released(n, release[n]);
    pacer.shown(n, release[n] + static_cast<uint64_t>(scanout_us));
    if (n > warm) {
      wait += static_cast<double>(free_at > assembled ? free_at - assembled : 0) / 1000.0;
      period += static_cast<double>(release[n] - release[n - 1]) / 1000.0;
      ++counted;
    }
  }
  run.wait_ms = wait / counted;
  run.period_ms = period / counted;
  return run;
}

TEST(StartPacer, FramesStartAtOnceUntilItHasMeasuredEnough) {
  StartPacer pacer(2);
  for (uint64_t n = 1; n < kStartPacerMinSamples; ++n) {
    EXPECT_EQ(pacer.grant(n, n * 10'000), 0u) << n;
    pacer.assembled(n, n * 10'000 + 2'000);
    pacer.released(n, n * 10'000 + 3'000);
    pacer.shown(n, n * 10'000 + 9'000);
  }
  EXPECT_EQ(pacer.grant(kStartPacerMinSamples, 100'000), 0u);
}

// Renderers that need 3 ms and compositors that show a frame for 10 ms (11 ms frames): unpaced,
// each frame's fragments wait 18 ms at the compositors, more than a frame; paced, about the
// margin, at the same frame rate.
TEST(StartPacer, WhereTheRenderersAreIdleTheFragmentsNoLongerWaitAFrame) {
  StartPacer unpaced_pacer(2), pacer(2);
  const Outcome unpaced = simulate(unpaced_pacer, 200, 3'000, 10'000, /*paced=*/false);
  const Outcome paced = simulate(pacer, 200, 3'000, 10'000);
  std::printf(
      "fragments' wait at the compositors: %.2f ms unpaced, %.2f ms paced (%d of 200 "
      "frames held); frame %.2f ms against %.2f ms\n",
      unpaced.wait_ms, paced.wait_ms, paced.held, paced.period_ms, unpaced.period_ms);
  EXPECT_GT(unpaced.wait_ms, 7.0);
  EXPECT_GT(paced.held, 150);
  EXPECT_LT(paced.wait_ms, 3.5) << "unpaced " << unpaced.wait_ms << " ms";
  // The same frame rate: the compositors still get each frame when they are free for it.
  EXPECT_NEAR(paced.period_ms, unpaced.period_ms, 0.05 * unpaced.period_ms);
  EXPECT_NEAR(pacer.leadMs(), 3.0, 0.01);
  EXPECT_NEAR(pacer.scanoutMs(), 10.0, 0.01);
  EXPECT_NEAR(pacer.periodMs(), 11.0, 0.01);
  // One frame in flight: nothing waits behind another frame, so nothing is held.
  StartPacer one(1);
  EXPECT_EQ(simulate(one, 200, 3'000, 10'000).held, 0);
}

// Renderers slower than the compositors: nothing waits at the compositors, and the pacer holds
// nothing back (holding would only slow the wall down).
TEST(StartPacer, ARendererBoundWallIsNotHeldBack) {
  StartPacer pacer(2);
  const Outcome run = simulate(pacer, 200, 30'000, 2'000);
  EXPECT_EQ(run.held, 0);
}

// The start is never more than two periods after the grant, whatever the estimates say.
TEST(StartPacer, AStartIsAtMostTwoPeriodsAway) {
  StartPacer pacer(2);
  for (uint64_t n = 1; n <= 20; ++n) {
    pacer.grant(n, n * 10'000);
    pacer.assembled(n, n * 10'000 + 100);
    pacer.released(n, n * 10'000 + 200);
    pacer.shown(n, n * 10'000 + 200 + 50'000);  // a scanout far longer than the period
  }
  const uint64_t start = pacer.grant(21, 200'500);
  ASSERT_NE(start, 0u);
  EXPECT_LE(start, 200'500u + 2 * 10'000u);
}

TEST(StartPacer, ResetForgetsEverything) {
  StartPacer pacer(2);
  simulate(pacer, 50, 3'000, 10'000);
  pacer.reset();
  EXPECT_EQ(pacer.leadMs(), 0.0);
  EXPECT_EQ(pacer.grant(1, 5'000), 0u);
}

}  // namespace
}  // namespace metawall::pacing

#include "metawall/pixels/frame_pacing.h"

#include <gtest/gtest.h>

namespace metawall::pixels {
namespace {

v1::Fragment fragment(uint64_t frame, uint32_t renderer) {
  v1::Fragment f;
  f.set_frame(frame);
  f.set_renderer_id(renderer);
  return f;
}

TEST(GrantWindow, KeepsAtMostDFramesInFlight) {
  GrantWindow w(2, 0);
  EXPECT_EQ(w.grantNext(), 1u);
  EXPECT_EQ(w.grantNext(), 2u);
  EXPECT_EQ(w.grantNext(), std::nullopt);
  w.swapped(1);
  EXPECT_EQ(w.inFlight(), 1u);
  EXPECT_EQ(w.grantNext(), 3u);
  EXPECT_EQ(w.grantNext(), std::nullopt);
}

TEST(GrantWindow, StopsAtTheLastFrameAndIgnoresOldSwaps) {
  GrantWindow w(3, 2);
  EXPECT_EQ(w.grantNext(), 1u);
  EXPECT_EQ(w.grantNext(), 2u);
  EXPECT_EQ(w.grantNext(), std::nullopt);
  w.swapped(5);  // never granted
  EXPECT_EQ(w.lastSwapped(), 0u);
  w.swapped(2);
  w.swapped(1);  // older than the last swap
  EXPECT_EQ(w.lastSwapped(), 2u);
  EXPECT_TRUE(w.finished());
}

TEST(FrameAssembler, FrameIsReadyWhenEveryRendererSent) {
  FrameAssembler a({0, 1, 2}, 2);
  a.granted(1, 1000);
  EXPECT_EQ(a.add(fragment(1, 2)), AddResult::kAccepted);
  EXPECT_EQ(a.add(fragment(1, 0)), AddResult::kAccepted);
  EXPECT_FALSE(a.takeReady(0));
  EXPECT_EQ(a.add(fragment(1, 1)), AddResult::kAccepted);
  auto ready = a.takeReady(0);
  ASSERT_TRUE(ready);
  EXPECT_EQ(ready->frame, 1u);
  EXPECT_FALSE(ready->degraded);
  ASSERT_EQ(ready->fragments.size(), 3u);
  for (uint32_t i = 0; i < 3; ++i) EXPECT_EQ(ready->fragments[i].renderer_id(), i);  // id order
}

TEST(FrameAssembler, DeadlineGivesADegradedFrameNamingTheMissing) {
  FrameAssembler a({0, 1, 2}, 2);
  a.granted(1, 1000);
  ASSERT_EQ(a.add(fragment(1, 1)), AddResult::kAccepted);
  EXPECT_FALSE(a.takeReady(999));
  EXPECT_EQ(a.nextDeadline(), 1000u);
  auto ready = a.takeReady(1000);
  ASSERT_TRUE(ready);
  EXPECT_TRUE(ready->degraded);
  EXPECT_EQ(ready->missing_renderers, (std::vector<uint32_t>{0, 2}));
  EXPECT_EQ(ready->fragments.size(), 1u);
}

TEST(FrameAssembler, LateDuplicateUnknownAndFarAheadAreDropped) {
  FrameAssembler a({0, 1}, 2);
  a.granted(1, 10);
  ASSERT_EQ(a.add(fragment(1, 0)), AddResult::kAccepted);
  EXPECT_EQ(a.add(fragment(1, 0)), AddResult::kDuplicate);
  EXPECT_EQ(a.add(fragment(1, 7)), AddResult::kUnknownRenderer);
  EXPECT_EQ(a.add(fragment(4, 0)), AddResult::kTooFarAhead);
  ASSERT_TRUE(a.takeReady(10));
  EXPECT_EQ(a.add(fragment(1, 1)), AddResult::kLate);
}

TEST(FrameAssembler, FramesLeaveInOrder) {
  FrameAssembler a({0}, 3);
  a.granted(1, 100);
  a.granted(2, 200);
  ASSERT_EQ(a.add(fragment(2, 0)), AddResult::kAccepted);
  EXPECT_FALSE(a.takeReady(50));  // frame 2 is complete but frame 1 is not, and not expired
  auto one = a.takeReady(100);    // frame 1 expires: degraded
  ASSERT_TRUE(one);
  EXPECT_EQ(one->frame, 1u);
  EXPECT_TRUE(one->degraded);
  auto two = a.takeReady(100);
  ASSERT_TRUE(two);
  EXPECT_EQ(two->frame, 2u);
  EXPECT_FALSE(two->degraded);
}

TEST(FrameAssembler, FragmentsBeforeTheGrantWaitForItsDeadline) {
  FrameAssembler a({0, 1}, 2);
  ASSERT_EQ(a.add(fragment(1, 0)), AddResult::kAccepted);
  EXPECT_EQ(a.nextDeadline(), std::nullopt);
  EXPECT_FALSE(a.takeReady(1'000'000));  // no deadline yet: never expires
  a.granted(1, 5);
  EXPECT_TRUE(a.takeReady(5));
}

TEST(FrameAssembler, ARendererThatLeftIsNoLongerWaitedFor) {
  FrameAssembler a({0, 1}, 2);
  a.granted(1, 100);
  ASSERT_EQ(a.add(fragment(1, 0)), AddResult::kAccepted);
  a.setRenderers({0});
  auto ready = a.takeReady(0);
  ASSERT_TRUE(ready);
  EXPECT_FALSE(ready->degraded);
}

TEST(SwapBarrier, ReleasesInOrderOnceEveryCompositorIsReady) {
  SwapBarrier b({0, 1, 2});
  b.ready(2, 0);
  b.ready(2, 1);
  b.ready(2, 2);
  EXPECT_FALSE(b.takeReleasable());  // frame 1 first
  b.ready(1, 2);
  b.ready(1, 0);
  EXPECT_FALSE(b.takeReleasable());
  b.ready(1, 1);
  EXPECT_EQ(b.takeReleasable(), 1u);
  EXPECT_EQ(b.takeReleasable(), 2u);
  EXPECT_FALSE(b.takeReleasable());
  b.ready(1, 0);  // already released: ignored
  EXPECT_EQ(b.lastReleased(), 2u);
}

TEST(SwapBarrier, ADeadCompositorIsNotWaitedFor) {
  SwapBarrier b({0, 1});
  b.ready(1, 0);
  EXPECT_FALSE(b.takeReleasable());
  b.remove(1);
  EXPECT_EQ(b.takeReleasable(), 1u);
  b.add(1);
  b.ready(2, 0);
  EXPECT_FALSE(b.takeReleasable());
  b.ready(2, 1);
  EXPECT_EQ(b.takeReleasable(), 2u);
}

}  // namespace
}  // namespace metawall::pixels

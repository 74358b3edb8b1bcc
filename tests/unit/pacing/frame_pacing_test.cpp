#include "metawall/pacing/frame_pacing.h"

#include <gtest/gtest.h>

namespace metawall::pacing {
namespace {

v1::Fragment fragment(uint64_t frame, uint32_t renderer) {
  v1::Fragment f;
  f.set_frame(frame);
  f.set_renderer_id(renderer);
  return f;
}

// The frame the barrier releases now (with no deadline involved), 0 for none.
uint64_t releasedFrame(SwapBarrier& b, uint64_t now_us = 0) {
  const auto r = b.takeReleasable(now_us);
  return r ? r->frame : 0;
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

TEST(GrantWindow, SkipBeforeTheFirstGrantStartsNumberingAfterIt) {
  GrantWindow w(2, 0);
  w.skipPast(500);  // a restarted master: its peers saw frames up to 500
  EXPECT_EQ(w.grantNext(), 501u);
  EXPECT_EQ(w.grantNext(), 502u);
  EXPECT_EQ(w.grantNext(), std::nullopt);  // still D in flight
  EXPECT_EQ(w.inFlight(), 2u);
  w.swapped(501);
  EXPECT_EQ(w.lastSwapped(), 501u);
  EXPECT_EQ(w.grantNext(), 503u);
}

TEST(GrantWindow, SkipWhileFramesAreInFlightWaitsForThemThenJumps) {
  GrantWindow w(2, 0);
  EXPECT_EQ(w.grantNext(), 1u);
  EXPECT_EQ(w.grantNext(), 2u);
  w.skipPast(40);  // a peer with frame 40 joined late
  w.swapped(1);
  EXPECT_EQ(w.grantNext(), std::nullopt);  // frame 2 is still in flight: no jump past it yet
  w.swapped(2);
  EXPECT_EQ(w.grantNext(), 41u);
  EXPECT_EQ(w.lastSwapped(), 40u);  // the skipped frames count as swapped
  EXPECT_EQ(w.inFlight(), 1u);
  w.swapped(20);  // skipped, never granted: ignored
  EXPECT_EQ(w.inFlight(), 1u);
}

TEST(GrantWindow, SkipToAnOlderFrameChangesNothing) {
  GrantWindow w(2, 0);
  EXPECT_EQ(w.grantNext(), 1u);
  EXPECT_EQ(w.grantNext(), 2u);
  w.skipPast(2);
  w.skipPast(0);
  w.swapped(1);
  EXPECT_EQ(w.grantNext(), 3u);
}

TEST(GrantWindow, SkipIsClampedSoNumbersNeverWrap) {
  GrantWindow w(1, 0);
  w.skipPast(UINT64_MAX);
  EXPECT_EQ(w.grantNext(), std::nullopt) << "every number up to the largest is taken";
  EXPECT_EQ(w.lastGranted(), kMaxFrameNumber);
  EXPECT_EQ(w.inFlight(), 0u);
}

TEST(GrantWindow, NeverGrantsAboveTheLargestFrameNumber) {
  GrantWindow w(3, 0);
  w.skipPast(kMaxFrameNumber - 2);
  EXPECT_EQ(w.grantNext(), kMaxFrameNumber - 1);
  EXPECT_EQ(w.grantNext(), kMaxFrameNumber);
  EXPECT_EQ(w.grantNext(), std::nullopt) << "a window with room left grants nothing past it";
  w.swapped(kMaxFrameNumber);
  EXPECT_EQ(w.grantNext(), std::nullopt);
}

TEST(GrantWindow, SkipPastTheLastFrameFinishesTheRun) {
  GrantWindow w(2, 10);
  w.skipPast(10);
  EXPECT_EQ(w.grantNext(), std::nullopt);
  EXPECT_TRUE(w.finished());
}

TEST(FrameAssembler, SkipPastCompletesFramesWithoutCompositingThem) {
  FrameAssembler a({0}, 2);
  a.granted(1, 100);
  ASSERT_EQ(a.add(fragment(1, 0)), AddResult::kAccepted);
  a.skipPast(500);
  EXPECT_EQ(a.lastCompleted(), 500u);
  EXPECT_FALSE(a.takeReady(1'000'000));  // frame 1 was dropped, not composited
  EXPECT_EQ(a.add(fragment(500, 0)), AddResult::kLate);
  a.granted(501, 10);
  EXPECT_EQ(a.add(fragment(501, 0)), AddResult::kAccepted);
  auto ready = a.takeReady(0);
  ASSERT_TRUE(ready);
  EXPECT_EQ(ready->frame, 501u);
  a.skipPast(3);  // older: nothing changes
  EXPECT_EQ(a.lastCompleted(), 501u);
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
  SwapBarrier b({0, 1, 2}, 2);
  b.ready(2, 0);
  b.ready(2, 1);
  b.ready(2, 2);
  EXPECT_FALSE(b.takeReleasable(0));  // frame 1 first
  b.ready(1, 2);
  b.ready(1, 0);
  EXPECT_FALSE(b.takeReleasable(0));
  b.ready(1, 1);
  EXPECT_EQ(releasedFrame(b), 1u);
  EXPECT_EQ(releasedFrame(b), 2u);
  EXPECT_FALSE(b.takeReleasable(0));
  b.ready(1, 0);  // already released: ignored
  EXPECT_EQ(b.lastReleased(), 2u);
}

TEST(SwapBarrier, ADeadCompositorIsNotWaitedFor) {
  SwapBarrier b({0, 1}, 2);
  b.ready(1, 0);
  EXPECT_FALSE(b.takeReleasable(0));
  b.remove(1);
  EXPECT_EQ(releasedFrame(b), 1u);
  b.add(1);
  b.ready(2, 0);
  EXPECT_FALSE(b.takeReleasable(0));
  b.ready(2, 1);
  EXPECT_EQ(releasedFrame(b), 2u);
}

TEST(SwapBarrier, SkipPastForgetsOldReportsAndReleasesTheNextFrame) {
  SwapBarrier b({0, 1}, 4);
  b.ready(3, 1);  // a report of a frame the restarted master skips
  b.skipPast(10);
  EXPECT_EQ(b.lastReleased(), 10u);
  b.ready(3, 0);
  EXPECT_FALSE(b.takeReleasable(0));
  b.ready(11, 0);
  b.ready(11, 1);
  EXPECT_EQ(releasedFrame(b), 11u);
  b.skipPast(5);  // older: nothing changes
  EXPECT_EQ(b.lastReleased(), 11u);
}

TEST(SwapBarrier, ReportsOfUnknownCompositorsAndReleasedFramesAreIgnored) {
  SwapBarrier b({0, 1}, 2);
  EXPECT_EQ(b.ready(1, 7), ReadyResult::kUnknown);
  EXPECT_EQ(b.ready(1, 0), ReadyResult::kAccepted);
  EXPECT_EQ(b.ready(1, 0), ReadyResult::kAccepted) << "a repeat changes nothing";
  EXPECT_EQ(b.ready(1, 1), ReadyResult::kAccepted);
  EXPECT_EQ(releasedFrame(b), 1u);
  EXPECT_EQ(b.ready(1, 1), ReadyResult::kReleased);
  EXPECT_EQ(b.ready(0, 1), ReadyResult::kReleased);
  b.remove(1);
  EXPECT_EQ(b.ready(2, 1), ReadyResult::kUnknown);
  EXPECT_EQ(b.framesHeld(), 0u);
}

TEST(SwapBarrier, ReportsBeyondTheWindowAreDroppedAndHeldNowhere) {
  SwapBarrier b({0, 1}, 2);
  EXPECT_EQ(b.ready(3, 0), ReadyResult::kBeyondWindow);
  EXPECT_EQ(b.ready(UINT64_MAX, 1), ReadyResult::kBeyondWindow) << "no sum may wrap";
  b.setDeadline(3, 10);
  b.setDeadline(UINT64_MAX, 10);
  EXPECT_EQ(b.framesHeld(), 0u);
  EXPECT_EQ(b.nextDeadline(), std::nullopt);
  // A flood of rising frame numbers: the barrier holds the window, no more.
  for (uint64_t frame = 1; frame <= 100'000; ++frame) {
    b.ready(frame, 1);
    ASSERT_LE(b.framesHeld(), 2u) << "frame " << frame;
  }
  EXPECT_FALSE(b.takeReleasable(0)) << "compositor 0 has reported nothing";
  EXPECT_EQ(b.ready(1, 0), ReadyResult::kAccepted);
  EXPECT_EQ(b.ready(2, 0), ReadyResult::kAccepted);
  EXPECT_EQ(releasedFrame(b), 1u);
  EXPECT_EQ(releasedFrame(b), 2u);
  EXPECT_EQ(releasedFrame(b), 0u) << "frame 3 was never held";
  EXPECT_EQ(b.ready(4, 0), ReadyResult::kAccepted) << "the window moved with the releases";
  EXPECT_EQ(b.ready(5, 0), ReadyResult::kBeyondWindow);
}

TEST(SwapBarrier, ASilentCompositorIsDroppedAtTheDeadlineAndTheNextFramesDoNotWaitForIt) {
  SwapBarrier b({0, 1, 2}, 3);
  b.setDeadline(1, 100);
  b.setDeadline(2, 200);
  b.setDeadline(3, 300);
  b.ready(1, 0);
  b.ready(1, 1);
  EXPECT_EQ(b.nextDeadline(), 100u);
  EXPECT_FALSE(b.takeReleasable(99)) << "compositor 2 still has time";
  const auto one = b.takeReleasable(100);
  ASSERT_TRUE(one);
  EXPECT_EQ(one->frame, 1u);
  EXPECT_EQ(one->missing, std::vector<uint32_t>{2});
  EXPECT_EQ(one->timed_out, std::vector<uint32_t>{2});
  EXPECT_EQ(b.dropped(), std::vector<uint32_t>{2});
  EXPECT_EQ(b.nextDeadline(), 200u);

  // Frame 2 goes as soon as the others reported it, long before its deadline.
  b.ready(2, 0);
  EXPECT_FALSE(b.takeReleasable(101));
  b.ready(2, 1);
  const auto two = b.takeReleasable(101);
  ASSERT_TRUE(two);
  EXPECT_EQ(two->frame, 2u);
  EXPECT_EQ(two->missing, std::vector<uint32_t>{2}) << "still named: its part is not there";
  EXPECT_TRUE(two->timed_out.empty());

  // A late report of a released frame does not bring it back: it is still behind.
  EXPECT_EQ(b.ready(1, 2), ReadyResult::kReleased);
  EXPECT_EQ(b.dropped(), std::vector<uint32_t>{2});
}

TEST(SwapBarrier, ADroppedCompositorThatReportsInStepRejoinsTheFollowingFrames) {
  SwapBarrier b({0, 1}, 3);
  b.setDeadline(1, 100);
  b.ready(1, 0);
  ASSERT_TRUE(b.takeReleasable(100));
  ASSERT_EQ(b.dropped(), std::vector<uint32_t>{1});
  // It reports frame 3 while frame 2 is open: waited for from frame 3 on, not at frame 2.
  b.setDeadline(2, 200);
  b.setDeadline(3, 300);
  EXPECT_EQ(b.ready(3, 1), ReadyResult::kAccepted);
  EXPECT_TRUE(b.dropped().empty());
  b.ready(2, 0);
  const auto two = b.takeReleasable(150);
  ASSERT_TRUE(two);
  EXPECT_EQ(two->frame, 2u);
  EXPECT_EQ(two->missing, std::vector<uint32_t>{1});
  EXPECT_TRUE(two->timed_out.empty());
  b.setDeadline(4, 400);
  b.ready(4, 0);
  EXPECT_FALSE(b.takeReleasable(150)) << "frame 3 waits for compositor 0";
  b.ready(3, 0);
  const auto three = b.takeReleasable(150);
  ASSERT_TRUE(three);
  EXPECT_TRUE(three->missing.empty());
  EXPECT_FALSE(b.takeReleasable(399)) << "frame 4 waits for compositor 1 again";
  b.ready(4, 1);
  EXPECT_EQ(releasedFrame(b, 399), 4u);
}

TEST(SwapBarrier, AFrameWithNobodyLeftToWaitForWaitsForItsDeadline) {
  SwapBarrier b({0}, 2);
  b.setDeadline(1, 100);
  b.setDeadline(2, 200);
  const auto one = b.takeReleasable(100);
  ASSERT_TRUE(one);
  EXPECT_EQ(one->timed_out, std::vector<uint32_t>{0});
  EXPECT_FALSE(b.takeReleasable(150)) << "never faster than someone composites or time passes";
  const auto two = b.takeReleasable(200);
  ASSERT_TRUE(two);
  EXPECT_EQ(two->frame, 2u);
  EXPECT_EQ(two->missing, std::vector<uint32_t>{0});
  EXPECT_FALSE(b.takeReleasable(UINT64_MAX)) << "frame 3 has no deadline";
}

TEST(SwapBarrier, ACompositorAddedAgainIsWaitedForInEveryOpenFrame) {
  SwapBarrier b({0, 1}, 2);
  b.setDeadline(1, 100);
  b.ready(1, 0);
  ASSERT_TRUE(b.takeReleasable(100));
  ASSERT_EQ(b.dropped(), std::vector<uint32_t>{1});
  b.add(1);  // a new stream: it gets the grants in flight and takes part in them
  EXPECT_TRUE(b.dropped().empty());
  b.ready(2, 0);
  EXPECT_FALSE(b.takeReleasable(0));
  b.ready(2, 1);
  EXPECT_EQ(releasedFrame(b), 2u);
}

TEST(SwapBarrier, SkipPastForgetsDeadlinesToo) {
  SwapBarrier b({0, 1}, 3);
  b.setDeadline(1, 100);
  b.ready(2, 0);
  b.skipPast(2);
  EXPECT_EQ(b.framesHeld(), 0u);
  EXPECT_EQ(b.nextDeadline(), std::nullopt);
  EXPECT_FALSE(b.takeReleasable(UINT64_MAX));
}

}  // namespace
}  // namespace metawall::pacing

// The grant queue (daemons/renderd grant_queue.h): which granted frame a renderer draws, skips or
// waits for, with every time given by the test.
#include "grant_queue.h"

#include <gtest/gtest.h>

#include <cstdint>

#include "metawall/pacing/frame_pacing.h"

namespace metawall::renderd {
namespace {

using Action = GrantQueue::Step::Action;

constexpr int64_t kTimeoutUs = 200'000;

v1::Grant grant(uint64_t frame, uint64_t deadline_us = 0, uint32_t quality_step = 0) {
  v1::Grant g;
  g.set_frame(frame);
  g.set_deadline_us(deadline_us);
  g.set_quality_step(quality_step);
  return g;
}

v1::Snapshot snapshotOf(uint64_t frame) {
  v1::Snapshot s;
  s.set_frame(frame);
  return s;
}

TEST(GrantQueueTest, QueuesNewerGrantsInOrderAndDropsFrameZeroAndRepeats) {
  GrantQueue q(kTimeoutUs);
  EXPECT_TRUE(q.empty());
  EXPECT_EQ(q.next(0, 0).action, Action::kIdle);
  EXPECT_EQ(q.accept(grant(1, 5000, 2), 100), GrantQueue::Verdict::kQueued);
  EXPECT_EQ(q.back().frame, 1u);
  EXPECT_EQ(q.back().deadline_us, 5000u);
  EXPECT_EQ(q.back().quality_step, 2u);
  EXPECT_EQ(q.back().granted_us, 100);
  EXPECT_EQ(q.back().snapshot_state, SnapshotState::kNotAsked);
  EXPECT_EQ(q.accept(grant(0), 110), GrantQueue::Verdict::kFrameZero);
  EXPECT_EQ(q.accept(grant(3), 120), GrantQueue::Verdict::kQueued);
  EXPECT_EQ(q.accept(grant(3), 130), GrantQueue::Verdict::kRepeated);
  EXPECT_EQ(q.accept(grant(2), 140), GrantQueue::Verdict::kRepeated);
  ASSERT_EQ(q.size(), 2u);
  EXPECT_EQ(q.front().frame, 1u);
  EXPECT_EQ(q.back().frame, 3u);
  EXPECT_EQ(q.lastGrant(), 3u);
}

TEST(GrantQueueTest, GrantAboveTheLargestFrameNumberIsDroppedAndMovesNothing) {
  GrantQueue q(kTimeoutUs);
  ASSERT_EQ(q.accept(grant(5), 0), GrantQueue::Verdict::kQueued);
  EXPECT_EQ(q.accept(grant(UINT64_MAX), 10), GrantQueue::Verdict::kTooLarge);
  EXPECT_EQ(q.accept(grant(pacing::kMaxFrameNumber + 1), 20), GrantQueue::Verdict::kTooLarge);
  EXPECT_EQ(q.size(), 1u);
  EXPECT_EQ(q.lastGrant(), 5u);  // what the next Hello reports stays one a master accepts
  EXPECT_EQ(q.accept(grant(6), 30), GrantQueue::Verdict::kQueued);
  // Not even as the first grant after the master reconnected, which is otherwise taken
  // whatever its number: that one is still waited for.
  q.masterConnected();
  EXPECT_EQ(q.accept(grant(UINT64_MAX), 40), GrantQueue::Verdict::kTooLarge);
  EXPECT_TRUE(q.empty());
  EXPECT_EQ(q.lastGrant(), 6u);
  EXPECT_EQ(q.accept(grant(pacing::kMaxFrameNumber), 50), GrantQueue::Verdict::kQueued);
  EXPECT_EQ(q.lastGrant(), pacing::kMaxFrameNumber);
}

TEST(GrantQueueTest, FirstGrantAfterTheMasterReconnectsIsTakenWhateverItsNumber) {
  GrantQueue q(kTimeoutUs);
  ASSERT_EQ(q.accept(grant(40), 0), GrantQueue::Verdict::kQueued);
  ASSERT_EQ(q.accept(grant(41), 0), GrantQueue::Verdict::kQueued);
  q.masterConnected();
  EXPECT_TRUE(q.empty());  // the master resends what is still in flight
  // A restarted master may number from lower than our last grant (it heard no Hello.last_frame).
  EXPECT_EQ(q.accept(grant(7), 10), GrantQueue::Verdict::kQueued);
  EXPECT_EQ(q.lastGrant(), 7u);
  // Only the first: after it, grants must be newer again.
  EXPECT_EQ(q.accept(grant(7), 20), GrantQueue::Verdict::kRepeated);
  EXPECT_EQ(q.accept(grant(8), 30), GrantQueue::Verdict::kQueued);
}

TEST(GrantQueueTest, OldestFrameWaitsForItsSnapshotUntilTheTimeoutThenIsDrawnWithout) {
  GrantQueue q(kTimeoutUs);
  ASSERT_EQ(q.accept(grant(1), 1'000), GrantQueue::Verdict::kQueued);
  auto step = q.next(1'000, 0);
  ASSERT_EQ(step.action, Action::kLatch);
  q.asked(q.front(), 1'000);
  step = q.next(1'000, 0);
  EXPECT_EQ(step.action, Action::kWait);
  EXPECT_EQ(step.wait_us, kTimeoutUs);
  step = q.next(1'000 + 150'000, 0);
  EXPECT_EQ(step.action, Action::kWait);
  EXPECT_EQ(step.wait_us, 50'000);
  step = q.next(1'000 + kTimeoutUs, 0);
  EXPECT_EQ(step.action, Action::kDraw);
  EXPECT_EQ(q.front().snapshot_state, SnapshotState::kNone);
  EXPECT_EQ(q.front().snapshot_problem, "stated_timeout");
  // An answer after the timeout no longer changes the frame.
  EXPECT_FALSE(q.settleWith(1, snapshotOf(1)));
  EXPECT_EQ(q.front().snapshot_state, SnapshotState::kNone);
}

TEST(GrantQueueTest, FrameWhoseSnapshotIsSettledIsDrawnAtOnce) {
  GrantQueue q(kTimeoutUs);
  ASSERT_EQ(q.accept(grant(1), 0), GrantQueue::Verdict::kQueued);
  ASSERT_EQ(q.accept(grant(2), 0), GrantQueue::Verdict::kQueued);
  q.asked(q.front(), 0);
  q.asked(q.back(), 0);  // asked at the grant, as LATCH_GRANT does
  EXPECT_TRUE(q.settleWith(1, snapshotOf(1)));
  EXPECT_TRUE(q.settleWithout(2, "stated_refused"));
  EXPECT_EQ(q.next(10, 0).action, Action::kDraw);
  EXPECT_EQ(q.front().snapshot_state, SnapshotState::kHave);
  EXPECT_EQ(q.front().snapshot.frame(), 1u);
  q.pop();
  EXPECT_EQ(q.next(10, 0).action, Action::kDraw);
  EXPECT_EQ(q.front().snapshot_state, SnapshotState::kNone);
  EXPECT_EQ(q.front().snapshot_problem, "stated_refused");
  q.pop();
  EXPECT_EQ(q.next(10, 0).action, Action::kIdle);
}

TEST(GrantQueueTest, LateFrameIsSkippedOnlyWhileANewerOneWaits) {
  GrantQueue q(kTimeoutUs);
  ASSERT_EQ(q.accept(grant(1, /*deadline_us=*/1'000), 0), GrantQueue::Verdict::kQueued);
  ASSERT_EQ(q.accept(grant(2, /*deadline_us=*/2'000), 0), GrantQueue::Verdict::kQueued);
  q.asked(q.front(), 0);
  q.asked(q.back(), 0);
  ASSERT_TRUE(q.settleWithout(1, "stated_unreachable"));
  ASSERT_TRUE(q.settleWithout(2, "stated_unreachable"));
  // At its deadline a frame still counts; just past it, with a newer one queued, it is skipped.
  EXPECT_EQ(q.next(0, 1'000).action, Action::kDraw);
  EXPECT_EQ(q.next(0, 1'001).action, Action::kSkip);
  q.pop();
  // The newest frame is drawn however late: skipping it would leave nothing to catch up with.
  EXPECT_EQ(q.next(0, 9'000).action, Action::kDraw);
  EXPECT_EQ(q.front().frame, 2u);
}

TEST(GrantQueueTest, FrameWithoutADeadlineIsNeverSkipped) {
  GrantQueue q(kTimeoutUs);
  ASSERT_EQ(q.accept(grant(1, /*deadline_us=*/0), 0), GrantQueue::Verdict::kQueued);
  ASSERT_EQ(q.accept(grant(2, /*deadline_us=*/10), 0), GrantQueue::Verdict::kQueued);
  EXPECT_EQ(q.next(0, 1'000'000).action, Action::kLatch);
  q.asked(q.front(), 0);
  ASSERT_TRUE(q.settleWithout(1, "stated_unreachable"));
  EXPECT_EQ(q.next(0, 1'000'000).action, Action::kDraw);
}

TEST(GrantQueueTest, FrameWaitingForItsSnapshotIsWaitedForEvenPastItsDeadline) {
  GrantQueue q(kTimeoutUs);
  ASSERT_EQ(q.accept(grant(1, /*deadline_us=*/1'000), 0), GrantQueue::Verdict::kQueued);
  ASSERT_EQ(q.accept(grant(2, /*deadline_us=*/2'000), 0), GrantQueue::Verdict::kQueued);
  q.asked(q.front(), 0);
  auto step = q.next(50'000, 5'000);
  EXPECT_EQ(step.action, Action::kWait);
  EXPECT_EQ(step.wait_us, kTimeoutUs - 50'000);
  // Once its wait is over, it is judged by its deadline like any other.
  EXPECT_EQ(q.next(kTimeoutUs, 5'000).action, Action::kSkip);
  EXPECT_EQ(q.front().snapshot_problem, "stated_timeout");
}

TEST(GrantQueueTest, SettlingAFrameThatIsNotWaitingChangesNothing) {
  GrantQueue q(kTimeoutUs);
  EXPECT_FALSE(q.settleWith(5, snapshotOf(5)));  // never granted
  ASSERT_EQ(q.accept(grant(5), 0), GrantQueue::Verdict::kQueued);
  EXPECT_FALSE(q.settleWith(5, snapshotOf(5)));  // not asked for yet: a stray answer
  EXPECT_EQ(q.front().snapshot_state, SnapshotState::kNotAsked);
  q.asked(q.front(), 0);
  EXPECT_TRUE(q.settleWithout(5, "stated_unparseable"));
  EXPECT_FALSE(q.settleWith(5, snapshotOf(5)));
  EXPECT_FALSE(q.settleWithout(5, "stated_unreachable"));
  EXPECT_EQ(q.front().snapshot_state, SnapshotState::kNone);
  EXPECT_EQ(q.front().snapshot_problem, "stated_unparseable");
  q.masterConnected();
  EXPECT_FALSE(q.settleWith(5, snapshotOf(5)));  // dropped with the old master's grants
}

// Late latching: a frame's snapshot is asked for when it is the oldest and about to be drawn,
// not when it is granted, and its timeout counts from that request.
TEST(GrantQueueTest, AFrameIsLatchedWhenItIsAboutToBeDrawnAndItsTimeoutCountsFromThere) {
  GrantQueue q(kTimeoutUs);
  ASSERT_EQ(q.accept(grant(1), 0), GrantQueue::Verdict::kQueued);
  ASSERT_EQ(q.accept(grant(2), 0), GrantQueue::Verdict::kQueued);
  ASSERT_EQ(q.next(0, 0).action, Action::kLatch);
  q.asked(q.front(), 0);
  EXPECT_EQ(q.back().snapshot_state, SnapshotState::kNotAsked);  // 2 waits for its turn
  ASSERT_TRUE(q.settleWith(1, snapshotOf(1)));
  EXPECT_EQ(q.next(1'000, 0).action, Action::kDraw);
  q.pop();
  // Frame 2 is asked for once frame 1 is drawn, 300 ms after its grant: long past the timeout
  // counted from the grant, yet it waits its whole timeout from the request.
  ASSERT_EQ(q.next(300'000, 0).action, Action::kLatch);
  q.asked(q.front(), 300'000);
  EXPECT_EQ(q.front().asked_us, 300'000);
  const auto step = q.next(350'000, 0);
  EXPECT_EQ(step.action, Action::kWait);
  EXPECT_EQ(step.wait_us, kTimeoutUs - 50'000);
  ASSERT_TRUE(q.settleWith(2, snapshotOf(2)));
  EXPECT_EQ(q.next(360'000, 0).action, Action::kDraw);
}

TEST(GrantQueueTest, ALateFrameNotYetAskedForIsSkippedWithoutAsking) {
  GrantQueue q(kTimeoutUs);
  ASSERT_EQ(q.accept(grant(1, /*deadline_us=*/1'000), 0), GrantQueue::Verdict::kQueued);
  ASSERT_EQ(q.accept(grant(2, /*deadline_us=*/2'000), 0), GrantQueue::Verdict::kQueued);
  // Past frame 1's deadline with frame 2 queued: skipped, and stated never asked for it.
  EXPECT_EQ(q.next(0, 1'500).action, Action::kSkip);
  EXPECT_EQ(q.front().snapshot_state, SnapshotState::kNotAsked);
  q.pop();
  // The newest is latched however late.
  EXPECT_EQ(q.next(0, 9'000).action, Action::kLatch);
}

// The master's start pacer: a frame is not started (nor its snapshot asked for) before its
// start_at_us, nor waited for past its deadline.
TEST(GrantQueueTest, AFrameStartsAtItsStartTimeButNotAfterItsDeadline) {
  GrantQueue q(kTimeoutUs);
  v1::Grant g = grant(1, /*deadline_us=*/50'000);
  g.set_start_at_us(20'000);
  ASSERT_EQ(q.accept(g, 0), GrantQueue::Verdict::kQueued);
  EXPECT_EQ(q.front().start_at_us, 20'000u);
  auto step = q.next(0, 12'000);
  EXPECT_EQ(step.action, Action::kWait);
  EXPECT_EQ(step.wait_us, 8'000);
  EXPECT_EQ(q.front().snapshot_state, SnapshotState::kNotAsked);
  EXPECT_EQ(q.next(0, 20'000).action, Action::kLatch);
  q.pop();
  // A start after the deadline (a confused master) is cut to the deadline.
  g = grant(2, /*deadline_us=*/60'000);
  g.set_start_at_us(10'000'000);
  ASSERT_EQ(q.accept(g, 0), GrantQueue::Verdict::kQueued);
  step = q.next(0, 55'000);
  EXPECT_EQ(step.action, Action::kWait);
  EXPECT_EQ(step.wait_us, 5'000);
  EXPECT_EQ(q.next(0, 60'000).action, Action::kLatch);
}

}  // namespace
}  // namespace metawall::renderd

// How a follower compositor takes the master's grants (daemons/compositord follower_pacing.h),
// without processes: the first grant on a new stream (frames released without it are dropped,
// frames never granted to it skipped), a restarted master that grants a frame already presented
// (start over), gaps and grants beyond the window on one stream, and the frame numbers of grants
// and releases that are refused.
#include <gtest/gtest.h>

#include <cstdint>

#include "follower_pacing.h"
#include "metawall/pacing/frame_pacing.h"

namespace metawall::compositord {
namespace {

// The plan for `frame` with the ring at (last_presented, last_completed); fails the test on
// nullopt.
GrantPlan plan(FollowerPacing& p, uint64_t frame, uint64_t last_presented,
               uint64_t last_completed) {
  const auto out = p.onGrant(frame, last_presented, last_completed);
  EXPECT_TRUE(out.ok()) << "frame " << frame << ": " << (out ? "" : out.error().message());
  return out ? *out : GrantPlan{};
}

// A grant that goes into the ring as it is: no start over, nothing dropped, nothing skipped.
bool isPlainGrant(const GrantPlan& g) {
  return !g.start_over && g.drop_before == 0 && g.skip_through == 0;
}

TEST(FollowerPacingTest, FirstGrantsOfARunNeedNothing) {
  FollowerPacing p(2);
  p.connected();
  const GrantPlan first = plan(p, 1, 0, 0);
  EXPECT_FALSE(first.start_over);
  EXPECT_EQ(first.drop_before, 1u) << "nothing older is held, so nothing drops";
  EXPECT_EQ(first.skip_through, 0u);
  EXPECT_TRUE(isPlainGrant(plan(p, 2, 0, 0)));
  EXPECT_TRUE(isPlainGrant(plan(p, 3, 0, 1)));
  EXPECT_EQ(p.lastGrantSeen(), 3u);
}

TEST(FollowerPacingTest, FrameZeroIsNoGrant) {
  FollowerPacing p(2);
  p.connected();
  const auto zero = p.onGrant(0, 0, 0);
  ASSERT_FALSE(zero.ok());
  EXPECT_EQ(zero.error().message(), "grant: frame 0 (frames are numbered from 1)");
  EXPECT_EQ(p.lastGrantSeen(), 0u);
  // The stream's first real grant is still planned as the oldest in flight.
  const GrantPlan g = plan(p, 4, 0, 0);
  EXPECT_EQ(g.drop_before, 4u);
  EXPECT_EQ(g.skip_through, 3u);
}

// The compositor lost its stream after presenting frame 8 and compositing frame 9; the barrier
// went on without it. Back on a new stream, the master's oldest grant in flight is 12.
TEST(FollowerPacingTest, CompositorBackInTheBarrierDropsWhatWasReleasedWithoutItAndSkipsTheRest) {
  FollowerPacing p(2);
  p.connected();
  for (uint64_t f = 1; f <= 9; ++f) plan(p, f, f > 2 ? f - 2 : 0, f - 1);
  p.connected();
  const GrantPlan g = plan(p, 12, 8, 9);
  EXPECT_FALSE(g.start_over);
  EXPECT_EQ(g.drop_before, 12u) << "frame 9, composited here, was released without it";
  EXPECT_EQ(g.skip_through, 11u) << "frames 10 and 11 were never granted here";
  EXPECT_EQ(p.lastGrantSeen(), 12u);
  // The next grant on the same stream follows on.
  EXPECT_TRUE(isPlainGrant(plan(p, 13, 8, 11)));
}

TEST(FollowerPacingTest, ReconnectionToTheSameRunContinuesWhereItWas) {
  FollowerPacing p(2);
  p.connected();
  plan(p, 1, 0, 0);
  plan(p, 2, 0, 0);
  p.connected();
  // The master re-sends frame 2, still in flight; nothing was missed.
  const GrantPlan g = plan(p, 2, 0, 1);
  EXPECT_FALSE(g.start_over);
  EXPECT_EQ(g.drop_before, 2u);
  EXPECT_EQ(g.skip_through, 0u);
}

TEST(FollowerPacingTest, RestartedMasterThatHeardOfNoNewerFrameStartsOver) {
  FollowerPacing p(2);
  p.connected();
  for (uint64_t f = 1; f <= 10; ++f) plan(p, f, f - 1, f - 1);
  ASSERT_EQ(p.lastGrantSeen(), 10u);
  // A new master grants frame 1 again after frame 10 was presented here.
  p.connected();
  const GrantPlan g = plan(p, 1, 10, 10);
  EXPECT_TRUE(g.start_over);
  EXPECT_EQ(g.drop_before, 0u);
  EXPECT_EQ(g.skip_through, 0u);
  EXPECT_EQ(p.lastGrantSeen(), 1u) << "numbering starts over";
  EXPECT_TRUE(isPlainGrant(plan(p, 2, 0, 0)));
}

TEST(FollowerPacingTest, StartOverBeyondTheWindowMovesTheWindowToo) {
  FollowerPacing p(2);
  p.connected();
  for (uint64_t f = 1; f <= 10; ++f) plan(p, f, f - 1, f - 1);
  p.connected();
  // Frame 5 after frame 10 was presented: a restart; frames 1..3 lie before its window of 2.
  const GrantPlan g = plan(p, 5, 10, 10);
  EXPECT_TRUE(g.start_over);
  EXPECT_EQ(g.skip_through, 3u);
  EXPECT_EQ(p.lastGrantSeen(), 5u);
}

TEST(FollowerPacingTest, MasterThatNumbersOnAfterARestartIsNoStartOver) {
  FollowerPacing p(2);
  p.connected();
  for (uint64_t f = 1; f <= 10; ++f) plan(p, f, f - 1, f - 1);
  // The restarted master heard of frame 10 (Hello.last_frame) and grants 11.
  p.connected();
  const GrantPlan g = plan(p, 11, 10, 10);
  EXPECT_FALSE(g.start_over);
  EXPECT_EQ(g.skip_through, 0u);
}

TEST(FollowerPacingTest, GapOnOneStreamIsSkipped) {
  FollowerPacing p(2);
  p.connected();
  plan(p, 1, 0, 0);
  const GrantPlan g = plan(p, 5, 0, 1);
  EXPECT_FALSE(g.start_over);
  EXPECT_EQ(g.drop_before, 0u) << "only a new stream drops";
  EXPECT_EQ(g.skip_through, 4u);
}

TEST(FollowerPacingTest, GrantBeyondTheWindowSkipsTheFramesBeforeIt) {
  FollowerPacing p(2);
  p.connected();
  plan(p, 1, 0, 0);
  plan(p, 2, 0, 0);
  // Frame 1 is still open (nothing completed): frame 3 is more than D = 2 past it.
  const GrantPlan g = plan(p, 3, 0, 0);
  EXPECT_EQ(g.skip_through, 1u);
  // Inside the window nothing moves.
  EXPECT_TRUE(isPlainGrant(plan(p, 4, 0, 2)));
}

TEST(FollowerPacingTest, ADepthBelowOneIsTakenAsOne) {
  FollowerPacing p(0);
  p.connected();
  plan(p, 1, 0, 0);
  EXPECT_EQ(plan(p, 2, 0, 0).skip_through, 1u);
}

TEST(FollowerPacingTest, GrantAboveTheLargestFrameNumberIsRefusedAndChangesNothing) {
  FollowerPacing p(2);
  p.connected();
  plan(p, 1, 0, 0);
  for (uint64_t absurd : {pacing::kMaxFrameNumber + 1, UINT64_MAX}) {
    const auto g = p.onGrant(absurd, 0, 0);
    ASSERT_FALSE(g.ok()) << absurd;
    EXPECT_NE(g.error().message().find("above the largest frame number"), std::string::npos)
        << g.error().message();
  }
  EXPECT_EQ(p.lastGrantSeen(), 1u) << "not seen: the next Hello does not claim it";
  // The stream goes on as if the grant had never come.
  EXPECT_TRUE(isPlainGrant(plan(p, 2, 0, 0)));
  // The largest number itself is a frame (a jump, skipped like any gap).
  EXPECT_EQ(plan(p, pacing::kMaxFrameNumber, 0, 1).skip_through, pacing::kMaxFrameNumber - 1);
}

TEST(FollowerPacingTest, GrantThatGoesBackOnTheSameStreamIsRefused) {
  FollowerPacing p(2);
  p.connected();
  plan(p, 1, 0, 0);
  plan(p, 2, 0, 0);
  EXPECT_FALSE(p.onGrant(2, 0, 0).ok()) << "a repeat";
  EXPECT_FALSE(p.onGrant(1, 0, 1).ok()) << "an older frame";
  EXPECT_EQ(p.lastGrantSeen(), 2u);
  // A new stream starts with the grants in flight again: that is no going back.
  p.connected();
  const GrantPlan again = plan(p, 2, 0, 1);
  EXPECT_FALSE(again.start_over);
  EXPECT_TRUE(isPlainGrant(plan(p, 3, 0, 1)));
}

TEST(FollowerPacingTest, ReleaseOfAFrameNeverGrantedIsRefused) {
  FollowerPacing p(2);
  p.connected();
  EXPECT_FALSE(p.onRelease(1).ok()) << "nothing granted yet";
  plan(p, 1, 0, 0);
  plan(p, 2, 0, 0);
  EXPECT_TRUE(p.onRelease(1).ok());
  EXPECT_TRUE(p.onRelease(2).ok());
  EXPECT_TRUE(p.onRelease(1).ok()) << "an old release is the frame ring's to ignore";
  const auto ahead = p.onRelease(3);
  ASSERT_FALSE(ahead.ok());
  EXPECT_EQ(ahead.error().message(), "release of frame 3, never granted (the newest grant is 2)");
  EXPECT_FALSE(p.onRelease(0).ok());
  EXPECT_FALSE(p.onRelease(UINT64_MAX).ok());
}

TEST(FollowerPacingTest, AfterAStartOverOnlyTheNewMastersGrantsCountForReleases) {
  FollowerPacing p(2);
  p.connected();
  for (uint64_t f = 1; f <= 10; ++f) plan(p, f, f - 1, f - 1);
  p.connected();
  ASSERT_TRUE(plan(p, 1, 10, 10).start_over);
  EXPECT_TRUE(p.onRelease(1).ok());
  EXPECT_FALSE(p.onRelease(5).ok()) << "frame 5 of the new numbering was never granted";
}

}  // namespace
}  // namespace metawall::compositord

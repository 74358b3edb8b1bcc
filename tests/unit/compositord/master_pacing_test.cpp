// The master compositor's pacing rules (daemons/compositord master_pacing.h), without processes:
// the start wait, D frames in flight and in-order releases, a renderer or compositor that
// leaves and comes back, frame numbering above every peer's Hello.last_frame (a restarted
// master), the governor fed the time between releases, the SwapReady checks and the bounded
// barrier, and the barrier deadline that goes on without a silent compositor.
#include <gtest/gtest.h>

#include <cstdint>
#include <optional>
#include <vector>

#include "master_pacing.h"
#include "metawall/pacing/frame_pacing.h"

namespace metawall::compositord {
namespace {

constexpr uint64_t kT0 = 1'000'000'000;  // a wall clock, µs
constexpr uint64_t kMs = 1000;

// Renderers 0 and 1, compositors 1 and 2 besides the master, D = 2, 500 ms deadlines.
MasterPacingConfig twoByTwo() {
  MasterPacingConfig c;
  c.frames_in_flight = 2;
  c.deadline_ms = 500;
  c.renderers = {0, 1};
  c.compositors = {1, 2};
  return c;
}

// Joins every peer of `c` having seen nothing, and starts.
void joinEveryone(MasterPacing& p, const MasterPacingConfig& c) {
  for (uint32_t r : c.renderers) p.rendererJoined(r, 0);
  for (uint32_t id : c.compositors) p.compositorJoined(id, 0);
  ASSERT_TRUE(p.tryStart(/*forced=*/false).has_value());
}

// Every grant available now, by frame number.
std::vector<uint64_t> grantAll(MasterPacing& p, uint64_t now = kT0) {
  std::vector<uint64_t> frames;
  while (auto g = p.nextGrant(now)) frames.push_back(g->grant.frame);
  return frames;
}

// Every compositor in `ids` (and the master) reports `frame` composited.
void everyoneReady(MasterPacing& p, uint64_t frame, const std::vector<uint32_t>& ids) {
  p.swapReady(frame, 0);
  for (uint32_t id : ids) p.swapReady(frame, id);
}

std::vector<uint64_t> releaseAll(MasterPacing& p, uint64_t now = kT0) {
  std::vector<uint64_t> frames;
  while (auto r = p.nextRelease(now)) frames.push_back(r->frame);
  return frames;
}

TEST(MasterPacingTest, FirstGrantWaitsForEveryRendererAndCompositor) {
  MasterPacing p(twoByTwo());
  EXPECT_FALSE(p.nextGrant(kT0).has_value()) << "nothing before the start";
  p.rendererJoined(0, 0);
  p.compositorJoined(1, 0);
  p.compositorJoined(2, 0);
  EXPECT_FALSE(p.tryStart(false).has_value()) << "renderer 1 is missing";
  EXPECT_FALSE(p.started());
  p.rendererJoined(1, 0);
  const auto report = p.tryStart(false);
  ASSERT_TRUE(report.has_value());
  EXPECT_TRUE(report->missing_renderers.empty());
  EXPECT_TRUE(report->missing_compositors.empty());
  EXPECT_TRUE(p.started());
  EXPECT_FALSE(p.tryStart(false).has_value()) << "the start happens once";

  const auto g1 = p.nextGrant(kT0);
  ASSERT_TRUE(g1.has_value());
  EXPECT_EQ(g1->grant.frame, 1u);
  EXPECT_EQ(g1->grant.deadline_us, kT0 + 500 * kMs);
  EXPECT_EQ(g1->grant.quality_step, 0u);
  EXPECT_EQ(g1->renumbered_through, 0u);
  EXPECT_EQ(grantAll(p), (std::vector<uint64_t>{2})) << "D = 2 frames in flight";
  EXPECT_EQ(p.inFlight(), 2u);
}

TEST(MasterPacingTest, StartWaitCountsOnlyPeersStillConnected) {
  MasterPacing p(twoByTwo());
  p.rendererJoined(0, 0);
  p.rendererJoined(1, 0);
  p.compositorJoined(1, 0);
  p.rendererLeft(1);
  p.compositorJoined(2, 0);
  EXPECT_FALSE(p.tryStart(false).has_value());
  p.compositorLeft(2);
  p.rendererJoined(1, 0);
  EXPECT_FALSE(p.tryStart(false).has_value());
  p.compositorJoined(2, 0);
  EXPECT_TRUE(p.tryStart(false).has_value());
}

TEST(MasterPacingTest, ForcedStartNamesWhoIsMissing) {
  MasterPacing p(twoByTwo());
  p.rendererJoined(1, 0);
  p.compositorJoined(2, 0);
  const auto report = p.tryStart(/*forced=*/true);
  ASSERT_TRUE(report.has_value());
  EXPECT_EQ(report->missing_renderers, (std::vector<uint32_t>{0}));
  EXPECT_EQ(report->missing_compositors, (std::vector<uint32_t>{1}));
  EXPECT_EQ(grantAll(p), (std::vector<uint64_t>{1, 2}));
}

TEST(MasterPacingTest, AWallOfOneCompositorAndNoRendererStartsAtOnce) {
  MasterPacingConfig c;
  c.frames_in_flight = 0;  // taken as 1
  MasterPacing p(c);
  EXPECT_TRUE(p.tryStart(false).has_value());
  EXPECT_EQ(grantAll(p), (std::vector<uint64_t>{1}));
  p.swapReady(1, 0);
  EXPECT_EQ(releaseAll(p), (std::vector<uint64_t>{1}));
  EXPECT_EQ(grantAll(p), (std::vector<uint64_t>{2}));
}

TEST(MasterPacingTest, ReleasesInOrderOnceEveryCompositorComposited) {
  const auto c = twoByTwo();
  MasterPacing p(c);
  joinEveryone(p, c);
  ASSERT_EQ(grantAll(p), (std::vector<uint64_t>{1, 2}));
  everyoneReady(p, 2, {1, 2});
  EXPECT_FALSE(p.nextRelease(kT0).has_value()) << "frame 2 waits for frame 1";
  p.swapReady(1, 0);
  p.swapReady(1, 2);
  EXPECT_FALSE(p.nextRelease(kT0).has_value()) << "compositor 1 has not composited frame 1";
  EXPECT_FALSE(p.nextGrant(kT0).has_value()) << "the window is full";
  p.swapReady(1, 1);
  const auto r1 = p.nextRelease(kT0 + 7);
  ASSERT_TRUE(r1.has_value());
  EXPECT_EQ(r1->frame, 1u);
  EXPECT_EQ(r1->release_time_us, kT0 + 7);
  EXPECT_EQ(releaseAll(p), (std::vector<uint64_t>{2}));
  EXPECT_EQ(p.lastReleased(), 2u);
  EXPECT_EQ(grantAll(p), (std::vector<uint64_t>{3, 4}));
  p.swapReady(3, 5);  // not a compositor of this wall: ignored
  p.swapReady(3, 0);
  p.swapReady(3, 1);
  EXPECT_FALSE(p.nextRelease(kT0).has_value());
}

TEST(MasterPacingTest, LastFrameEndsTheRunOnceReleased) {
  auto c = twoByTwo();
  c.compositors = {};
  c.last_frame = 3;
  MasterPacing p(c);
  joinEveryone(p, c);
  ASSERT_EQ(grantAll(p), (std::vector<uint64_t>{1, 2}));
  everyoneReady(p, 1, {});
  EXPECT_EQ(releaseAll(p), (std::vector<uint64_t>{1}));
  EXPECT_EQ(grantAll(p), (std::vector<uint64_t>{3})) << "nothing after the last frame";
  everyoneReady(p, 2, {});
  everyoneReady(p, 3, {});
  EXPECT_FALSE(p.finished());
  EXPECT_EQ(releaseAll(p), (std::vector<uint64_t>{2, 3}));
  EXPECT_TRUE(p.finished());
  EXPECT_TRUE(grantAll(p).empty());
}

TEST(MasterPacingTest, RestartedMasterNumbersAfterTheNewestFrameItsPeersSaw) {
  const auto c = twoByTwo();
  MasterPacing p(c);
  EXPECT_FALSE(p.rendererJoined(0, 700)) << "not started yet: nothing to warn about";
  p.rendererJoined(1, 650);
  p.compositorJoined(1, 690);
  p.compositorJoined(2, 0);
  ASSERT_TRUE(p.tryStart(false).has_value());
  const auto g = p.nextGrant(kT0);
  ASSERT_TRUE(g.has_value());
  EXPECT_EQ(g->grant.frame, 701u);
  EXPECT_EQ(g->renumbered_through, 700u) << "the frame assembler must move past 1..700";
  const auto g2 = p.nextGrant(kT0);
  ASSERT_TRUE(g2.has_value());
  EXPECT_EQ(g2->grant.frame, 702u);
  EXPECT_EQ(g2->renumbered_through, 0u);
  // The barrier moved past the skipped numbers: frame 701 releases first.
  everyoneReady(p, 701, {1, 2});
  EXPECT_EQ(releaseAll(p), (std::vector<uint64_t>{701}));
}

TEST(MasterPacingTest, PeerThatSawALargerFrameJoinsMidRunAndGrantsJumpOnceTheFramesInFlightFinish) {
  auto c = twoByTwo();
  c.compositors = {};
  MasterPacing p(c);
  p.rendererJoined(0, 700);
  p.rendererJoined(1, 650);
  ASSERT_TRUE(p.tryStart(false).has_value());
  ASSERT_EQ(grantAll(p), (std::vector<uint64_t>{701, 702}));

  // Renderer 1 comes back from a run under another master that reached frame 900.
  p.rendererLeft(1);
  EXPECT_TRUE(p.rendererJoined(1, 900)) << "above this master's newest grant: worth a warning";
  everyoneReady(p, 701, {});
  EXPECT_EQ(releaseAll(p), (std::vector<uint64_t>{701}));
  EXPECT_FALSE(p.nextGrant(kT0).has_value()) << "frame 702 is still in flight";
  everyoneReady(p, 702, {});
  EXPECT_EQ(releaseAll(p), (std::vector<uint64_t>{702}));
  const auto g = p.nextGrant(kT0);
  ASSERT_TRUE(g.has_value());
  EXPECT_EQ(g->grant.frame, 901u);
  EXPECT_EQ(g->renumbered_through, 900u);
  EXPECT_EQ(grantAll(p), (std::vector<uint64_t>{902}));
  everyoneReady(p, 901, {});
  EXPECT_EQ(releaseAll(p), (std::vector<uint64_t>{901}));

  // A smaller claim afterwards changes nothing.
  EXPECT_FALSE(p.rendererJoined(0, 800));
  everyoneReady(p, 902, {});
  EXPECT_EQ(releaseAll(p), (std::vector<uint64_t>{902}));
  const auto next = p.nextGrant(kT0);
  ASSERT_TRUE(next.has_value());
  EXPECT_EQ(next->grant.frame, 903u);
  EXPECT_EQ(next->renumbered_through, 0u);
}

TEST(MasterPacingTest, RendererThatComesBackIsSentTheGrantsInFlight) {
  auto c = twoByTwo();
  c.compositors = {};
  MasterPacing p(c);
  EXPECT_TRUE(p.grantsInFlight().empty());
  p.rendererJoined(0, 0);
  EXPECT_TRUE(p.grantsInFlight().empty()) << "nothing before the start";
  p.rendererJoined(1, 0);
  ASSERT_TRUE(p.tryStart(false).has_value());
  const auto g1 = p.nextGrant(kT0);
  const auto g2 = p.nextGrant(kT0 + 3 * kMs);
  ASSERT_TRUE(g1 && g2);

  p.rendererLeft(1);
  EXPECT_FALSE(p.rendererJoined(1, 1));
  // Each as it was first sent: the same deadline and step.
  const auto in_flight = p.grantsInFlight();
  ASSERT_EQ(in_flight.size(), 2u);
  EXPECT_EQ(in_flight[0].frame, 1u);
  EXPECT_EQ(in_flight[0].deadline_us, g1->grant.deadline_us);
  EXPECT_EQ(in_flight[1].frame, 2u);
  EXPECT_EQ(in_flight[1].deadline_us, g2->grant.deadline_us);

  everyoneReady(p, 1, {});
  EXPECT_EQ(releaseAll(p), (std::vector<uint64_t>{1}));
  ASSERT_EQ(p.grantsInFlight().size(), 1u);
  EXPECT_EQ(p.grantsInFlight()[0].frame, 2u);
}

TEST(MasterPacingTest, CompositorThatDropsOutOfTheBarrierIsNotWaitedForUntilItReturns) {
  const auto c = twoByTwo();
  MasterPacing p(c);
  joinEveryone(p, c);
  ASSERT_EQ(grantAll(p), (std::vector<uint64_t>{1, 2}));

  // Compositor 2 dies: frame 1 is released without it.
  p.compositorLeft(2);
  everyoneReady(p, 1, {1});
  EXPECT_EQ(releaseAll(p), (std::vector<uint64_t>{1}));
  EXPECT_EQ(grantAll(p), (std::vector<uint64_t>{3}));

  // It comes back having presented frame 1: it gets frames 2 and 3, and is waited for again.
  EXPECT_FALSE(p.compositorJoined(2, 1));
  const auto in_flight = p.grantsInFlight();
  ASSERT_EQ(in_flight.size(), 2u);
  EXPECT_EQ(in_flight[0].frame, 2u);
  EXPECT_EQ(in_flight[1].frame, 3u);
  everyoneReady(p, 2, {1});
  EXPECT_FALSE(p.nextRelease(kT0).has_value()) << "compositor 2 is part of the barrier again";
  p.swapReady(2, 2);
  EXPECT_EQ(releaseAll(p), (std::vector<uint64_t>{2}));
}

TEST(MasterPacingTest, GovernorIsFedTheTimeBetweenConsecutiveReleasesAndSetsTheGrantsStep) {
  MasterPacingConfig c;
  c.frames_in_flight = 1;
  c.renderers = {0};
  c.governor.target_ms = 10;
  c.governor.levels = 3;
  c.governor.frames_in_flight = 1;
  MasterPacing p(c);
  p.rendererJoined(0, 0);
  ASSERT_TRUE(p.tryStart(false).has_value());

  // Frames 100 ms apart against a 10 ms budget: two over budget drop quality at once.
  std::vector<std::optional<GovernorFeed>> feeds;
  uint64_t now = kT0;
  for (uint64_t frame = 1; frame <= 3; ++frame) {
    const auto g = p.nextGrant(now);
    ASSERT_TRUE(g.has_value());
    ASSERT_EQ(g->grant.frame, frame);
    EXPECT_EQ(g->grant.quality_step, 0u);
    p.swapReady(frame, 0);
    const auto r = p.nextRelease(now);
    ASSERT_TRUE(r.has_value());
    feeds.push_back(r->governor);
    now += 100 * kMs;
  }
  EXPECT_FALSE(feeds[0].has_value()) << "the first release has no frame before it";
  ASSERT_TRUE(feeds[1].has_value());
  EXPECT_EQ(feeds[1]->step_before, 0u);
  EXPECT_EQ(feeds[1]->step_after, 0u) << "one frame over budget is not yet a drop";
  EXPECT_DOUBLE_EQ(feeds[1]->smoothed_ms, 100.0);
  ASSERT_TRUE(feeds[2].has_value());
  EXPECT_EQ(feeds[2]->step_before, 0u);
  EXPECT_GT(feeds[2]->step_after, 0u);
  EXPECT_EQ(p.qualityStep(), feeds[2]->step_after);
  const auto g4 = p.nextGrant(now);
  ASSERT_TRUE(g4.has_value());
  EXPECT_EQ(g4->grant.quality_step, feeds[2]->step_after) << "grants carry the new step";

  // A release at the same instant as the one before is no measure.
  p.swapReady(4, 0);
  const auto r4 = p.nextRelease(now - 100 * kMs);
  ASSERT_TRUE(r4.has_value());
  EXPECT_FALSE(r4->governor.has_value());
}

TEST(MasterPacingTest, GovernorStartsOverAfterAGapInTheFrameNumbers) {
  MasterPacingConfig c;
  c.frames_in_flight = 1;
  c.renderers = {0};
  c.governor.target_ms = 10;
  MasterPacing p(c);
  p.rendererJoined(0, 0);
  ASSERT_TRUE(p.tryStart(false).has_value());
  ASSERT_EQ(grantAll(p), (std::vector<uint64_t>{1}));
  p.swapReady(1, 0);
  ASSERT_EQ(releaseAll(p, kT0), (std::vector<uint64_t>{1}));

  // A renderer saw frame 50 under an earlier master: grants jump to 51.
  p.rendererJoined(0, 50);
  const auto g = p.nextGrant(kT0);
  ASSERT_TRUE(g.has_value());
  ASSERT_EQ(g->grant.frame, 51u);
  p.swapReady(51, 0);
  const auto r = p.nextRelease(kT0 + 20 * kMs);
  ASSERT_TRUE(r.has_value());
  EXPECT_FALSE(r->governor.has_value()) << "frame 51 does not follow frame 1";
  ASSERT_EQ(grantAll(p), (std::vector<uint64_t>{52}));
  p.swapReady(52, 0);
  const auto r52 = p.nextRelease(kT0 + 40 * kMs);
  ASSERT_TRUE(r52.has_value());
  ASSERT_TRUE(r52->governor.has_value());
  EXPECT_DOUBLE_EQ(r52->governor->smoothed_ms, 20.0);
}

TEST(MasterPacingTest, WithoutABudgetEveryGrantIsAtFullQuality) {
  MasterPacingConfig c;
  c.frames_in_flight = 1;
  MasterPacing p(c);
  ASSERT_TRUE(p.tryStart(false).has_value());
  uint64_t now = kT0;
  for (uint64_t frame = 1; frame <= 5; ++frame) {
    const auto g = p.nextGrant(now);
    ASSERT_TRUE(g.has_value());
    EXPECT_EQ(g->grant.quality_step, 0u);
    p.swapReady(frame, 0);
    ASSERT_TRUE(p.nextRelease(now).has_value());
    now += 1000 * kMs;
  }
}

TEST(MasterPacingTest, ForcedStartWaitsForTheFirstRenderer) {
  MasterPacing p(twoByTwo());
  p.compositorJoined(1, 0);
  EXPECT_FALSE(p.tryStart(/*forced=*/true).has_value()) << "no renderer has joined";
  EXPECT_FALSE(p.started());
  EXPECT_TRUE(p.waitingForARenderer());
  EXPECT_FALSE(p.nextGrant(kT0).has_value()) << "no frame is numbered for nobody";
  p.compositorJoined(2, 0);
  EXPECT_FALSE(p.tryStart(false).has_value()) << "compositors alone are not enough";
  // The first renderer's Hello starts the wall: the forced start is remembered.
  p.rendererJoined(1, 0);
  const auto report = p.tryStart(false);
  ASSERT_TRUE(report.has_value());
  EXPECT_EQ(report->missing_renderers, (std::vector<uint32_t>{0}));
  EXPECT_TRUE(report->missing_compositors.empty());
  EXPECT_FALSE(p.waitingForARenderer());
  EXPECT_EQ(grantAll(p), (std::vector<uint64_t>{1, 2}));
}

TEST(MasterPacingTest, ForcedStartCountsOnlyARendererStillConnected) {
  MasterPacing p(twoByTwo());
  p.rendererJoined(0, 0);
  p.rendererLeft(0);
  EXPECT_FALSE(p.tryStart(/*forced=*/true).has_value());
  EXPECT_TRUE(p.waitingForARenderer());
  p.rendererJoined(0, 0);
  EXPECT_TRUE(p.tryStart(false).has_value());
}

TEST(MasterPacingTest, ForcedStartOfAWallWithoutRenderersIsAtOnce) {
  auto c = twoByTwo();
  c.renderers = {};
  MasterPacing p(c);
  const auto report = p.tryStart(/*forced=*/true);
  ASSERT_TRUE(report.has_value());
  EXPECT_EQ(report->missing_compositors, (std::vector<uint32_t>{1, 2}));
  EXPECT_FALSE(p.waitingForARenderer());
}

TEST(MasterPacingTest, SwapReadyOfAFrameNeverGrantedOrOfNoFrameIsOutOfProtocol) {
  const auto c = twoByTwo();
  MasterPacing p(c);
  joinEveryone(p, c);
  ASSERT_EQ(grantAll(p), (std::vector<uint64_t>{1, 2}));
  EXPECT_EQ(p.swapReady(3, 1), SwapReadyCheck::kNotGranted);
  EXPECT_EQ(p.swapReady(0, 1), SwapReadyCheck::kNoFrame);
  EXPECT_EQ(p.swapReady(pacing::kMaxFrameNumber + 1, 1), SwapReadyCheck::kNoFrame);
  EXPECT_EQ(p.swapReady(UINT64_MAX, 2), SwapReadyCheck::kNoFrame);
  EXPECT_EQ(p.barrierFramesHeld(), 2u) << "the frames in flight only";
  EXPECT_EQ(p.swapReady(1, 0), SwapReadyCheck::kAccepted);
  EXPECT_EQ(p.swapReady(1, 1), SwapReadyCheck::kAccepted);
  EXPECT_EQ(p.swapReady(1, 2), SwapReadyCheck::kAccepted);
  EXPECT_EQ(releaseAll(p), (std::vector<uint64_t>{1}));
  EXPECT_EQ(p.swapReady(1, 2), SwapReadyCheck::kIgnored) << "released already";
  p.compositorLeft(2);
  EXPECT_EQ(p.swapReady(2, 2), SwapReadyCheck::kIgnored) << "not waited for";
  EXPECT_EQ(grantAll(p), (std::vector<uint64_t>{3}));
  EXPECT_EQ(p.swapReady(3, 1), SwapReadyCheck::kAccepted) << "granted now";
}

TEST(MasterPacingTest, SwapReadyOfAFrameNumberedBeforeThisMasterIsIgnored) {
  auto c = twoByTwo();
  c.compositors = {1};
  MasterPacing p(c);
  p.rendererJoined(0, 0);
  p.rendererJoined(1, 0);
  p.compositorJoined(1, 700);
  ASSERT_TRUE(p.tryStart(false).has_value());
  // Before the first grant: it resends what it holds of the old numbering.
  EXPECT_EQ(p.swapReady(699, 1), SwapReadyCheck::kIgnored);
  EXPECT_EQ(p.swapReady(700, 1), SwapReadyCheck::kIgnored);
  EXPECT_EQ(p.swapReady(701, 1), SwapReadyCheck::kNotGranted);
  ASSERT_EQ(grantAll(p), (std::vector<uint64_t>{701, 702}));
  EXPECT_EQ(p.swapReady(700, 1), SwapReadyCheck::kIgnored);
  EXPECT_EQ(p.swapReady(701, 1), SwapReadyCheck::kAccepted);
  EXPECT_EQ(p.swapReady(703, 1), SwapReadyCheck::kNotGranted);
}

TEST(MasterPacingTest, FloodOfRisingSwapReadysHoldsNoMoreThanTheFramesInFlight) {
  const auto c = twoByTwo();
  MasterPacing p(c);
  joinEveryone(p, c);
  ASSERT_EQ(grantAll(p), (std::vector<uint64_t>{1, 2}));
  uint64_t refused = 0;
  for (uint64_t frame = 1; frame <= 100'000; ++frame) {
    if (p.swapReady(frame, 1) == SwapReadyCheck::kNotGranted) ++refused;
    ASSERT_LE(p.barrierFramesHeld(), 2u) << "frame " << frame;
  }
  EXPECT_EQ(refused, 100'000u - 2);
  // The wall goes on: frames 1 and 2 wait only for the others.
  everyoneReady(p, 1, {2});
  everyoneReady(p, 2, {2});
  EXPECT_EQ(releaseAll(p), (std::vector<uint64_t>{1, 2}));
}

TEST(MasterPacingTest, SilentCompositorIsDroppedAtTheBarrierDeadlineAndRejoinsWhenInStep) {
  const auto c = twoByTwo();  // deadline 500 ms: the barrier waits 500 + 2000 ms after a grant
  MasterPacing p(c);
  joinEveryone(p, c);
  ASSERT_EQ(grantAll(p), (std::vector<uint64_t>{1, 2}));
  const uint64_t barrier_deadline = kT0 + (500 + kMinBarrierGraceMs) * kMs;
  EXPECT_EQ(p.nextBarrierDeadline(), barrier_deadline);

  // Compositor 2 proved itself and then says nothing.
  everyoneReady(p, 1, {1});
  EXPECT_FALSE(p.nextRelease(barrier_deadline - 1).has_value()) << "it still has time";
  const auto r1 = p.nextRelease(barrier_deadline);
  ASSERT_TRUE(r1.has_value());
  EXPECT_EQ(r1->frame, 1u);
  EXPECT_EQ(r1->missing_compositors, (std::vector<uint32_t>{2}));
  EXPECT_EQ(r1->timed_out, (std::vector<uint32_t>{2}));
  EXPECT_FALSE(r1->governor.has_value());
  EXPECT_EQ(p.droppedCompositors(), (std::vector<uint32_t>{2}));

  // The frames after it do not wait: frame 2 goes as soon as the others composited it.
  everyoneReady(p, 2, {1});
  const auto r2 = p.nextRelease(barrier_deadline + 1);
  ASSERT_TRUE(r2.has_value());
  EXPECT_EQ(r2->frame, 2u);
  EXPECT_EQ(r2->missing_compositors, (std::vector<uint32_t>{2}));
  EXPECT_TRUE(r2->timed_out.empty());
  ASSERT_EQ(grantAll(p, barrier_deadline + 1), (std::vector<uint64_t>{3, 4}));

  // It answers again, in step: frame 3 is whole, and frame 4 waits for it once more.
  EXPECT_EQ(p.swapReady(3, 2), SwapReadyCheck::kAccepted);
  EXPECT_TRUE(p.droppedCompositors().empty());
  everyoneReady(p, 3, {1});
  const auto r3 = p.nextRelease(barrier_deadline + 2);
  ASSERT_TRUE(r3.has_value());
  EXPECT_TRUE(r3->missing_compositors.empty());
  everyoneReady(p, 4, {1});
  EXPECT_FALSE(p.nextRelease(barrier_deadline + 2).has_value());
  p.swapReady(4, 2);
  EXPECT_EQ(releaseAll(p, barrier_deadline + 2), (std::vector<uint64_t>{4}));
}

TEST(MasterPacingTest, SlowButLiveCompositorIsWaitedForThroughTheGrace) {
  auto c = twoByTwo();
  c.compositors = {1};
  c.deadline_ms = 3000;  // a long compositing deadline: the grace is that long too
  MasterPacing p(c);
  p.rendererJoined(0, 0);
  p.rendererJoined(1, 0);
  p.compositorJoined(1, 0);
  ASSERT_TRUE(p.tryStart(false).has_value());
  ASSERT_EQ(grantAll(p), (std::vector<uint64_t>{1, 2}));
  EXPECT_EQ(p.nextBarrierDeadline(), kT0 + 6000 * kMs);
  p.swapReady(1, 0);
  EXPECT_FALSE(p.nextRelease(kT0 + 5999 * kMs).has_value());
  p.swapReady(1, 1);  // composited long after its compositing deadline, within the grace
  const auto r = p.nextRelease(kT0 + 5999 * kMs);
  ASSERT_TRUE(r.has_value());
  EXPECT_TRUE(r->missing_compositors.empty());
  EXPECT_TRUE(p.droppedCompositors().empty());
}

TEST(MasterPacingTest, GovernorIsNotFedAFrameThatWaitedForItsBarrierDeadline) {
  auto c = twoByTwo();
  c.compositors = {1};
  c.governor.target_ms = 10;
  MasterPacing p(c);
  p.rendererJoined(0, 0);
  p.rendererJoined(1, 0);
  p.compositorJoined(1, 0);
  ASSERT_TRUE(p.tryStart(false).has_value());
  ASSERT_EQ(grantAll(p), (std::vector<uint64_t>{1, 2}));
  everyoneReady(p, 1, {1});
  ASSERT_EQ(releaseAll(p, kT0), (std::vector<uint64_t>{1}));
  p.swapReady(2, 0);  // compositor 1 goes silent
  const auto r2 = p.nextRelease(kT0 + (500 + kMinBarrierGraceMs) * kMs);
  ASSERT_TRUE(r2.has_value());
  EXPECT_EQ(r2->timed_out, (std::vector<uint32_t>{1}));
  EXPECT_FALSE(r2->governor.has_value()) << "its time is the wait, not the quality's cost";
  EXPECT_EQ(p.qualityStep(), 0u);
}

// --max-fps: grants at least the least interval apart, even with room in the window; the time
// the next one is due is the caller's timer, and there is none while nothing is held back.
TEST(MasterPacingTest, AMaximumFrameRateSpacesTheGrantsAndSaysWhenTheNextIsDue) {
  MasterPacingConfig c = twoByTwo();
  c.min_grant_interval_us = minGrantIntervalUs(50.0);  // 20 ms
  EXPECT_EQ(c.min_grant_interval_us, 20 * kMs);
  MasterPacing p(c);
  joinEveryone(p, c);
  EXPECT_FALSE(p.nextGrantDue(kT0).has_value()) << "nothing granted yet";
  EXPECT_EQ(grantAll(p, kT0), (std::vector<uint64_t>{1})) << "D = 2, but 20 ms apart";
  EXPECT_EQ(p.nextGrantDue(kT0 + 5 * kMs), kT0 + 20 * kMs);
  EXPECT_TRUE(grantAll(p, kT0 + 19 * kMs).empty());
  EXPECT_EQ(grantAll(p, kT0 + 20 * kMs), (std::vector<uint64_t>{2}));
  // The window is full now: at 40 ms nothing is held back by the cap any more, so no timer.
  EXPECT_TRUE(grantAll(p, kT0 + 40 * kMs).empty());
  EXPECT_FALSE(p.nextGrantDue(kT0 + 40 * kMs).has_value());
  everyoneReady(p, 1, c.compositors);
  EXPECT_EQ(releaseAll(p, kT0 + 41 * kMs), (std::vector<uint64_t>{1}));
  EXPECT_EQ(grantAll(p, kT0 + 41 * kMs), (std::vector<uint64_t>{3}));
  EXPECT_EQ(minGrantIntervalUs(0), 0u);
  EXPECT_EQ(minGrantIntervalUs(-1), 0u);
}

// Without a cap, every slot of the window is granted at once, as before.
TEST(MasterPacingTest, WithoutAMaximumFrameRateTheWindowFillsAtOnce) {
  MasterPacing p(twoByTwo());
  joinEveryone(p, twoByTwo());
  EXPECT_EQ(grantAll(p, kT0), (std::vector<uint64_t>{1, 2}));
  EXPECT_FALSE(p.nextGrantDue(kT0).has_value());
}

}  // namespace
}  // namespace metawall::compositord

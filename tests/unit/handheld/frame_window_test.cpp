// The frame window of a handheld that follows the wall (handheld/ frame_window.h): which frames
// each tick sends as stated's newest latched frame moves, when stated restarts or its stream is
// lost, and at the path's end.
#include "metawall/handheld/frame_window.h"

#include <gtest/gtest.h>

#include <cstdint>
#include <set>
#include <vector>

namespace metawall::handheld {
namespace {

using Frames = std::vector<uint64_t>;

Frames tick(FrameWindow& w) {
  Frames out;
  w.tick(out);
  return out;
}

// Every frame the next `ticks` ticks send, in order.
Frames ticks(FrameWindow& w, int n) {
  Frames all;
  for (int i = 0; i < n; ++i) {
    const Frames one = tick(w);
    all.insert(all.end(), one.begin(), one.end());
  }
  return all;
}

Frames range(uint64_t from, uint64_t to) {
  Frames f;
  for (uint64_t i = from; i <= to; ++i) f.push_back(i);
  return f;
}

TEST(FrameWindowTest, FillsTheWindowAFewPacketsATickThenKeepsItFresh) {
  FrameWindow w({.last_frame = 10000, .window = 8, .max_per_tick = 3});
  // Before stated said anything: as if nothing were latched.
  EXPECT_EQ(tick(w), (Frames{1, 2, 3}));
  EXPECT_EQ(tick(w), (Frames{4, 5, 6}));
  EXPECT_EQ(tick(w), (Frames{7, 8}));
  EXPECT_EQ(w.nextFrame(), 9u);
  // Full: one frame of the window again per tick, round robin, never beyond it.
  EXPECT_EQ(ticks(w, 10), (Frames{1, 2, 3, 4, 5, 6, 7, 8, 1, 2}));
}

TEST(FrameWindowTest, NeverSendsBeyondTheNewestLatchedFramePlusTheWindow) {
  FrameWindow w({.last_frame = 100000, .window = 256, .max_per_tick = 32});
  w.reconnected();
  w.onStats(0, 7);
  std::set<uint64_t> sent;
  uint64_t newest = 0;
  // A wall that latches 3 frames between stats answers, a stats answer every 10 ticks.
  for (int round = 0; round < 3000; ++round) {
    for (uint64_t f : ticks(w, 10)) {
      ASSERT_LE(f, newest + 256) << "round " << round;
      ASSERT_GT(f, newest) << "round " << round;
      sent.insert(f);
    }
    newest += 3;
    w.onStats(newest, 7);
  }
  EXPECT_EQ(w.restarts(), 1u);  // the first stats of the stream, none after
  // Every frame the wall latched was sent before it was latched.
  for (uint64_t f = 1; f <= newest; ++f) ASSERT_TRUE(sent.contains(f)) << f;
}

TEST(FrameWindowTest, ANewInstanceGetsTheWindowAgainFromTheFirstFrameNotLatched) {
  FrameWindow w({.last_frame = 10000, .window = 8, .max_per_tick = 4});
  w.reconnected();
  w.onStats(0, 1);
  ticks(w, 2);  // 1..8
  w.onStats(5, 1);
  EXPECT_EQ(ticks(w, 2), (Frames{9, 10, 11, 12, 13}));
  // stated restarted: it lost frames 6..13, and latched none yet.
  w.onStats(0, 2);
  EXPECT_EQ(w.restarts(), 2u);
  EXPECT_EQ(ticks(w, 2), (Frames{1, 2, 3, 4, 5, 6, 7, 8}));
  // A restarted stated that latched frames already (the renderers asked before the window came):
  // from the first one it did not latch.
  w.onStats(40, 3);
  EXPECT_EQ(ticks(w, 2), (Frames{41, 42, 43, 44, 45, 46, 47, 48}));
}

TEST(FrameWindowTest, TheFirstStatsOfAStreamStartTheWindowAgain) {
  FrameWindow w({.last_frame = 10000, .window = 6, .max_per_tick = 6});
  w.reconnected();
  w.onStats(0, 9);
  EXPECT_EQ(tick(w), range(1, 6));
  w.onStats(2, 9);
  EXPECT_EQ(tick(w), range(7, 8));
  // The stream was lost: packets sent meanwhile may have gone to a stated that is not there.
  w.reconnected();
  EXPECT_EQ(tick(w), (Frames{3}));  // the window as known: nothing new, one again
  w.onStats(2, 9);                  // the same instance all the same
  EXPECT_EQ(tick(w), range(3, 8));
  EXPECT_EQ(w.restarts(), 2u);
}

TEST(FrameWindowTest, AWallThatStartedOverGetsTheWindowAgain) {
  FrameWindow w({.last_frame = 10000, .window = 4, .max_per_tick = 4});
  w.reconnected();
  w.onStats(100, 5);
  EXPECT_EQ(tick(w), range(101, 104));
  w.onStats(1, 5);  // newest went down: a new run
  EXPECT_EQ(tick(w), range(2, 5));
}

TEST(FrameWindowTest, AWallAheadOfTheHandheldSkipsTheFramesItLatchedWithoutPackets) {
  FrameWindow w({.last_frame = 10000, .window = 4, .max_per_tick = 2});
  w.reconnected();
  w.onStats(0, 5);
  EXPECT_EQ(tick(w), (Frames{1, 2}));
  w.onStats(50, 5);
  EXPECT_EQ(tick(w), (Frames{51, 52}));
  EXPECT_EQ(w.restarts(), 1u);
}

TEST(FrameWindowTest, AtThePathsEndTheLastFrameIsSentAgainAndAfterARestartToo) {
  FrameWindow w({.last_frame = 5, .window = 8, .max_per_tick = 8});
  w.reconnected();
  w.onStats(0, 1);
  EXPECT_EQ(tick(w), range(1, 5));
  EXPECT_EQ(w.top(), 5u);
  w.onStats(5, 1);
  EXPECT_EQ(ticks(w, 3), (Frames{5, 5, 5}));
  w.onStats(300, 1);  // the wall runs on past the path: it shows the last frame
  EXPECT_EQ(ticks(w, 2), (Frames{5, 5}));
  w.onStats(0, 2);  // restarted: the last frame must be pending there again
  EXPECT_EQ(tick(w), range(1, 5));
  w.onStats(301, 3);  // restarted and already past the path's end
  EXPECT_EQ(tick(w), (Frames{5}));
}

TEST(FrameWindowTest, AnyNumberFromStatedStaysInsideThePath) {
  FrameWindow w({.last_frame = 3, .window = 1000, .max_per_tick = 2});
  w.reconnected();
  w.onStats(UINT64_MAX, 1);
  EXPECT_EQ(w.top(), 3u);
  for (uint64_t f : ticks(w, 5)) EXPECT_EQ(f, 3u);
  // No path is longer than the wall's largest frame number, 2^53.
  constexpr uint64_t kMax = uint64_t{1} << 53;
  FrameWindow big({.last_frame = UINT64_MAX, .window = 1000, .max_per_tick = 2});
  EXPECT_EQ(big.options().last_frame, kMax);
  big.reconnected();
  big.onStats(kMax - 3, 1);
  EXPECT_EQ(big.top(), kMax);
  EXPECT_EQ(ticks(big, 3), (Frames{kMax - 2, kMax - 1, kMax, kMax - 2}));
}

TEST(FrameWindowTest, ZeroOptionsAreTakenAsOne) {
  FrameWindow w({.last_frame = 0, .window = 0, .max_per_tick = 0});
  EXPECT_EQ(w.options().last_frame, 1u);
  EXPECT_EQ(ticks(w, 3), (Frames{1, 1, 1}));
}

}  // namespace
}  // namespace metawall::handheld

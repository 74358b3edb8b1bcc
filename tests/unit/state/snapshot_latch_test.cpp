#include "metawall/state/snapshot_latch.h"

#include <gtest/gtest.h>

#include <cstdint>
#include <string>

namespace metawall::state {
namespace {

TEST(SnapshotLatch, KeepsBytesPerFrame) {
  SnapshotLatch latch;
  EXPECT_EQ(latch.find(1), nullptr);
  latch.store(1, "one");
  latch.store(2, "two");
  ASSERT_NE(latch.find(1), nullptr);
  EXPECT_EQ(*latch.find(1), "one");
  EXPECT_EQ(*latch.find(2), "two");
  EXPECT_EQ(latch.newest(), 2u);
}

TEST(SnapshotLatch, KeepsTheLast64AndCallsOlderFramesTooOld) {
  SnapshotLatch latch;
  for (uint64_t f = 1; f <= 100; ++f) latch.store(f, std::to_string(f));
  EXPECT_EQ(latch.size(), kKeptSnapshots);
  EXPECT_EQ(latch.find(36), nullptr);
  ASSERT_NE(latch.find(37), nullptr);
  EXPECT_EQ(*latch.find(37), "37");
  EXPECT_TRUE(latch.tooOld(36));
  EXPECT_TRUE(latch.tooOld(1));
  EXPECT_FALSE(latch.tooOld(37));
  EXPECT_FALSE(latch.tooOld(101));
}

TEST(SnapshotLatch, JumpAheadForgetsFramesThatBecameTooOld) {
  SnapshotLatch latch;
  latch.store(3, "three");
  latch.store(500, "five hundred");
  EXPECT_EQ(latch.find(3), nullptr);
  EXPECT_TRUE(latch.tooOld(3));
  EXPECT_EQ(latch.size(), 1u);
}

TEST(SnapshotLatch, FramesMayBeLatchedOutOfOrderWithinTheWindow) {
  SnapshotLatch latch;
  latch.store(10, "ten");
  EXPECT_FALSE(latch.tooOld(5));
  latch.store(5, "five");
  EXPECT_EQ(*latch.find(5), "five");
  EXPECT_EQ(latch.newest(), 10u);
}

// The window ahead: a first frame when nothing is latched may be any frame number of the wall
// (stated started while the wall ran); after that at most kLatchAhead frames past the newest.
TEST(SnapshotLatch, FramesTooFarAheadOfTheNewestAreRefused) {
  SnapshotLatch latch;
  EXPECT_FALSE(latch.tooFarAhead(1));
  EXPECT_FALSE(latch.tooFarAhead(kMaxFrameNumber));
  EXPECT_TRUE(latch.tooFarAhead(kMaxFrameNumber + 1));
  EXPECT_TRUE(latch.tooFarAhead(UINT64_MAX));
  latch.store(1'000'000, "a million");
  EXPECT_FALSE(latch.tooFarAhead(1'000'000 + kLatchAhead));
  EXPECT_TRUE(latch.tooFarAhead(1'000'000 + kLatchAhead + 1));
  EXPECT_TRUE(latch.tooFarAhead(UINT64_MAX));
  EXPECT_FALSE(latch.tooFarAhead(999'999));  // behind is tooOld's business
  latch.store(kMaxFrameNumber - 1, "near the end");
  EXPECT_FALSE(latch.tooFarAhead(kMaxFrameNumber));
  EXPECT_TRUE(latch.tooFarAhead(kMaxFrameNumber + 1));
}

TEST(SnapshotLatch, FloorIsTheOldestFrameStillLatchable) {
  SnapshotLatch latch;
  EXPECT_EQ(latch.floorAfter(1), 1u);
  EXPECT_EQ(latch.floorAfter(kKeptSnapshots), 1u);
  EXPECT_EQ(latch.floorAfter(100), 100 - kKeptSnapshots + 1);
  latch.store(200, "x");
  EXPECT_EQ(latch.floorAfter(150), 200 - kKeptSnapshots + 1);
  EXPECT_FALSE(latch.tooOld(latch.floorAfter(150)));
  EXPECT_TRUE(latch.tooOld(latch.floorAfter(150) - 1));
}

}  // namespace
}  // namespace metawall::state

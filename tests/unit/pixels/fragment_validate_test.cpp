#include <gtest/gtest.h>

#include <string>

#include "metawall/pixels/composite.h"
#include "metawall/pixels/fragment_codec.h"
#include "test_fragments.h"

namespace metawall::pixels {
namespace {

using testing::addRun;

constexpr FragmentLimits kLimits{1024, 768};

// A valid fragment: rows 10..11 of columns 100..199 at s = 2, two runs.
v1::Fragment validFragment() {
  v1::Fragment f;
  f.set_scale(2);
  f.set_viewport_x(-30);
  f.set_viewport_y(40);
  f.set_x(100);
  f.set_y(10);
  f.set_width(100);
  f.set_height(2);
  addRun(f, 10, 100, {1, 2, 3}, {10, 20, 30});
  addRun(f, 11, 150, {4}, {kFarDepth});
  return f;
}

// The error message of validating `f`, or "" when it is accepted.
std::string refusal(const v1::Fragment& f, const FragmentLimits& limits = kLimits) {
  const core::Status status = validateFragment(f, limits);
  return status.ok() ? std::string() : status.error().message();
}

TEST(FragmentValidation, AcceptsWellFormedFragment) {
  EXPECT_EQ(refusal(validFragment()), "");
}

TEST(FragmentValidation, AcceptsEmptyFragment) {
  v1::Fragment f;
  f.set_scale(1);
  f.set_empty(true);
  EXPECT_EQ(refusal(f), "");
}

TEST(FragmentValidation, RefusesScaleZeroAndAboveTheLimit) {
  v1::Fragment f = validFragment();
  f.set_scale(0);
  EXPECT_EQ(refusal(f), "scale 0 is not within 1..64");
  f.set_scale(65);
  EXPECT_EQ(refusal(f), "scale 65 is not within 1..64");
  f.set_scale(5);
  EXPECT_EQ(refusal(f, {1024, 768, 4}), "scale 5 is not within 1..4");
}

TEST(FragmentValidation, RefusesOriginFarOffTheWall) {
  v1::Fragment f = validFragment();
  f.set_viewport_y(-(kMaxViewportOffset + 1));
  EXPECT_NE(refusal(f).find("viewport origin (-30, -16777217) is beyond"), std::string::npos)
      << refusal(f);
}

TEST(FragmentValidation, RefusesRectangleOutsideTheViewport) {
  v1::Fragment f = validFragment();
  f.set_width(1000);
  EXPECT_EQ(refusal(f), "fragment columns [100, 1100) past the viewport width 1024");
  f = validFragment();
  f.set_y(0xFFFFFFFFu);  // must not wrap around
  EXPECT_EQ(refusal(f), "fragment rows [4294967295, 4294967297) past the viewport height 768");
}

TEST(FragmentValidation, RefusesEmptyFlagWithRuns) {
  v1::Fragment f = validFragment();
  f.set_empty(true);
  EXPECT_EQ(refusal(f), "fragment marked empty carries 2 runs");
}

TEST(FragmentValidation, RefusesRunPastTheViewportHeight) {
  v1::Fragment f = validFragment();
  f.set_height(758);
  f.mutable_runs(1)->set_y(900);
  EXPECT_EQ(refusal(f), "run 1 at y=900 past the viewport height 768");
}

TEST(FragmentValidation, RefusesRunOutsideTheFragmentRows) {
  v1::Fragment f = validFragment();
  f.mutable_runs(0)->set_y(9);
  EXPECT_EQ(refusal(f), "run 0 at y=9 outside the fragment rows [10, 12)");
}

TEST(FragmentValidation, RefusesRunOutsideTheFragmentColumns) {
  v1::Fragment f = validFragment();
  f.mutable_runs(1)->set_x(199);
  f.mutable_runs(1)->set_rgba(std::string(8, 'a'));
  f.mutable_runs(1)->set_depth(std::string(8, '\0'));
  EXPECT_EQ(refusal(f),
            "run 1 at y=11 covers columns [199, 201) outside the fragment columns "
            "[100, 200)");
  f.mutable_runs(1)->set_x(99);
  EXPECT_EQ(refusal(f),
            "run 1 at y=11 covers columns [99, 101) outside the fragment columns "
            "[100, 200)");
  f.mutable_runs(1)->set_x(0xFFFFFFFFu);  // x + n must not wrap around
  EXPECT_NE(refusal(f).find("covers columns [4294967295, 4294967297)"), std::string::npos);
}

TEST(FragmentValidation, RefusesRgbaThatIsNotWholePixels) {
  v1::Fragment f = validFragment();
  f.mutable_runs(0)->mutable_rgba()->push_back('x');
  EXPECT_EQ(refusal(f), "run 0 at y=10 has 13 rgba bytes, not a multiple of 4");
}

TEST(FragmentValidation, RefusesRunWithoutPixels) {
  v1::Fragment f = validFragment();
  f.mutable_runs(1)->clear_rgba();
  f.mutable_runs(1)->clear_depth();
  EXPECT_EQ(refusal(f), "run 1 at y=11 has no pixels");
}

TEST(FragmentValidation, RefusesDepthOfAnotherPixelCount) {
  v1::Fragment f = validFragment();
  f.mutable_runs(0)->mutable_depth()->resize(8);
  EXPECT_EQ(refusal(f), "run 0 at y=10 has 3 pixels of rgba but 8 depth bytes (want 12)");
  f.mutable_runs(0)->mutable_depth()->resize(13);
  EXPECT_EQ(refusal(f), "run 0 at y=10 has 3 pixels of rgba but 13 depth bytes (want 12)");
}

TEST(FragmentValidation, RefusesRunsOutOfOrderOrOverlapping) {
  v1::Fragment f = validFragment();
  addRun(f, 11, 150, {5}, {1});  // same start as run 1
  EXPECT_EQ(refusal(f),
            "run 2 at y=11 x=150 overlaps or precedes run 1 (runs must be in "
            "row-major order without overlap)");
  f = validFragment();
  addRun(f, 10, 180, {5}, {1});  // back to an earlier row
  EXPECT_NE(refusal(f).find("run 2 at y=10 x=180 overlaps or precedes run 1"), std::string::npos);
  f = validFragment();
  addRun(f, 11, 151, {5}, {1});  // adjacent is fine
  EXPECT_EQ(refusal(f), "");
}

TEST(FragmentValidation, RefusesDepthBeyondTwentyFourBits) {
  v1::Fragment f = validFragment();
  addRun(f, 11, 160, {1, 2, 3}, {0, 5, kFarDepth + 1});
  EXPECT_EQ(refusal(f), "run 2 at y=11 has depth 0x1000000 at x=162, past the far value 0xffffff");
}

TEST(FragmentValidation, RefusesTooManyClipsAndClipsOffTheWall) {
  v1::Fragment f = validFragment();
  testing::addClip(f, -10, 0, 20, 30);
  EXPECT_EQ(refusal(f), "");
  testing::addClip(f, 0, 0, -1, 3);
  EXPECT_EQ(refusal(f), "clip 1 (0, 0) -1x3 is not within ±16777216 wall pixels");
  f.mutable_clips()->RemoveLast();
  testing::addClip(f, kMaxViewportOffset, 0, 1, 1);
  EXPECT_EQ(refusal(f), "clip 1 (16777216, 0) 1x1 is not within ±16777216 wall pixels");
  f.clear_clips();
  for (int i = 0; i <= kMaxFragmentClips; ++i) testing::addClip(f, i, i, 1, 1);
  EXPECT_EQ(refusal(f), "17 clip rectangles, at most 16");
}

TEST(FragmentValidation, RefusesImpossibleLimits) {
  EXPECT_NE(refusal(validFragment(), {0, 768}).find("fragment limits"), std::string::npos);
  EXPECT_NE(refusal(validFragment(), {1024, 768, 0}).find("fragment limits"), std::string::npos);
}

// Every prefix of a serialized fragment either fails to parse, is refused, or is safe to
// composite (run under ASan this catches over-reads).
TEST(FragmentValidation, TruncatedFragmentsAreRefusedOrSafe) {
  std::string bytes;
  ASSERT_TRUE(validFragment().SerializeToString(&bytes));
  TileBuffer tile(64, 16);
  for (size_t n = 0; n <= bytes.size(); ++n) {
    v1::Fragment f;
    if (!f.ParseFromArray(bytes.data(), static_cast<int>(n))) continue;
    if (!validateFragment(f, kLimits).ok()) continue;
    tile.clear(0);
    compositeFragment(f, {150, 60, 64, 16}, tile);
  }
}

}  // namespace
}  // namespace metawall::pixels

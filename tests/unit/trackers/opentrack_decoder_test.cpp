// decodeOpenTrack: OpenTrack's "UDP over network" datagrams into head poses, and the wall frame.
#include "metawall/trackers/opentrack_decoder.h"

#include <gtest/gtest.h>

#include <array>
#include <bit>
#include <cmath>
#include <limits>
#include <vector>

namespace metawall::trackers {
namespace {

// Six doubles, little-endian, as OpenTrack sends them.
std::vector<std::byte> datagram(std::array<double, 6> v) {
  std::vector<std::byte> out;
  for (const double d : v) {
    const auto bits = std::bit_cast<uint64_t>(d);
    for (int i = 0; i < 8; ++i) out.push_back(static_cast<std::byte>((bits >> (8 * i)) & 0xff));
  }
  return out;
}

std::optional<TrackerPose> decode(const std::vector<std::byte>& d, OpenTrackDrop& why) {
  return decodeOpenTrack(d, d.size(), why);
}

TEST(OpenTrackDecoder, SixDoublesAreAPoseInMetres) {
  OpenTrackDrop why{};
  const auto pose = decode(datagram({12.5, -30, 250, 10, -20, 5.5}), why);
  ASSERT_TRUE(pose);
  EXPECT_DOUBLE_EQ(pose->x_m, 0.125);
  EXPECT_DOUBLE_EQ(pose->y_m, -0.30);
  EXPECT_DOUBLE_EQ(pose->z_m, 2.5);
  EXPECT_DOUBLE_EQ(pose->yaw_deg, 10);
  EXPECT_DOUBLE_EQ(pose->pitch_deg, -20);
  EXPECT_DOUBLE_EQ(pose->roll_deg, 5.5);
}

TEST(OpenTrackDecoder, TruncatedAndOversizedAreDropped) {
  auto d = datagram({1, 2, 3, 4, 5, 6});
  OpenTrackDrop why{};
  auto shorter = d;
  shorter.pop_back();
  EXPECT_FALSE(decode(shorter, why));
  EXPECT_EQ(why, OpenTrackDrop::kTruncated);
  EXPECT_FALSE(decode({}, why));
  EXPECT_EQ(why, OpenTrackDrop::kTruncated);
  auto longer = d;
  longer.push_back(std::byte{0});
  EXPECT_FALSE(decode(longer, why));
  EXPECT_EQ(why, OpenTrackDrop::kOversized);
  // A datagram the socket cut short: its real size says oversized.
  EXPECT_FALSE(decodeOpenTrack(d, 4096, why));
  EXPECT_EQ(why, OpenTrackDrop::kOversized);
}

TEST(OpenTrackDecoder, NonFiniteValuesAreDropped) {
  const double nan = std::numeric_limits<double>::quiet_NaN();
  const double inf = std::numeric_limits<double>::infinity();
  for (int i = 0; i < 6; ++i) {
    for (const double bad : {nan, inf, -inf}) {
      std::array<double, 6> v{1, 2, 3, 4, 5, 6};
      v[static_cast<size_t>(i)] = bad;
      OpenTrackDrop why{};
      EXPECT_FALSE(decode(datagram(v), why)) << i;
      EXPECT_EQ(why, OpenTrackDrop::kNonFinite) << i;
    }
  }
}

TEST(OpenTrackDecoder, AbsurdValuesAreDropped) {
  OpenTrackDrop why{};
  EXPECT_FALSE(decode(datagram({10001, 0, 0, 0, 0, 0}), why));  // 100.01 m
  EXPECT_EQ(why, OpenTrackDrop::kOutOfRange);
  EXPECT_FALSE(decode(datagram({6000, 6000, 6000, 0, 0, 0}), why));  // 104 m away
  EXPECT_EQ(why, OpenTrackDrop::kOutOfRange);
  EXPECT_FALSE(decode(datagram({0, 0, 0, 360.5, 0, 0}), why));
  EXPECT_EQ(why, OpenTrackDrop::kOutOfRange);
  EXPECT_FALSE(decode(datagram({0, 0, 0, 0, -361, 0}), why));
  EXPECT_EQ(why, OpenTrackDrop::kOutOfRange);
  EXPECT_FALSE(decode(datagram({0, 0, 0, 0, 0, 1e300}), why));
  EXPECT_EQ(why, OpenTrackDrop::kOutOfRange);
  EXPECT_TRUE(decode(datagram({10000, 0, 0, 360, -360, 0}), why));  // the bounds are in
}

TEST(OpenTrackDecoder, TheWallFrameMovesAndTurnsThePosition) {
  v1::HeadFrame frame;
  frame.set_origin_x_m(1.0);
  frame.set_origin_y_m(-0.5);
  frame.set_origin_z_m(2.0);
  frame.set_axes("-x,z,y");
  const auto transform = wall::headTransformOf(frame);
  ASSERT_TRUE(transform);
  const TrackerPose tracker{0.1, 0.2, 0.3, 10, 20, 30};
  const TrackerPose p = toWallFrame(*transform, tracker);
  EXPECT_NEAR(p.x_m, 1.0 - 0.1, 1e-12);
  EXPECT_NEAR(p.y_m, -0.5 + 0.3, 1e-12);
  EXPECT_NEAR(p.z_m, 2.0 + 0.2, 1e-12);
  EXPECT_EQ(p.yaw_deg, 10);
  EXPECT_EQ(p.pitch_deg, 20);
  EXPECT_EQ(p.roll_deg, 30);
  // No head_frame: the tracker's frame is the wall's.
  const auto identity = wall::headTransformOf(v1::HeadFrame{});
  ASSERT_TRUE(identity);
  const TrackerPose same = toWallFrame(*identity, tracker);
  EXPECT_DOUBLE_EQ(same.x_m, 0.1);
  EXPECT_DOUBLE_EQ(same.y_m, 0.2);
  EXPECT_DOUBLE_EQ(same.z_m, 0.3);
}

TEST(OpenTrackDecoder, EveryReasonHasAName) {
  EXPECT_EQ(openTrackDropName(OpenTrackDrop::kTruncated), "truncated");
  EXPECT_EQ(openTrackDropName(OpenTrackDrop::kOversized), "oversized");
  EXPECT_EQ(openTrackDropName(OpenTrackDrop::kNonFinite), "non_finite");
  EXPECT_EQ(openTrackDropName(OpenTrackDrop::kOutOfRange), "out_of_range");
}

}  // namespace
}  // namespace metawall::trackers

#include "metawall/trackers/opentrack_decoder.h"

#include <bit>
#include <cmath>

namespace metawall::trackers {

namespace {

double littleEndianDouble(const std::byte* p) {
  uint64_t bits = 0;
  for (int i = 7; i >= 0; --i) bits = (bits << 8) | std::to_integer<uint64_t>(p[i]);
  return std::bit_cast<double>(bits);
}

}  // namespace

std::string_view openTrackDropName(OpenTrackDrop reason) {
  switch (reason) {
    case OpenTrackDrop::kTruncated:
      return "truncated";
    case OpenTrackDrop::kOversized:
      return "oversized";
    case OpenTrackDrop::kNonFinite:
      return "non_finite";
    case OpenTrackDrop::kOutOfRange:
      return "out_of_range";
    case OpenTrackDrop::kCount:
      break;
  }
  return "unknown";
}

std::optional<TrackerPose> decodeOpenTrack(std::span<const std::byte> datagram, size_t size,
                                           OpenTrackDrop& why) {
  if (size > kOpenTrackDatagramBytes) {
    why = OpenTrackDrop::kOversized;
    return std::nullopt;
  }
  if (size < kOpenTrackDatagramBytes || datagram.size() < kOpenTrackDatagramBytes) {
    why = OpenTrackDrop::kTruncated;
    return std::nullopt;
  }
  double v[6];
  for (int i = 0; i < 6; ++i) v[i] = littleEndianDouble(datagram.data() + 8 * i);
  for (const double d : v) {
    if (!std::isfinite(d)) {
      why = OpenTrackDrop::kNonFinite;
      return std::nullopt;
    }
  }
  TrackerPose pose{v[0] / 100.0, v[1] / 100.0, v[2] / 100.0, v[3], v[4], v[5]};
  if (std::hypot(pose.x_m, pose.y_m, pose.z_m) > kMaxPositionM) {
    why = OpenTrackDrop::kOutOfRange;
    return std::nullopt;
  }
  for (const double a : {pose.yaw_deg, pose.pitch_deg, pose.roll_deg}) {
    if (std::abs(a) > kMaxAngleDeg) {
      why = OpenTrackDrop::kOutOfRange;
      return std::nullopt;
    }
  }
  return pose;
}

TrackerPose toWallFrame(const wall::HeadTransform& transform, const TrackerPose& pose) {
  const glm::dvec3 p = wall::toWallFrame(transform, glm::dvec3(pose.x_m, pose.y_m, pose.z_m));
  TrackerPose out = pose;
  out.x_m = p.x;
  out.y_m = p.y;
  out.z_m = p.z;
  return out;
}

}  // namespace metawall::trackers

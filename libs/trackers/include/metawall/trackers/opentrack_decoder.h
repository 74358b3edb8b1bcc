// OpenTrack's "UDP over network" output decoded into a head pose for metawall-bridge. Pure. One
// datagram per sample: six little-endian IEEE doubles x, y, z (centimetres, the tracker's frame)
// and yaw, pitch, roll (degrees); anything else is dropped under a reason the bridge counts.
#pragma once

#include <cstddef>
#include <cstdint>
#include <optional>
#include <span>
#include <string_view>

#include "metawall/wall/head_frame.h"

namespace metawall::trackers {

inline constexpr size_t kOpenTrackDatagramBytes = 48;
// Positions farther than this from the tracker, and angles beyond +-kMaxAngleDeg, are not a head.
inline constexpr double kMaxPositionM = 100.0;
inline constexpr double kMaxAngleDeg = 360.0;

enum class OpenTrackDrop {
  kTruncated,   // shorter than 48 bytes
  kOversized,   // longer than 48 bytes
  kNonFinite,   // NaN or infinity in any of the six
  kOutOfRange,  // |position| > kMaxPositionM, or an angle beyond +-kMaxAngleDeg
  kCount,       // number of reasons, not a reason
};
inline constexpr size_t kOpenTrackDropCount = static_cast<size_t>(OpenTrackDrop::kCount);

// Metric label: "truncated", "oversized", "non_finite", "out_of_range".
std::string_view openTrackDropName(OpenTrackDrop reason);

// A head pose in the tracker's frame, metres and degrees.
struct TrackerPose {
  double x_m = 0, y_m = 0, z_m = 0;
  double yaw_deg = 0, pitch_deg = 0, roll_deg = 0;
};

// The pose in `datagram` (`size` is the datagram's real length, which may exceed the bytes kept
// in `datagram`), or nullopt with `why` set.
std::optional<TrackerPose> decodeOpenTrack(std::span<const std::byte> datagram, size_t size,
                                           OpenTrackDrop& why);

// The pose's position in the wall's frame (head_frame.h); the angles as the tracker gave them.
TrackerPose toWallFrame(const wall::HeadTransform& transform, const TrackerPose& pose);

}  // namespace metawall::trackers

// A Pupil Labs Core surface message (Pupil Capture's Surface Tracker plugin, topic
// "surfaces.NAME" on the IPC backbone) decoded into gaze samples for metawall-bridge. Pure: the
// bytes of the message's msgpack map in, the accepted samples and a count per drop reason out.
//
// The payload is a msgpack map whose `gaze_on_surfaces` (or, with `fixations`,
// `fixations_on_surfaces`) is a list of maps with `norm_pos` ([x, y], origin at the surface's
// bottom left), `confidence` (0..1), `on_surf` (bool) and `timestamp` (Pupil time, seconds). A
// fixation may lack `confidence`: it is kept. An accepted sample's y is flipped to the wall's
// top-left origin and clamped to [0, 1].
#pragma once

#include <array>
#include <cstddef>
#include <cstdint>
#include <span>
#include <string_view>
#include <vector>

namespace metawall::trackers {

// Why a message or a sample was dropped.
enum class PupilDrop {
  kMalformed,      // not one msgpack map, trailing bytes, over the decoder's limits, or a key of
                   // the wrong type (norm_pos not two numbers, on_surf not a bool, ...)
  kWrongTopic,     // the message's topic is not the surface's
  kMissingKey,     // the list, or a sample's norm_pos, on_surf or timestamp, is missing
  kNonFinite,      // NaN or infinity in norm_pos, confidence or timestamp
  kOutOfRange,     // norm_pos outside [kMinNormPos, kMaxNormPos] or confidence outside [0, 1]
  kLowConfidence,  // confidence below the threshold
  kOffSurface,     // on_surf is false
  kCount,          // number of reasons, not a reason
};
inline constexpr size_t kPupilDropCount = static_cast<size_t>(PupilDrop::kCount);

// Metric label of a reason: "malformed", "wrong_topic", "missing_key", "non_finite",
// "out_of_range", "low_confidence", "off_surface".
std::string_view pupilDropName(PupilDrop reason);

// norm_pos beyond these is not a gaze near the surface but a broken sample.
inline constexpr double kMinNormPos = -0.5;
inline constexpr double kMaxNormPos = 1.5;
// Largest payload decoded; Pupil's surface messages are a few kB.
inline constexpr size_t kMaxPupilPayloadBytes = 1 << 20;

struct PupilOptions {
  // Samples with a lower confidence are dropped.
  double min_confidence = 0.6;
  // Take fixations_on_surfaces instead of gaze_on_surfaces.
  bool fixations = false;
};

struct GazeSample {
  // Normalized wall coordinates, origin top-left, x right, y down, [0, 1].
  double x = 0, y = 0;
  // Pupil time of the sample, seconds.
  double timestamp_s = 0;
  // 1 for a fixation without a confidence.
  double confidence = 1;
};

struct PupilDecoded {
  std::vector<GazeSample> samples;
  // Drops per reason (index: PupilDrop): a whole message counts once, a sample once each.
  std::array<uint64_t, kPupilDropCount> dropped{};
  uint64_t droppedTotal() const;
};

// Decodes the payload of one message; `topic` is the message's first frame, `expected_topic`
// "surfaces.NAME". Never throws; whatever the bytes, the result is samples and drop counts.
PupilDecoded decodePupilSurface(std::string_view topic, std::span<const std::byte> payload,
                                std::string_view expected_topic, const PupilOptions& options);

}  // namespace metawall::trackers

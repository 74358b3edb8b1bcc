// decodePupilSurface: Pupil Capture's surface messages (msgpack) into gaze samples and drops.
#include "metawall/trackers/pupil_decoder.h"

#include <gtest/gtest.h>
#include <msgpack.hpp>

#include <cmath>
#include <limits>
#include <optional>
#include <string>

namespace metawall::trackers {
namespace {

const std::string kTopic = "surfaces.wall";

// One entry of gaze_on_surfaces / fixations_on_surfaces, as Capture writes it; a key left out
// when its optional is empty.
struct Entry {
  std::optional<double> x = 0.25, y = 0.75;  // norm_pos, origin bottom-left
  std::optional<double> confidence = 0.9;
  std::optional<bool> on_surf = true;
  std::optional<double> timestamp = 1234.5;
};

void packEntry(msgpack::packer<msgpack::sbuffer>& pk, const Entry& e) {
  const int keys = 1 + int(e.x.has_value()) + int(e.confidence.has_value()) +
                   int(e.on_surf.has_value()) + int(e.timestamp.has_value());
  pk.pack_map(keys);
  pk.pack(std::string("topic"));
  pk.pack(std::string("gaze.3d.01._on_surface"));
  if (e.x) {
    pk.pack(std::string("norm_pos"));
    pk.pack_array(2);
    pk.pack(*e.x);
    pk.pack(*e.y);
  }
  if (e.confidence) {
    pk.pack(std::string("confidence"));
    pk.pack(*e.confidence);
  }
  if (e.on_surf) {
    pk.pack(std::string("on_surf"));
    pk.pack(*e.on_surf);
  }
  if (e.timestamp) {
    pk.pack(std::string("timestamp"));
    pk.pack(*e.timestamp);
  }
}

// A surface message with `gaze` under gaze_on_surfaces and `fixations` under
// fixations_on_surfaces, and the other keys Capture sends.
std::string message(const std::vector<Entry>& gaze, const std::vector<Entry>& fixations = {}) {
  msgpack::sbuffer buffer;
  msgpack::packer<msgpack::sbuffer> pk(buffer);
  pk.pack_map(5);
  pk.pack(std::string("topic"));
  pk.pack(kTopic);
  pk.pack(std::string("name"));
  pk.pack(std::string("wall"));
  pk.pack(std::string("gaze_on_surfaces"));
  pk.pack_array(static_cast<uint32_t>(gaze.size()));
  for (const auto& e : gaze) packEntry(pk, e);
  pk.pack(std::string("fixations_on_surfaces"));
  pk.pack_array(static_cast<uint32_t>(fixations.size()));
  for (const auto& e : fixations) packEntry(pk, e);
  pk.pack(std::string("timestamp"));
  pk.pack(1234.5);
  return std::string(buffer.data(), buffer.size());
}

PupilDecoded decode(const std::string& payload, PupilOptions options = {},
                    const std::string& topic = kTopic) {
  return decodePupilSurface(topic, std::as_bytes(std::span(payload.data(), payload.size())), kTopic,
                            options);
}

uint64_t dropped(const PupilDecoded& d, PupilDrop why) {
  return d.dropped[static_cast<size_t>(why)];
}

TEST(PupilDecoder, GoodGazeIsAcceptedWithYFlipped) {
  const auto d = decode(message({Entry{}, Entry{.x = 1.0, .y = 0.0, .timestamp = 1235.0}}));
  ASSERT_EQ(d.samples.size(), 2u);
  EXPECT_EQ(d.droppedTotal(), 0u);
  EXPECT_DOUBLE_EQ(d.samples[0].x, 0.25);
  EXPECT_DOUBLE_EQ(d.samples[0].y, 0.25);  // 1 - 0.75: the wall's origin is top-left
  EXPECT_DOUBLE_EQ(d.samples[0].timestamp_s, 1234.5);
  EXPECT_DOUBLE_EQ(d.samples[0].confidence, 0.9);
  EXPECT_DOUBLE_EQ(d.samples[1].x, 1.0);
  EXPECT_DOUBLE_EQ(d.samples[1].y, 1.0);
  EXPECT_DOUBLE_EQ(d.samples[1].timestamp_s, 1235.0);
}

TEST(PupilDecoder, IntegersAreNumbersToo) {
  const auto d = decode(message({Entry{.x = 0, .y = 1, .confidence = 1, .timestamp = 7}}));
  ASSERT_EQ(d.samples.size(), 1u);
  EXPECT_DOUBLE_EQ(d.samples[0].y, 0.0);
  EXPECT_DOUBLE_EQ(d.samples[0].timestamp_s, 7.0);
}

TEST(PupilDecoder, SlightlyOffTheEdgeIsClampedToTheWall) {
  const auto d = decode(message({Entry{.x = 1.2, .y = -0.1}}));
  ASSERT_EQ(d.samples.size(), 1u);
  EXPECT_DOUBLE_EQ(d.samples[0].x, 1.0);
  EXPECT_DOUBLE_EQ(d.samples[0].y, 1.0);
}

TEST(PupilDecoder, LowConfidenceAndOffSurfaceAreDroppedAndCounted) {
  PupilOptions o;
  o.min_confidence = 0.6;
  const auto d = decode(message({Entry{.confidence = 0.59}, Entry{.on_surf = false},
                                 Entry{.confidence = 0.6}, Entry{.confidence = 0.1}}),
                        o);
  ASSERT_EQ(d.samples.size(), 1u);
  EXPECT_DOUBLE_EQ(d.samples[0].confidence, 0.6);
  EXPECT_EQ(dropped(d, PupilDrop::kLowConfidence), 2u);
  EXPECT_EQ(dropped(d, PupilDrop::kOffSurface), 1u);
  EXPECT_EQ(d.droppedTotal(), 3u);
}

TEST(PupilDecoder, TheThresholdIsAnOption) {
  PupilOptions o;
  o.min_confidence = 0.0;
  EXPECT_EQ(decode(message({Entry{.confidence = 0.0}}), o).samples.size(), 1u);
  o.min_confidence = 1.0;
  EXPECT_EQ(decode(message({Entry{.confidence = 0.99}}), o).samples.size(), 0u);
}

TEST(PupilDecoder, FixationsModeTakesTheFixationsAndKeepsThoseWithoutConfidence) {
  PupilOptions o;
  o.fixations = true;
  const auto d = decode(message({Entry{.x = 0.9}}, {Entry{.x = 0.1, .y = 0.2, .confidence = {}},
                                                    Entry{.x = 0.3, .confidence = 0.2}}),
                        o);
  ASSERT_EQ(d.samples.size(), 1u);  // not the gaze
  EXPECT_DOUBLE_EQ(d.samples[0].x, 0.1);
  EXPECT_DOUBLE_EQ(d.samples[0].y, 0.8);
  EXPECT_DOUBLE_EQ(d.samples[0].confidence, 1.0);
  EXPECT_EQ(dropped(d, PupilDrop::kLowConfidence), 1u);
  // Gaze samples must have a confidence.
  EXPECT_EQ(dropped(decode(message({Entry{.confidence = {}}})), PupilDrop::kMissingKey), 1u);
}

TEST(PupilDecoder, AnotherTopicIsDroppedWhole) {
  const auto d = decode(message({Entry{}}), {}, "surfaces.wallpaper");
  EXPECT_TRUE(d.samples.empty());
  EXPECT_EQ(dropped(d, PupilDrop::kWrongTopic), 1u);
  EXPECT_EQ(d.droppedTotal(), 1u);
}

TEST(PupilDecoder, MissingKeysAreCounted) {
  const auto d = decode(message({Entry{.x = {}}, Entry{.on_surf = {}}, Entry{.timestamp = {}},
                                 Entry{.confidence = {}}, Entry{}}));
  EXPECT_EQ(d.samples.size(), 1u);
  EXPECT_EQ(dropped(d, PupilDrop::kMissingKey), 4u);
  // No list at all: the message counts once.
  msgpack::sbuffer buffer;
  msgpack::packer<msgpack::sbuffer> pk(buffer);
  pk.pack_map(1);
  pk.pack(std::string("name"));
  pk.pack(std::string("wall"));
  const auto none = decode(std::string(buffer.data(), buffer.size()));
  EXPECT_EQ(dropped(none, PupilDrop::kMissingKey), 1u);
  EXPECT_EQ(none.droppedTotal(), 1u);
}

TEST(PupilDecoder, NonFiniteValuesAreCounted) {
  const double nan = std::numeric_limits<double>::quiet_NaN();
  const double inf = std::numeric_limits<double>::infinity();
  const auto d = decode(message(
      {Entry{.x = nan}, Entry{.y = inf}, Entry{.confidence = nan}, Entry{.timestamp = -inf}}));
  EXPECT_TRUE(d.samples.empty());
  EXPECT_EQ(dropped(d, PupilDrop::kNonFinite), 4u);
}

TEST(PupilDecoder, OutOfRangeValuesAreCounted) {
  const auto d = decode(
      message({Entry{.x = -0.51}, Entry{.y = 1.51}, Entry{.x = 1e9}, Entry{.confidence = 1.5},
               Entry{.confidence = -0.1}, Entry{.x = -0.5, .y = 1.5}}));
  ASSERT_EQ(d.samples.size(), 1u);  // the bounds themselves are in
  EXPECT_EQ(dropped(d, PupilDrop::kOutOfRange), 5u);
}

TEST(PupilDecoder, GarbageIsMalformed) {
  for (const std::string& bytes :
       {std::string(""), std::string("\xc1", 1), std::string("not msgpack at all"),
        std::string("\x81\xa3", 2) /* a map cut short */, std::string("\x93\x01\x02\x03", 4)}) {
    const auto d = decode(bytes);
    EXPECT_TRUE(d.samples.empty()) << bytes;
    EXPECT_EQ(dropped(d, PupilDrop::kMalformed), 1u) << bytes;
    EXPECT_EQ(d.droppedTotal(), 1u) << bytes;
  }
  // Trailing bytes after the map.
  EXPECT_EQ(dropped(decode(message({Entry{}}) + "x"), PupilDrop::kMalformed), 1u);
  // A header asking for 4 billion elements (an array32 with nothing after it).
  EXPECT_EQ(dropped(decode(std::string("\xdd\xff\xff\xff\xff", 5)), PupilDrop::kMalformed), 1u);
}

TEST(PupilDecoder, WrongTypesAreMalformed) {
  msgpack::sbuffer buffer;
  msgpack::packer<msgpack::sbuffer> pk(buffer);
  pk.pack_map(1);
  pk.pack(std::string("gaze_on_surfaces"));
  pk.pack_array(4);
  pk.pack(42);     // not a map
  pk.pack_map(4);  // norm_pos of three numbers
  pk.pack(std::string("norm_pos"));
  pk.pack_array(3);
  pk.pack(0.1);
  pk.pack(0.2);
  pk.pack(0.3);
  pk.pack(std::string("confidence"));
  pk.pack(0.9);
  pk.pack(std::string("on_surf"));
  pk.pack(true);
  pk.pack(std::string("timestamp"));
  pk.pack(1.0);
  pk.pack_map(4);  // on_surf a string
  pk.pack(std::string("norm_pos"));
  pk.pack_array(2);
  pk.pack(0.1);
  pk.pack(0.2);
  pk.pack(std::string("confidence"));
  pk.pack(0.9);
  pk.pack(std::string("on_surf"));
  pk.pack(std::string("yes"));
  pk.pack(std::string("timestamp"));
  pk.pack(1.0);
  pk.pack_map(4);  // timestamp nil
  pk.pack(std::string("norm_pos"));
  pk.pack_array(2);
  pk.pack(0.1);
  pk.pack(0.2);
  pk.pack(std::string("confidence"));
  pk.pack(0.9);
  pk.pack(std::string("on_surf"));
  pk.pack(true);
  pk.pack(std::string("timestamp"));
  pk.pack_nil();
  const auto d = decode(std::string(buffer.data(), buffer.size()));
  EXPECT_TRUE(d.samples.empty());
  EXPECT_EQ(dropped(d, PupilDrop::kMalformed), 4u);

  // The list itself not a list.
  msgpack::sbuffer b2;
  msgpack::packer<msgpack::sbuffer> pk2(b2);
  pk2.pack_map(1);
  pk2.pack(std::string("gaze_on_surfaces"));
  pk2.pack(std::string("nope"));
  EXPECT_EQ(dropped(decode(std::string(b2.data(), b2.size())), PupilDrop::kMalformed), 1u);
}

TEST(PupilDecoder, EveryReasonHasAName) {
  EXPECT_EQ(pupilDropName(PupilDrop::kMalformed), "malformed");
  EXPECT_EQ(pupilDropName(PupilDrop::kWrongTopic), "wrong_topic");
  EXPECT_EQ(pupilDropName(PupilDrop::kMissingKey), "missing_key");
  EXPECT_EQ(pupilDropName(PupilDrop::kNonFinite), "non_finite");
  EXPECT_EQ(pupilDropName(PupilDrop::kOutOfRange), "out_of_range");
  EXPECT_EQ(pupilDropName(PupilDrop::kLowConfidence), "low_confidence");
  EXPECT_EQ(pupilDropName(PupilDrop::kOffSurface), "off_surface");
}

}  // namespace
}  // namespace metawall::trackers

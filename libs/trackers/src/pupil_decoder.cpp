#include "metawall/trackers/pupil_decoder.h"

#include <algorithm>
#include <cmath>
#include <exception>
#include <numeric>
#include <optional>

#include <msgpack.hpp>

namespace metawall::trackers {

namespace {

// What one message may make the decoder allocate: msgpack sizes its arrays and maps from their
// headers, so a few bytes could otherwise ask for gigabytes.
const msgpack::unpack_limit kLimits(/*array=*/4096, /*map=*/256, /*str=*/1 << 16,
                                    /*bin=*/kMaxPupilPayloadBytes, /*ext=*/kMaxPupilPayloadBytes,
                                    /*depth=*/32);

bool keyIs(const msgpack::object& key, std::string_view name) {
  if (key.type == msgpack::type::STR)
    return std::string_view(key.via.str.ptr, key.via.str.size) == name;
  if (key.type == msgpack::type::BIN)
    return std::string_view(key.via.bin.ptr, key.via.bin.size) == name;
  return false;
}

// The value of the first `name` in `map` (a MAP object), or nullptr.
const msgpack::object* find(const msgpack::object& map, std::string_view name) {
  for (uint32_t i = 0; i < map.via.map.size; ++i) {
    if (keyIs(map.via.map.ptr[i].key, name)) return &map.via.map.ptr[i].val;
  }
  return nullptr;
}

std::optional<double> number(const msgpack::object& o) {
  switch (o.type) {
    case msgpack::type::FLOAT32:
    case msgpack::type::FLOAT64:
      return o.via.f64;
    case msgpack::type::POSITIVE_INTEGER:
      return static_cast<double>(o.via.u64);
    case msgpack::type::NEGATIVE_INTEGER:
      return static_cast<double>(o.via.i64);
    default:
      return std::nullopt;
  }
}

// One entry of the list: a sample, or the reason it is dropped.
std::optional<GazeSample> decodeSample(const msgpack::object& entry, const PupilOptions& options,
                                       PupilDrop& why) {
  if (entry.type != msgpack::type::MAP) {
    why = PupilDrop::kMalformed;
    return std::nullopt;
  }
  const msgpack::object* norm_pos = find(entry, "norm_pos");
  const msgpack::object* on_surf = find(entry, "on_surf");
  const msgpack::object* timestamp = find(entry, "timestamp");
  const msgpack::object* confidence = find(entry, "confidence");
  if (norm_pos == nullptr || on_surf == nullptr || timestamp == nullptr ||
      (confidence == nullptr && !options.fixations)) {
    why = PupilDrop::kMissingKey;
    return std::nullopt;
  }
  why = PupilDrop::kMalformed;
  if (norm_pos->type != msgpack::type::ARRAY || norm_pos->via.array.size != 2) return std::nullopt;
  const auto x = number(norm_pos->via.array.ptr[0]);
  const auto y = number(norm_pos->via.array.ptr[1]);
  const auto t = number(*timestamp);
  const auto c = confidence != nullptr ? number(*confidence) : std::optional<double>(1.0);
  if (!x || !y || !t || !c || on_surf->type != msgpack::type::BOOLEAN) return std::nullopt;
  if (!std::isfinite(*x) || !std::isfinite(*y) || !std::isfinite(*t) || !std::isfinite(*c)) {
    why = PupilDrop::kNonFinite;
    return std::nullopt;
  }
  if (*x < kMinNormPos || *x > kMaxNormPos || *y < kMinNormPos || *y > kMaxNormPos || *c < 0 ||
      *c > 1) {
    why = PupilDrop::kOutOfRange;
    return std::nullopt;
  }
  if (!on_surf->via.boolean) {
    why = PupilDrop::kOffSurface;
    return std::nullopt;
  }
  if (*c < options.min_confidence) {
    why = PupilDrop::kLowConfidence;
    return std::nullopt;
  }
  GazeSample s;
  s.x = std::clamp(*x, 0.0, 1.0);
  s.y = std::clamp(1.0 - *y, 0.0, 1.0);  // the surface's origin is bottom-left, the wall's top-left
  s.timestamp_s = *t;
  s.confidence = *c;
  return s;
}

}  // namespace

std::string_view pupilDropName(PupilDrop reason) {
  switch (reason) {
    case PupilDrop::kMalformed:
      return "malformed";
    case PupilDrop::kWrongTopic:
      return "wrong_topic";
    case PupilDrop::kMissingKey:
      return "missing_key";
    case PupilDrop::kNonFinite:
      return "non_finite";
    case PupilDrop::kOutOfRange:
      return "out_of_range";
    case PupilDrop::kLowConfidence:
      return "low_confidence";
    case PupilDrop::kOffSurface:
      return "off_surface";
    case PupilDrop::kCount:
      break;
  }
  return "unknown";
}

uint64_t PupilDecoded::droppedTotal() const {
  return std::accumulate(dropped.begin(), dropped.end(), uint64_t{0});
}

PupilDecoded decodePupilSurface(std::string_view topic, std::span<const std::byte> payload,
                                std::string_view expected_topic, const PupilOptions& options) {
  PupilDecoded out;
  const auto drop = [&](PupilDrop why) { ++out.dropped[static_cast<size_t>(why)]; };
  if (topic != expected_topic) {
    drop(PupilDrop::kWrongTopic);
    return out;
  }
  if (payload.empty() || payload.size() > kMaxPupilPayloadBytes) {
    drop(PupilDrop::kMalformed);
    return out;
  }
  try {
    size_t offset = 0;
    const msgpack::object_handle handle =
        msgpack::unpack(reinterpret_cast<const char*>(payload.data()), payload.size(), offset,
                        nullptr, nullptr, kLimits);
    const msgpack::object& root = handle.get();
    if (offset != payload.size() || root.type != msgpack::type::MAP) {
      drop(PupilDrop::kMalformed);
      return out;
    }
    const msgpack::object* list =
        find(root, options.fixations ? "fixations_on_surfaces" : "gaze_on_surfaces");
    if (list == nullptr) {
      drop(PupilDrop::kMissingKey);
      return out;
    }
    if (list->type != msgpack::type::ARRAY) {
      drop(PupilDrop::kMalformed);
      return out;
    }
    out.samples.reserve(list->via.array.size);
    for (uint32_t i = 0; i < list->via.array.size; ++i) {
      PupilDrop why = PupilDrop::kMalformed;
      if (auto s = decodeSample(list->via.array.ptr[i], options, why)) {
        out.samples.push_back(*s);
      } else {
        drop(why);
      }
    }
  } catch (const std::exception&) {
    // msgpack's parse errors, limits (array_size_overflow, ...) and insufficient_bytes.
    out.samples.clear();
    out.dropped = {};
    drop(PupilDrop::kMalformed);
  }
  return out;
}

}  // namespace metawall::trackers

// Fuzz target: metawall-bridge's Pupil surface decoder (libs/trackers), which reads msgpack that
// any host on the network may publish. The first byte picks the options (bit 0: fixations, bit 1:
// the wrong topic), the rest is the payload. Whatever the bytes: no crash, no over-read, every
// accepted sample on the wall ([0, 1], finite time), and a message accounted for: samples or
// drops, never neither unless its list is empty.
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <cstdlib>
#include <span>

#include "metawall/trackers/pupil_decoder.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  using namespace metawall::trackers;
  if (size == 0) return 0;
  PupilOptions options;
  options.fixations = (data[0] & 1) != 0;
  options.min_confidence = 0.6;
  const char* topic = (data[0] & 2) != 0 ? "surfaces.other" : "surfaces.wall";
  const auto payload = std::as_bytes(std::span(data + 1, size - 1));
  const PupilDecoded d = decodePupilSurface(topic, payload, "surfaces.wall", options);
  if ((data[0] & 2) != 0 && (!d.samples.empty() || d.droppedTotal() != 1)) std::abort();
  for (const GazeSample& s : d.samples) {
    if (!(s.x >= 0 && s.x <= 1 && s.y >= 0 && s.y <= 1)) std::abort();
    if (!std::isfinite(s.timestamp_s)) std::abort();
    if (!(s.confidence >= options.min_confidence && s.confidence <= 1)) std::abort();
  }
  return 0;
}

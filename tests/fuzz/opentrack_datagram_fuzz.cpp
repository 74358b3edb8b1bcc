// Fuzz target: metawall-bridge's OpenTrack decoder (libs/trackers), which reads datagrams any host
// may send to its port. Whatever the bytes: a pose only from exactly 48 bytes, finite, within
// the bounds; otherwise a drop reason.
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <cstdlib>
#include <span>

#include "metawall/trackers/opentrack_decoder.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  using namespace metawall::trackers;
  OpenTrackDrop why = OpenTrackDrop::kCount;
  const auto pose = decodeOpenTrack(std::as_bytes(std::span(data, size)), size, why);
  if (!pose) {
    if (why == OpenTrackDrop::kCount) std::abort();
    return 0;
  }
  if (size != kOpenTrackDatagramBytes) std::abort();
  for (const double v :
       {pose->x_m, pose->y_m, pose->z_m, pose->yaw_deg, pose->pitch_deg, pose->roll_deg}) {
    if (!std::isfinite(v)) std::abort();
  }
  if (std::hypot(pose->x_m, pose->y_m, pose->z_m) > kMaxPositionM) std::abort();
  for (const double a : {pose->yaw_deg, pose->pitch_deg, pose->roll_deg}) {
    if (std::abs(a) > kMaxAngleDeg) std::abort();
  }
  return 0;
}

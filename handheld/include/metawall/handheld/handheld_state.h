// What a handheld tells the wall (docs/ARCHITECTURE.md "Interfaces that stay stable", proto
// HandheldPacket): where the viewer looks and how the model is turned, before it is numbered,
// stamped and signed for one packet.
#pragma once

#include <array>
#include <cstdint>

#include "metawall/wall/hypervolume.h"

namespace metawall::handheld {

// The handheld's three axis handles as they start: X right, Y up, Z towards the viewer (so it
// shows as a point). hypervolumeView() of these is the identity at scale 1.
inline constexpr std::array<wall::Axis2, 3> kIdentityAxes{{{1.0, 0.0}, {0.0, 1.0}, {0.0, 0.0}}};

struct HandheldState {
  // Gaze in normalized wall coordinates, origin top-left, x right, y down, [0, 1].
  double gaze_x = 0.5, gaze_y = 0.5;
  // Screen images of the data axes X, Y, Z in handheld screen units (unit length = scale 1),
  // x right, y up.
  std::array<wall::Axis2, 3> axes = kIdentityAxes;
  // Zoom factor, > 0; 1 = the model fills the view (wall::modelViewMatrix).
  double zoom = 1.0;
  // Buttons held, bit i = button i.
  uint32_t buttons = 0;

  bool operator==(const HandheldState&) const = default;
};

}  // namespace metawall::handheld

// One WebSocket text message from the web handheld's page (daemons/webd/page/app.js), decoded
// and checked before anything of it is used. The messages, each a JSON object of exactly these
// members:
//
//   {"type":"hello","token":"..."}                 pairing, the first message of a socket
//   {"type":"gaze","x":U,"y":V,"id":K}             U, V in [0, 1] (normalized wall coordinates)
//   {"type":"axes","axes":[[x,y],[x,y],[x,y]]}     the X/Y/Z handles, each of length <= 2
//   {"type":"zoom","zoom":Z}                       Z in [0.25, 4], the desktop UI's slider
//   {"type":"ping","id":K}                         answered {"type":"pong","id":K}
//
// K is an integer in 0 .. 2^53 (what a page's Number holds exactly). The bounds are those of the
// desktop handheld (handheld/ui_geometry.h: the axis pad's max_length, kMinZoom..kMaxZoom), so
// that a phone asks for nothing a handheld could not. Pure; thread-safe.
#pragma once

#include <array>
#include <cstdint>
#include <string>
#include <string_view>
#include <variant>

#include "metawall/core/result.h"
#include "metawall/handheld/ui_geometry.h"

namespace metawall::web {

// Longest message accepted, bytes: the longest honest one (axes) is about 150.
inline constexpr size_t kMaxPhoneMessageBytes = 4096;
// Longest handle (axis vector) accepted: the desktop axis pad's cap (ui_geometry.h AxisPad).
inline constexpr double kMaxAxisLength = 2.0;
inline constexpr double kMinZoom = handheld::kMinZoom, kMaxZoom = handheld::kMaxZoom;
// Largest id: 2^53, the largest integer a JavaScript Number counts to without a gap.
inline constexpr uint64_t kMaxMessageId = uint64_t{1} << 53;

struct HelloMessage {
  std::string token;
};
struct GazeMessage {
  double x = 0.5, y = 0.5;
  uint64_t id = 0;
};
struct AxesMessage {
  std::array<wall::Axis2, 3> axes{};
};
struct ZoomMessage {
  double zoom = 1;
};
struct PingMessage {
  uint64_t id = 0;
};
using PhoneMessage = std::variant<HelloMessage, GazeMessage, AxesMessage, ZoomMessage, PingMessage>;

// The message `text` holds, or an error naming what is wrong and where: "not JSON: ...",
// "message: longer than 4096 bytes", "type: 'jump' is not one of hello, gaze, axes, zoom,
// ping", "gaze.x: missing", "gaze.x: 1.5 is outside [0, 1]", "axes.axes[2]: length 2.5 is
// more than 2", "zoom.zoom: expected a number, got a string", "gaze.colour: unknown field".
core::Result<PhoneMessage> decodePhoneMessage(std::string_view text);

}  // namespace metawall::web

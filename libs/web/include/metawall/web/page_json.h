// What metawall-webd sends the page (text messages; the thumbnail goes as a binary message of
// the PNG's bytes):
//
//   {"type":"welcome","device":N,"wall":{"columns":C,"rows":R,"tile_width_px":W,
//    "tile_height_px":H,"bezel_x_px":BX,"bezel_y_px":BY}}
//   {"type":"state","gaze":[x,y]|null,"device_gaze":[x,y]|null,"frame":F}
//   {"type":"pong","id":K}
//
// state: the gaze of the device that drives the wall's gaze (wall::driversOf with the wall
// file's roles, as the renderers pick it) and the gaze of the phone's own device, each as stated
// has it in its current state (null where there is none), and F stated's newest latched frame.
// Pure; thread-safe.
#pragma once

#include <cstdint>
#include <optional>
#include <string>

#include "metawall/v1/snapshot.pb.h"
#include "metawall/v1/wall.pb.h"

namespace metawall::web {

// The wall's tile grid as the page draws its miniature.
struct WallLayout {
  uint32_t columns = 1, rows = 1;
  uint32_t tile_width_px = 1920, tile_height_px = 1080;
  uint32_t bezel_x_px = 0, bezel_y_px = 0;
};
// Of a validated wall file.
WallLayout wallLayoutOf(const v1::WallFile& wall);

std::string welcomeJson(uint32_t device, const WallLayout& wall);
std::string pongJson(uint64_t id);
std::string stateJson(const v1::Snapshot& snapshot, const v1::Roles& roles, uint32_t device,
                      uint64_t frame);

}  // namespace metawall::web

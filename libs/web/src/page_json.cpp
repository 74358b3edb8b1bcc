#include "metawall/web/page_json.h"

#include <nlohmann/json.hpp>

#include "metawall/wall/roles.h"

namespace metawall::web {
namespace {

using nlohmann::json;

json gazeOf(const v1::DeviceState* d) {
  if (d == nullptr) return json(nullptr);
  return json::array({d->packet().gaze_x(), d->packet().gaze_y()});
}

}  // namespace

WallLayout wallLayoutOf(const v1::WallFile& wall) {
  return {wall.columns(),        wall.rows(),       wall.tile_width_px(),
          wall.tile_height_px(), wall.bezel_x_px(), wall.bezel_y_px()};
}

std::string welcomeJson(uint32_t device, const WallLayout& wall) {
  json j = {{"type", "welcome"},
            {"device", device},
            {"wall",
             {{"columns", wall.columns},
              {"rows", wall.rows},
              {"tile_width_px", wall.tile_width_px},
              {"tile_height_px", wall.tile_height_px},
              {"bezel_x_px", wall.bezel_x_px},
              {"bezel_y_px", wall.bezel_y_px}}}};
  return j.dump();
}

std::string pongJson(uint64_t id) {
  return json{{"type", "pong"}, {"id", id}}.dump();
}

std::string stateJson(const v1::Snapshot& snapshot, const v1::Roles& roles, uint32_t device,
                      uint64_t frame) {
  const auto drivers = wall::driversOf(snapshot, roles);
  const v1::DeviceState* own = nullptr;
  for (const auto& d : snapshot.devices()) {
    if (d.device_id() == device) own = &d;
  }
  json j = {{"type", "state"},
            {"gaze", gazeOf(drivers.gaze)},
            {"device_gaze", gazeOf(own)},
            {"frame", frame}};
  return j.dump();
}

}  // namespace metawall::web

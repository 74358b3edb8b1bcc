#include "metawall/web/page_json.h"

#include <gtest/gtest.h>

#include <nlohmann/json.hpp>

namespace metawall::web {
namespace {

using nlohmann::json;

v1::Snapshot snapshotOf(std::initializer_list<std::tuple<uint32_t, float, float, bool>> devices) {
  v1::Snapshot s;
  for (const auto& [id, x, y, stale] : devices) {
    auto* d = s.add_devices();
    d->set_device_id(id);
    d->mutable_packet()->set_gaze_x(x);
    d->mutable_packet()->set_gaze_y(y);
    d->set_stale(stale);
  }
  return s;
}

TEST(PageJson, WelcomeCarriesTheDeviceAndTheTiles) {
  const json j = json::parse(welcomeJson(101, WallLayout{3, 2, 1920, 1080, 40, 30}));
  EXPECT_EQ(j["type"], "welcome");
  EXPECT_EQ(j["device"], 101);
  EXPECT_EQ(j["wall"], (json{{"columns", 3},
                             {"rows", 2},
                             {"tile_width_px", 1920},
                             {"tile_height_px", 1080},
                             {"bezel_x_px", 40},
                             {"bezel_y_px", 30}}));
}

TEST(PageJson, StateCarriesTheWallsGazeAndTheDevicesOwn) {
  const auto s = snapshotOf({{7, 0.25f, 0.5f, false}, {101, 0.75f, 0.125f, false}});
  const json j = json::parse(stateJson(s, v1::Roles{}, 101, 42));
  EXPECT_EQ(j["type"], "state");
  EXPECT_EQ(j["gaze"], json::array({0.25, 0.5}));  // the lowest live device drives it
  EXPECT_EQ(j["device_gaze"], json::array({0.75, 0.125}));
  EXPECT_EQ(j["frame"], 42);
  v1::Roles roles;
  roles.add_gaze(101);
  EXPECT_EQ(json::parse(stateJson(s, roles, 101, 1))["gaze"], json::array({0.75, 0.125}));
}

TEST(PageJson, StateSaysNullWhereThereIsNoGaze) {
  const json j = json::parse(stateJson(v1::Snapshot{}, v1::Roles{}, 100, 0));
  EXPECT_TRUE(j["gaze"].is_null());
  EXPECT_TRUE(j["device_gaze"].is_null());
}

TEST(PageJson, PongEchoesTheId) {
  EXPECT_EQ(json::parse(pongJson(9))["id"], 9);
}

}  // namespace
}  // namespace metawall::web

#include "metawall/web/phone_session.h"

#include <gtest/gtest.h>

#include <nlohmann/json.hpp>

#include <string>
#include <vector>

#include "metawall/handheld/ui_geometry.h"
#include "metawall/wall/hypervolume.h"
#include "metawall/web/pairing.h"

namespace metawall::web {
namespace {

using nlohmann::json;

constexpr int64_t kNow = 1'800'000'000;

class PhoneSessionTest : public ::testing::Test {
 protected:
  PhoneSessionTest() : key_(std::vector<uint8_t>(32, 9)) { pairing_ = {&key_, 100, 8}; }
  SessionEvent receive(PhoneSession& s, const std::string& text) {
    now_us_ += 1'000'000;  // a second apart: never over the rate
    return s.receive(text, pairing_, kNow, now_us_);
  }
  std::string hello(uint32_t device, int64_t expires = kNow + 60) {
    return json{{"type", "hello"}, {"token", makePairingToken(key_, device, expires)}}.dump();
  }
  auth::StreamKey key_;
  PairingPolicy pairing_;
  int64_t now_us_ = 0;
};

TEST_F(PhoneSessionTest, PairsWithAValidHello) {
  PhoneSession s;
  EXPECT_FALSE(s.paired());
  const auto e = receive(s, hello(104));
  EXPECT_EQ(e.kind, SessionEvent::kPaired);
  EXPECT_EQ(e.device, 104u);
  ASSERT_TRUE(s.paired());
  EXPECT_EQ(s.device(), 104u);
  EXPECT_NE(s.sequencer().bootId(), 0u);
  EXPECT_EQ(s.state(), handheld::HandheldState{});
}

TEST_F(PhoneSessionTest, RefusesBadTokensAndAnythingBeforeHello) {
  const std::vector<std::tuple<std::string, std::string, std::string>> cases = {
      {hello(100, kNow - 1), "bad token: expired at", "expired"},
      {hello(99), "bad token: device 99 is not a web handheld device (100..107)", "not_web_device"},
      {R"({"type":"hello","token":"xyz"})", "bad token: malformed token", "malformed_token"},
      {R"({"type":"gaze","x":0.5,"y":0.5,"id":1})", "pair first: the first message must be hello",
       "no_hello"},
      {"garbage", "pair first: not JSON", "no_hello"},
  };
  for (const auto& [text, reason, label] : cases) {
    PhoneSession s;
    const auto e = receive(s, text);
    EXPECT_EQ(e.kind, SessionEvent::kRefused) << text;
    EXPECT_EQ(e.close_code, kCloseBadToken);
    EXPECT_TRUE(e.reason.starts_with(reason)) << e.reason;
    EXPECT_EQ(e.label, label);
    EXPECT_FALSE(s.paired());
  }
  PhoneSession s;
  const auth::StreamKey other(std::vector<uint8_t>(32, 10));
  const auto e = receive(
      s, json{{"type", "hello"}, {"token", makePairingToken(other, 100, kNow + 60)}}.dump());
  EXPECT_EQ(e.reason, "bad token: bad signature");
  EXPECT_EQ(e.label, "bad_signature");
}

TEST_F(PhoneSessionTest, MessagesChangeTheStateAndNumberThePackets) {
  PhoneSession s;
  ASSERT_EQ(receive(s, hello(100)).kind, SessionEvent::kPaired);
  EXPECT_EQ(receive(s, R"({"type":"gaze","x":0.2,"y":0.7,"id":4})").kind, SessionEvent::kUpdated);
  EXPECT_EQ(receive(s, R"({"type":"zoom","zoom":2})").kind, SessionEvent::kUpdated);
  EXPECT_EQ(receive(s, R"({"type":"axes","axes":[[0,1],[-1,0],[0.5,0.5]]})").kind,
            SessionEvent::kUpdated);
  const auto ping = receive(s, R"({"type":"ping","id":12})");
  EXPECT_EQ(ping.kind, SessionEvent::kPing);
  EXPECT_EQ(ping.ping_id, 12u);
  EXPECT_DOUBLE_EQ(s.state().gaze_x, 0.2);
  EXPECT_DOUBLE_EQ(s.state().gaze_y, 0.7);
  EXPECT_DOUBLE_EQ(s.state().zoom, 2);
  EXPECT_DOUBLE_EQ(s.state().axes[1].x, -1);
  EXPECT_EQ(s.lastGazeId(), 4u);
  v1::HandheldPacket p;
  s.packet(123, p);
  EXPECT_EQ(p.device_id(), 100u);
  EXPECT_EQ(p.sequence(), 1u);
  EXPECT_EQ(p.boot_id(), s.sequencer().bootId());
  EXPECT_EQ(p.send_time_us(), 123u);
  EXPECT_EQ(p.carries(), 0u);  // what a handheld carries: gaze, axes, zoom
  EXPECT_FLOAT_EQ(p.gaze_x(), 0.2f);
  EXPECT_FLOAT_EQ(p.zoom(), 2.0f);
  ASSERT_EQ(p.axes_size(), 3);
  EXPECT_FLOAT_EQ(p.axes(2).y(), 0.5f);
  s.packet(124, p);
  EXPECT_EQ(p.sequence(), 2u);
}

TEST_F(PhoneSessionTest, MalformedOrOutOfTurnMessagesCloseWithTheirCode) {
  PhoneSession s;
  ASSERT_EQ(receive(s, hello(100)).kind, SessionEvent::kPaired);
  auto e = receive(s, R"({"type":"zoom","zoom":9})");
  EXPECT_EQ(e.kind, SessionEvent::kMalformed);
  EXPECT_EQ(e.close_code, kCloseInvalidPayload);
  EXPECT_EQ(e.reason, "zoom.zoom: 9 is outside [0.25, 4]");
  EXPECT_EQ(e.label, "malformed");
  e = receive(s, hello(100));
  EXPECT_EQ(e.kind, SessionEvent::kMalformed);
  EXPECT_EQ(e.close_code, kClosePolicy);
  EXPECT_EQ(e.reason, "hello: already paired as device 100");
  EXPECT_EQ(e.label, "out_of_turn");
  EXPECT_DOUBLE_EQ(s.state().zoom, 1);  // nothing of a refused message is taken
}

TEST_F(PhoneSessionTest, DropsMessagesOverTheRateAndRefills) {
  PhoneSession s(state::RateLimit{10, 5, 1});
  int64_t t = 1'000'000;
  ASSERT_EQ(s.receive(hello(100), pairing_, kNow, t).kind, SessionEvent::kPaired);
  int updated = 0, over = 0;
  for (int i = 0; i < 20; ++i) {
    const auto e = s.receive(R"({"type":"gaze","x":0.5,"y":0.5,"id":1})", pairing_, kNow, t);
    (e.kind == SessionEvent::kUpdated ? updated : over) += 1;
    if (e.kind == SessionEvent::kOverRate) {
      EXPECT_EQ(e.label, "rate");
    }
  }
  EXPECT_EQ(updated, 4);  // the burst of 5, less the hello
  EXPECT_EQ(over, 16);
  t += 500'000;  // 0.5 s at 10/s: 5 tokens again
  updated = 0;
  for (int i = 0; i < 10; ++i) {
    updated += s.receive(R"({"type":"gaze","x":0.5,"y":0.5,"id":1})", pairing_, kNow, t).kind ==
               SessionEvent::kUpdated;
  }
  EXPECT_EQ(updated, 5);
}

// A drag of a handle on the page turns the model exactly as the same drag on the desktop
// handheld's pad: the page sends axisAt() of the pad (app.js mirrors ui_geometry.cpp), the session
// takes it as HandheldUi takes it, and the view of both states is the same.
TEST_F(PhoneSessionTest, HandleDragTurnsTheModelAsTheDesktopUiDoes) {
  wall::WallGeometry g;
  g.columns = 3;
  g.rows = 3;
  g.tile_width_px = 64;
  g.tile_height_px = 48;
  g.width_m = 2;
  g.height_m = 1.5;
  g.viewer_distance_m = 2;
  const handheld::UiLayout layout = handheld::layoutUi(g, 960, 720);
  handheld::HandheldState desktop;
  PhoneSession s;
  ASSERT_EQ(receive(s, hello(100)).kind, SessionEvent::kPaired);
  // Drag X to upper right, Y to the left, Z far out (capped at the pad's max_length).
  const std::vector<std::pair<int, std::array<float, 2>>> drags = {
      {0, {layout.pad.center_x + 60, layout.pad.center_y - 40}},
      {1, {layout.pad.center_x - 50, layout.pad.center_y - 10}},
      {2, {layout.pad.center_x + 1000, layout.pad.center_y + 1000}}};
  for (const auto& [handle, at] : drags) {
    desktop.axes[static_cast<size_t>(handle)] = handheld::axisAt(layout.pad, at[0], at[1]);
    json axes = json::array();
    for (const auto& a : desktop.axes) axes.push_back({a.x, a.y});
    ASSERT_EQ(receive(s, json{{"type", "axes"}, {"axes", axes}}.dump()).kind,
              SessionEvent::kUpdated);
  }
  EXPECT_EQ(s.state().axes, desktop.axes);
  const auto web_view = wall::hypervolumeView(s.state().axes);
  const auto desktop_view = wall::hypervolumeView(desktop.axes);
  EXPECT_EQ(web_view.rotation, desktop_view.rotation);
  EXPECT_EQ(web_view.scale, desktop_view.scale);
  EXPECT_NE(web_view.rotation, glm::dmat3(1.0));  // it did turn
}

}  // namespace
}  // namespace metawall::web

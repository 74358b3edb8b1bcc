#include "metawall/web/phone_message.h"

#include <gtest/gtest.h>

#include <string>
#include <vector>

namespace metawall::web {
namespace {

std::string errorOf(const std::string& text) {
  const auto m = decodePhoneMessage(text);
  if (m) return "(decoded)";
  return m.error().message();
}

TEST(PhoneMessage, DecodesEveryType) {
  auto hello = decodePhoneMessage(R"({"type":"hello","token":"abc"})");
  ASSERT_TRUE(hello);
  EXPECT_EQ(std::get<HelloMessage>(*hello).token, "abc");

  auto gaze = decodePhoneMessage(R"({"type":"gaze","x":0.25,"y":1,"id":9007199254740992})");
  ASSERT_TRUE(gaze);
  EXPECT_DOUBLE_EQ(std::get<GazeMessage>(*gaze).x, 0.25);
  EXPECT_DOUBLE_EQ(std::get<GazeMessage>(*gaze).y, 1.0);
  EXPECT_EQ(std::get<GazeMessage>(*gaze).id, kMaxMessageId);

  auto axes = decodePhoneMessage(R"({"type":"axes","axes":[[1,0],[0,-2],[0.5,0.25]]})");
  ASSERT_TRUE(axes);
  EXPECT_DOUBLE_EQ(std::get<AxesMessage>(*axes).axes[1].y, -2.0);
  EXPECT_DOUBLE_EQ(std::get<AxesMessage>(*axes).axes[2].x, 0.5);

  auto zoom = decodePhoneMessage(R"({"type":"zoom","zoom":0.25})");
  ASSERT_TRUE(zoom);
  EXPECT_DOUBLE_EQ(std::get<ZoomMessage>(*zoom).zoom, 0.25);

  auto ping = decodePhoneMessage(R"({"id":3,"type":"ping"})");
  ASSERT_TRUE(ping);
  EXPECT_EQ(std::get<PingMessage>(*ping).id, 3u);
}

TEST(PhoneMessage, EveryErrorNamesWhatIsWrong) {
  const std::vector<std::pair<std::string, std::string>> cases = {
      {"", "not JSON"},
      {"{", "not JSON"},
      {R"({"type":"gaze","x":NaN,"y":0,"id":1})", "not JSON"},
      {"[1,2]", "message: expected a JSON object, got an array"},
      {R"("gaze")", "message: expected a JSON object, got a string"},
      {R"({})", "type: missing"},
      {R"({"type":3})", "type: expected a string, got a number"},
      {R"({"type":"jump"})", "type: 'jump' is not one of hello, gaze, axes, zoom, ping"},
      {R"({"type":"hello"})", "hello.token: missing"},
      {R"({"type":"hello","token":5})", "hello.token: expected a string, got a number"},
      {R"({"type":"hello","token":"a","extra":1})", "hello.extra: unknown field"},
      {R"({"type":"gaze","y":0.5,"id":1})", "gaze.x: missing"},
      {R"({"type":"gaze","x":0.5,"id":1})", "gaze.y: missing"},
      {R"({"type":"gaze","x":0.5,"y":0.5})", "gaze.id: missing"},
      {R"({"type":"gaze","x":"0.5","y":0.5,"id":1})", "gaze.x: expected a number, got a string"},
      {R"({"type":"gaze","x":1.5,"y":0.5,"id":1})", "gaze.x: 1.5 is outside [0, 1]"},
      {R"({"type":"gaze","x":0.5,"y":-0.01,"id":1})", "gaze.y: -0.01 is outside [0, 1]"},
      {R"({"type":"gaze","x":0.5,"y":1e999,"id":1})", ""},  // either not JSON or not finite
      {R"({"type":"gaze","x":0.5,"y":0.5,"id":-1})", "gaze.id: -1 is not an integer in 0..2^53"},
      {R"({"type":"gaze","x":0.5,"y":0.5,"id":1.5})", "gaze.id: 1.5 is not an integer in 0..2^53"},
      {R"({"type":"gaze","x":0.5,"y":0.5,"id":9007199254740993})",
       "gaze.id: 9007199254740993 is not an integer in 0..2^53"},
      {R"({"type":"gaze","x":0.5,"y":0.5,"id":"1"})", "gaze.id: expected an integer, got a string"},
      {R"({"type":"gaze","x":0.5,"y":0.5,"id":1,"z":0})", "gaze.z: unknown field"},
      {R"({"type":"axes"})", "axes.axes: missing"},
      {R"({"type":"axes","axes":{}})", "axes.axes: expected an array, got an object"},
      {R"({"type":"axes","axes":[[1,0],[0,1]]})", "axes.axes: 2 handles, expected 3 (X, Y, Z)"},
      {R"({"type":"axes","axes":[[1,0],[0,1],[0]]})", "axes.axes[2]: expected [x, y]"},
      {R"({"type":"axes","axes":[[1,0],[0,1],7]})", "axes.axes[2]: expected [x, y]"},
      {R"({"type":"axes","axes":[[1,0],[null,1],[0,0]]})",
       "axes.axes[1][0]: expected a number, got null"},
      {R"({"type":"axes","axes":[[1,0],[0,1],[2,1]]})",
       "axes.axes[2]: length 2.23606797749979 is more than 2"},
      {R"({"type":"zoom"})", "zoom.zoom: missing"},
      {R"({"type":"zoom","zoom":0.2})", "zoom.zoom: 0.2 is outside [0.25, 4]"},
      {R"({"type":"zoom","zoom":4.5})", "zoom.zoom: 4.5 is outside [0.25, 4]"},
      {R"({"type":"zoom","zoom":true})", "zoom.zoom: expected a number, got a boolean"},
      {R"({"type":"ping"})", "ping.id: missing"},
  };
  for (const auto& [text, error] : cases) {
    const std::string got = errorOf(text);
    EXPECT_NE(got, "(decoded)") << text;
    if (!error.empty()) {
      EXPECT_EQ(got, error) << text;
    }
  }
}

TEST(PhoneMessage, RefusesAMessageLongerThanTheLimit) {
  std::string token(kMaxPhoneMessageBytes, 'a');
  EXPECT_EQ(errorOf(R"({"type":"hello","token":")" + token + "\"}"),
            "message: longer than 4096 bytes");
  EXPECT_EQ(errorOf(std::string(kMaxPhoneMessageBytes + 1, ' ')),
            "message: longer than 4096 bytes");
}

TEST(PhoneMessage, ShowsOnlyPrintableBytesOfAnUnknownType) {
  EXPECT_EQ(errorOf("{\"type\":\"a\\u0001b\"}"),
            "type: 'a?b' is not one of hello, gaze, axes, zoom, ping");
}

TEST(PhoneMessage, SurvivesDeepNesting) {
  std::string deep(2000, '[');
  deep += std::string(2000, ']');
  EXPECT_EQ(errorOf(deep), "message: expected a JSON object, got an array");
}

}  // namespace
}  // namespace metawall::web

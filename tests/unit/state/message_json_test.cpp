#include "metawall/state/message_json.h"

#include <gtest/gtest.h>

#include "metawall/v1/snapshot.pb.h"

namespace metawall::state {
namespace {

TEST(MessageJson, SixtyFourBitIntegersAreNumbersWrittenExactly) {
  v1::StatedStats stats;
  stats.set_packets_accepted(12);
  stats.set_instance(18446744073709551615ull);  // beyond a double's 53 bits
  (*stats.mutable_dropped())["bad_mac"] = 3;
  const auto j = messageJson(stats);
  EXPECT_TRUE(j["packets_accepted"].is_number_unsigned());
  EXPECT_EQ(j["packets_accepted"], 12);
  EXPECT_EQ(j["dropped"]["bad_mac"], 3);
  EXPECT_NE(j.dump().find("\"instance\":18446744073709551615"), std::string::npos) << j.dump();
  // Every field is there, zero or not.
  EXPECT_EQ(j["packets_received"], 0);
  EXPECT_TRUE(j["pending_dropped"].is_object());
}

TEST(MessageJson, TimesAreIso8601BesideTheirMicroseconds) {
  v1::Snapshot s;
  s.set_frame(5);
  s.set_latched_time_us(1766361541123456ull);
  auto* d = s.add_devices();
  d->set_device_id(2);
  d->set_source("udp");
  d->mutable_packet()->set_gaze_x(0.1f);
  d->mutable_packet()->set_send_time_us(1);
  const auto j = messageJson(s);
  EXPECT_EQ(j["frame"], 5);
  EXPECT_EQ(j["latched_time_us"], 1766361541123456ull);
  EXPECT_EQ(j["latched_time"], "2025-12-21T23:59:01.123456Z");
  const auto& dev = j["devices"][0];
  EXPECT_EQ(dev["device_id"], 2);
  EXPECT_TRUE(dev["arrival_time"].is_null());  // 0: not set
  EXPECT_EQ(dev["packet"]["send_time"], "1970-01-01T00:00:00.000001Z");
  // A float as the shortest decimal that reads back as it, not its double's expansion.
  EXPECT_EQ(dev["packet"]["gaze_x"].dump(), "0.1");
  EXPECT_TRUE(dev["packet"]["axes"].is_array());
}

TEST(MessageJson, AnUnsetMessageIsNullAndAnUnsetOneofIsLeftOut) {
  v1::DeviceState d;
  EXPECT_TRUE(messageJson(d)["packet"].is_null());
  v1::QueryResponse r;
  r.set_error("frame too old");
  const auto j = messageJson(r);
  EXPECT_EQ(j["error"], "frame too old");
  EXPECT_FALSE(j.contains("snapshot"));
  EXPECT_FALSE(j.contains("stats"));
}

}  // namespace
}  // namespace metawall::state

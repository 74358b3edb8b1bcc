#include "metawall/state/state_service.h"

#include <fmt/format.h>
#include <gtest/gtest.h>

#include <cstdint>
#include <string>
#include <vector>

#include "test_walls.h"

namespace metawall::state {
namespace {

const std::vector<uint8_t> kKey(32, 0x42);

v1::HandheldPacket packet(uint32_t device, uint64_t sequence, float gaze_x = 0.5f,
                          uint64_t frame = 0) {
  v1::HandheldPacket p;
  p.set_version(kWireVersion);
  p.set_device_id(device);
  p.set_boot_id(77);
  p.set_sequence(sequence);
  p.set_gaze_x(gaze_x);
  p.set_zoom(1);
  p.set_frame(frame);
  return p;
}

class StateServiceTest : public ::testing::Test {
 protected:
  StateServiceTest() : service_(options()) {}
  static StateServiceOptions options() {
    StateServiceOptions o;
    o.keys = {{1, kKey}, {2, kKey}};
    o.rate_limit = RateLimit{.packets_per_second = 1000, .burst = 100};
    return o;
  }
  DropReason send(const std::string& datagram, uint64_t source = 1) {
    return service_.ingest(std::as_bytes(std::span(datagram.data(), datagram.size())),
                           datagram.size(), source, now_us_, 5000);
  }
  v1::QueryResponse ask(const v1::QueryRequest& request) {
    const auto bytes = service_.answer(request, now_us_, 6000 + now_us_).bytes;
    v1::QueryResponse response;
    EXPECT_TRUE(response.ParseFromArray(bytes.data(), static_cast<int>(bytes.size())));
    // Written by hand (a snapshot in one go, wrapped in its response): what protobuf writes.
    EXPECT_EQ(std::string(bytes), response.SerializeAsString());
    return response;
  }
  v1::QueryResponse latch(uint64_t frame) {
    v1::QueryRequest r;
    r.set_snapshot_frame(frame);
    return ask(r);
  }
  std::string latchBytes(uint64_t frame) {
    v1::QueryRequest r;
    r.set_snapshot_frame(frame);
    return std::string(service_.answer(r, now_us_, 6000 + now_us_).bytes);
  }

  StateService service_;
  int64_t now_us_ = 0;
};

TEST_F(StateServiceTest, CountsEveryDatagramUnderItsReason) {
  EXPECT_EQ(send(sealPacket(packet(1, 1), kKey)), DropReason::kNone);
  EXPECT_EQ(send(sealPacket(packet(1, 1), kKey)), DropReason::kReplayed);
  EXPECT_EQ(send(sealPacket(packet(1, 2), {})), DropReason::kUnsigned);
  EXPECT_EQ(send(sealPacket(packet(1, 3), std::vector<uint8_t>(32, 1))), DropReason::kBadMac);
  EXPECT_EQ(send(sealPacket(packet(9, 1), kKey)), DropReason::kUnknownDevice);
  EXPECT_EQ(send(std::string(2000, 'x')), DropReason::kOversized);
  EXPECT_EQ(send(std::string("\x0a\x05\x01", 3)), DropReason::kTruncated);
  auto v2 = packet(1, 4);
  v2.set_version(2);
  EXPECT_EQ(send(sealPacket(v2, kKey)), DropReason::kBadVersion);
  const auto stats = service_.stats(now_us_);
  EXPECT_EQ(stats.packets_received(), 8u);
  EXPECT_EQ(stats.packets_accepted(), 1u);
  for (const char* reason : {"replayed", "unsigned", "bad_mac", "unknown_device", "oversized",
                             "truncated", "bad_version"}) {
    ASSERT_EQ(stats.dropped().count(reason), 1u) << reason;
    EXPECT_EQ(stats.dropped().at(reason), 1u) << reason;
  }
  EXPECT_EQ(stats.devices_active(), 1u);
}

TEST_F(StateServiceTest, RateLimitsEachSource) {
  int limited = 0;
  for (uint64_t s = 1; s <= 200; ++s) {
    limited += send(sealPacket(packet(1, s), kKey), /*source=*/1) == DropReason::kRateLimited;
  }
  EXPECT_EQ(limited, 100);
  EXPECT_EQ(send(sealPacket(packet(2, 1), kKey), /*source=*/2), DropReason::kNone);
  EXPECT_EQ(service_.dropped(DropReason::kRateLimited), 100u);
}

TEST_F(StateServiceTest, LatchedSnapshotIsTheSameBytesForEveryRequest) {
  ASSERT_EQ(send(sealPacket(packet(1, 1, 0.1f), kKey)), DropReason::kNone);
  const std::string first = latchBytes(1);
  now_us_ += 1000;
  ASSERT_EQ(send(sealPacket(packet(1, 2, 0.9f), kKey)), DropReason::kNone);
  EXPECT_EQ(latchBytes(1), first);
  const auto one = latch(1);
  ASSERT_TRUE(one.has_snapshot());
  EXPECT_EQ(one.snapshot().frame(), 1u);
  EXPECT_FLOAT_EQ(one.snapshot().devices(0).packet().gaze_x(), 0.1f);
  const auto two = latch(2);
  EXPECT_FLOAT_EQ(two.snapshot().devices(0).packet().gaze_x(), 0.9f);
  EXPECT_EQ(service_.latches(), 2u);
}

TEST_F(StateServiceTest, RetiringALatchKeepsItsBytesAndFreesItsBufferForTheNext) {
  ASSERT_EQ(send(sealPacket(packet(1, 1, 0.4f), kKey)), DropReason::kNone);
  v1::QueryRequest r;
  r.set_snapshot_frame(1);
  const void* buffer = nullptr;
  std::string one;
  {
    const StateService::Answer a = service_.answer(r, now_us_, 6000);
    EXPECT_TRUE(a.latched_now);
    buffer = a.latched.get();
    one = std::string(a.bytes);
  }
  service_.retireLatch();
  const StateService::Answer again = service_.answer(r, now_us_, 6000);
  EXPECT_FALSE(again.latched_now);
  EXPECT_NE(again.latched.get(), buffer);  // the latch holds a copy now
  EXPECT_EQ(std::string(again.bytes), one);
  ASSERT_EQ(send(sealPacket(packet(1, 2, 0.8f), kKey)), DropReason::kNone);
  r.set_snapshot_frame(2);
  const StateService::Answer two = service_.answer(r, now_us_, 6000);
  EXPECT_TRUE(two.latched_now);
  EXPECT_EQ(two.latched.get(), buffer);      // written into the same, warm buffer
  EXPECT_EQ(std::string(again.bytes), one);  // frame 1's copy is untouched
  EXPECT_NE(std::string(two.bytes), one);
  // Latching again before a retire retires first: frame 2 keeps its bytes.
  const std::string two_bytes(two.bytes);
  r.set_snapshot_frame(3);
  service_.answer(r, now_us_, 6000);
  r.set_snapshot_frame(2);
  EXPECT_EQ(std::string(service_.answer(r, now_us_, 6000).bytes), two_bytes);
}

TEST_F(StateServiceTest, LatchedBytesAreSharedAndOutliveTheLatch) {
  ASSERT_EQ(send(sealPacket(packet(1, 1, 0.4f), kKey)), DropReason::kNone);
  v1::QueryRequest r;
  r.set_snapshot_frame(1);
  const StateService::Answer first = service_.answer(r, now_us_, 6000);
  ASSERT_NE(first.latched, nullptr);
  EXPECT_EQ(first.bytes.data(), first.latched->data());  // the answer is the latched bytes
  const StateService::Answer again = service_.answer(r, now_us_, 6000);
  EXPECT_EQ(again.latched, first.latched);  // the same bytes, not a copy
  const std::string kept(first.bytes);
  // Latch far ahead: frame 1 is forgotten, but a holder (a connection still sending) keeps it.
  for (uint64_t f = 2; f <= 200; ++f) latch(f);
  EXPECT_EQ(first.latched.use_count(), 2);  // `first` and `again`, no longer the latch
  EXPECT_EQ(*first.latched, kept);
  r.set_current(true);
  EXPECT_EQ(service_.answer(r, now_us_, 6000).latched, nullptr);  // not latched: not shared
}

TEST_F(StateServiceTest, RefusesFramesOlderThanTheKeptSnapshots) {
  for (uint64_t f = 1; f <= 100; ++f) latch(f);
  EXPECT_TRUE(latch(37).has_snapshot());
  const auto old = latch(36);
  ASSERT_TRUE(old.has_error());
  EXPECT_NE(old.error().find("too old"), std::string::npos);
  EXPECT_TRUE(latch(0).has_error());
}

TEST_F(StateServiceTest, AFrameTooOldAfterAPauseStartsANewRunOfFrames) {
  // A wall at 30 frames/s: device 2 at gaze 0.3 in every frame up to 100.
  ASSERT_EQ(send(sealPacket(packet(2, 1, 0.3f), kKey)), DropReason::kNone);
  for (uint64_t f = 1; f <= 100; ++f, now_us_ += 33'333) latch(f);
  EXPECT_TRUE(latch(3).has_error());  // a laggard while the wall runs: refused
  ASSERT_EQ(send(sealPacket(packet(2, 2, 0.8f), kKey)), DropReason::kNone);
  now_us_ += kNewRunAfterIdleUs / 2;
  EXPECT_TRUE(latch(1).has_error());  // not paused long enough yet
  EXPECT_EQ(service_.newRuns(), 0u);

  // The master and the renderers restarted: frames from 1 again, with the state of now.
  now_us_ += kNewRunAfterIdleUs / 2;
  v1::QueryRequest first;
  first.set_snapshot_frame(1);
  const StateService::Answer answer = service_.answer(first, now_us_, 6000);
  EXPECT_TRUE(answer.new_run);
  EXPECT_TRUE(answer.latched_now);
  EXPECT_EQ(service_.newRuns(), 1u);
  const std::string frame1(answer.bytes);
  service_.retireLatch();
  const auto again = latch(1);
  ASSERT_TRUE(again.has_snapshot());
  EXPECT_EQ(again.SerializeAsString(), frame1);  // latched: the same bytes for every renderer
  EXPECT_FLOAT_EQ(again.snapshot().devices(0).packet().gaze_x(), 0.8f);
  // The old run's latches are forgotten: its frames 37-100 are latched anew when the new run
  // gets there, not served from before the restart.
  ASSERT_EQ(send(sealPacket(packet(2, 3, 0.9f), kKey)), DropReason::kNone);
  for (uint64_t f = 2; f <= 40; ++f, now_us_ += 33'333) latch(f);
  EXPECT_FLOAT_EQ(latch(40).snapshot().devices(0).packet().gaze_x(), 0.9f);
  EXPECT_EQ(latch(40).snapshot().frame(), 40u);
  EXPECT_EQ(service_.newRuns(), 1u);
}

TEST_F(StateServiceTest, ASlowWallsPauseMustLastFourOfItsFrames) {
  // 3 s per frame (a big model on a software renderer): a pause of 5 s is a slow frame.
  for (uint64_t f = 1; f <= 100; ++f, now_us_ += 3'000'000) latch(f);
  now_us_ += 5'000'000 - 3'000'000;
  EXPECT_TRUE(latch(3).has_error());
  now_us_ += 8'000'000;  // 13 s: more than four frames
  EXPECT_TRUE(latch(3).has_snapshot());
  EXPECT_EQ(service_.newRuns(), 1u);
}

TEST_F(StateServiceTest, CurrentAndEmptyRequests) {
  ASSERT_EQ(send(sealPacket(packet(2, 1, 0.3f), kKey)), DropReason::kNone);
  v1::QueryRequest r;
  r.set_current(true);
  const auto current = ask(r);
  ASSERT_TRUE(current.has_snapshot());
  EXPECT_EQ(current.snapshot().frame(), 0u);
  EXPECT_EQ(current.snapshot().primary_device_id(), 2u);
  EXPECT_TRUE(ask(v1::QueryRequest()).has_error());
  r.set_stats(true);
  EXPECT_EQ(ask(r).stats().packets_accepted(), 1u);
}

TEST_F(StateServiceTest, LatchingAppliesFrameLockedPackets) {
  for (uint64_t f = 1; f <= 3; ++f) {
    ASSERT_EQ(send(sealPacket(packet(1, f, 0.1f * static_cast<float>(f), f), kKey)),
              DropReason::kNone);
  }
  EXPECT_FLOAT_EQ(latch(2).snapshot().devices(0).packet().gaze_x(), 0.2f);
  EXPECT_FLOAT_EQ(latch(3).snapshot().devices(0).packet().gaze_x(), 0.3f);
  EXPECT_FLOAT_EQ(latch(2).snapshot().devices(0).packet().gaze_x(), 0.2f);  // latched
}

// A request for frame 2^64-1 (or anything past the window ahead of the newest latched frame) is
// refused and counted, and it takes nothing from the frame-locked packets still to be latched:
// frames 6-20 get the same snapshots as in a run without it.
TEST_F(StateServiceTest, AFrameTooFarAheadIsRefusedAndLeavesFrameLockedPacketsAlone) {
  const auto script = [&](StateService& service) {
    for (uint64_t f = 1; f <= 20; ++f) {
      const std::string d = sealPacket(packet(1, f, 0.01f * static_cast<float>(f), f), kKey);
      EXPECT_EQ(service.ingest(std::as_bytes(std::span(d.data(), d.size())), d.size(), 1, 0, 5000),
                DropReason::kNone);
    }
  };
  StateService clean(options());
  script(clean);
  script(service_);
  for (uint64_t f = 1; f <= 5; ++f) latch(f);
  const auto far = latch(UINT64_MAX);
  ASSERT_TRUE(far.has_error());
  EXPECT_NE(far.error().find("above the largest frame number"), std::string::npos) << far.error();
  const auto ahead = latch(5 + kLatchAhead + 1);
  ASSERT_TRUE(ahead.has_error());
  EXPECT_NE(ahead.error().find("too far ahead"), std::string::npos) << ahead.error();
  EXPECT_EQ(service_.refusedAhead(), 2u);
  EXPECT_EQ(service_.latches(), 5u);
  // Within the window: latched, and still the frames between keep their packets.
  EXPECT_TRUE(latch(5 + kLatchAhead).has_snapshot());
  v1::QueryRequest r;
  for (uint64_t f = 6; f <= 20; ++f) {
    r.set_snapshot_frame(f);
    const std::string expected(clean.answer(r, now_us_, 6000 + now_us_).bytes);
    EXPECT_EQ(latchBytes(f), expected) << "frame " << f;
  }
  EXPECT_EQ(service_.refusedTooOld(), 0u);
}

TEST_F(StateServiceTest, AFirstFrameWhenNothingIsLatchedMayBeAnyFrameOfTheWall) {
  EXPECT_TRUE(latch(5'000'000).has_snapshot());  // stated started while the wall ran
  EXPECT_TRUE(latch(5'000'001).has_snapshot());
  StateService fresh(options());
  v1::QueryRequest r;
  r.set_snapshot_frame(kMaxFrameNumber + 1);
  v1::QueryResponse response;
  ASSERT_TRUE(response.ParseFromString(std::string(fresh.answer(r, 0, 6000).bytes)));
  EXPECT_TRUE(response.has_error());
  EXPECT_EQ(fresh.refusedAhead(), 1u);
}

// peek_frame: the latched snapshot if there is one, else the current state; never latching, and
// never applying a frame-locked packet.
TEST_F(StateServiceTest, PeekNeverLatches) {
  ASSERT_EQ(send(sealPacket(packet(1, 1, 0.1f), kKey)), DropReason::kNone);
  ASSERT_EQ(send(sealPacket(packet(1, 2, 0.3f, /*frame=*/3), kKey)), DropReason::kNone);
  v1::QueryRequest peek;
  peek.set_peek_frame(3);
  const auto before = ask(peek);
  ASSERT_TRUE(before.has_snapshot());
  EXPECT_EQ(before.snapshot().frame(), 0u);  // not latched: the current state
  EXPECT_FLOAT_EQ(before.snapshot().devices(0).packet().gaze_x(), 0.1f);
  EXPECT_EQ(service_.latches(), 0u);
  EXPECT_EQ(service_.latched().size(), 0u);
  EXPECT_EQ(service_.devices().counts(now_us_).pending, 1u);
  const std::string latched = latchBytes(3);
  const auto after = ask(peek);
  EXPECT_EQ(after.SerializeAsString(), latched);
  EXPECT_FLOAT_EQ(after.snapshot().devices(0).packet().gaze_x(), 0.3f);
  peek.set_peek_frame(0);
  EXPECT_TRUE(ask(peek).has_error());
  EXPECT_EQ(service_.latches(), 1u);
}

// With device keys: the time rules of device_table.h, counted under their reasons.
TEST_F(StateServiceTest, SignedPacketsOutOfTimeOrOfAnOldBootAreCounted) {
  constexpr uint64_t kNow = 1'765'000'000'000'000ull;
  const auto at = [&](v1::HandheldPacket p, uint64_t boot, uint64_t send_us) {
    p.set_boot_id(boot);
    p.set_send_time_us(send_us);
    const std::string d = sealPacket(p, kKey);
    return service_.ingest(std::as_bytes(std::span(d.data(), d.size())), d.size(), 1, now_us_,
                           kNow);
  };
  EXPECT_EQ(at(packet(1, 1), 1, kNow - 40'000'000), DropReason::kClockSkew);
  EXPECT_EQ(at(packet(1, 1), 1, kNow - 1'000'000), DropReason::kNone);
  EXPECT_EQ(at(packet(1, 1), 2, kNow), DropReason::kNone);
  EXPECT_EQ(at(packet(1, 7), 1, kNow - 500'000), DropReason::kOldBoot);
  EXPECT_EQ(service_.dropped(DropReason::kClockSkew), 1u);
  EXPECT_EQ(service_.dropped(DropReason::kOldBoot), 1u);
  const auto stats = service_.stats(now_us_);
  EXPECT_EQ(stats.dropped().at("clock_skew"), 1u);
  EXPECT_EQ(stats.dropped().at("old_boot"), 1u);
  // Without keys the stamps are not checked.
  StateService open(StateServiceOptions{});
  const std::string d = sealPacket(packet(1, 1), {});
  EXPECT_EQ(open.ingest(std::as_bytes(std::span(d.data(), d.size())), d.size(), 1, 0, kNow),
            DropReason::kNone);
}

TEST_F(StateServiceTest, PointerUpdatesBecomeUsbDevices) {
  service_.pointerUpdate(50, 1.5, 0.25, 3, 999, now_us_, 1234);
  const auto s = latch(1).snapshot();
  ASSERT_EQ(s.devices_size(), 1);
  EXPECT_EQ(s.devices(0).source(), "usb");
  EXPECT_FLOAT_EQ(s.devices(0).packet().gaze_x(), 1.0f);  // clamped
  EXPECT_FLOAT_EQ(s.devices(0).packet().gaze_y(), 0.25f);
  EXPECT_EQ(s.devices(0).packet().buttons(), 3u);
  EXPECT_EQ(s.devices(0).packet().axes_size(), 3);
  now_us_ += 3'000'000;
  EXPECT_TRUE(latch(2).snapshot().devices(0).stale());
}

// Gaze prediction on: a live device's packets feed its motion, and every snapshot carries where
// its gaze will be the lead past the snapshot (the newest packet carried on by its age and the
// lead), the bytes as protobuf writes them; frame-locked devices and quiet ones are not predicted.
class GazePredictionTest : public ::testing::Test {
 protected:
  static StateServiceOptions options(bool enabled) {
    StateServiceOptions o;
    o.prediction.enabled = enabled;
    o.prediction.geometry = wall::testing::paperWall();
    o.prediction.lead_ms = 50;
    return o;
  }
  // A pursuit of a tenth of the wall a second to the right, a packet every 4 ms from the
  // device's clock's 1 s, arriving 1 ms after it was sent.
  static void pursue(StateService& s, uint32_t device, uint64_t frame = 0) {
    for (uint64_t k = 0; k < 50; ++k) {
      v1::HandheldPacket p =
          packet(device, k + 1, static_cast<float>(0.3 + 0.1 * 0.004 * k), frame);
      p.set_send_time_us(1'000'000 + 4'000 * k);
      const std::string d = sealPacket(p, {});
      ASSERT_EQ(s.ingest(std::as_bytes(std::span(d.data(), d.size())), d.size(), 1,
                         static_cast<int64_t>(4'000 * k), 1'001'000 + 4'000 * k),
                DropReason::kNone);
    }
  }
  static v1::QueryResponse latch(StateService& s, uint64_t frame, uint64_t wall_us) {
    v1::QueryRequest r;
    r.set_snapshot_frame(frame);
    const auto bytes = s.answer(r, 200'000, wall_us).bytes;
    v1::QueryResponse response;
    EXPECT_TRUE(response.ParseFromArray(bytes.data(), static_cast<int>(bytes.size())));
    EXPECT_EQ(std::string(bytes), response.SerializeAsString());
    return response;
  }
  static constexpr uint64_t kLastArrival = 1'001'000 + 4'000 * 49;
};

TEST_F(GazePredictionTest, ALiveDevicesGazeIsCarriedOnByItsAgeAndTheLead) {
  StateService s(options(true));
  pursue(s, 3);
  const auto snapshot = latch(s, 1, kLastArrival + 10'000).snapshot();
  ASSERT_EQ(snapshot.predicted_size(), 1);
  const v1::PredictedGaze& p = snapshot.predicted(0);
  EXPECT_EQ(p.device_id(), 3u);
  EXPECT_EQ(p.movement(), "pursuit");
  EXPECT_NEAR(p.ahead_ms(), 60.0, 1e-6);  // 10 ms old, 50 ms of lead
  const float last = snapshot.devices(0).packet().gaze_x();
  EXPECT_NEAR(p.gaze_x(), last + 0.1 * 0.060, 2e-4);
  EXPECT_NEAR(p.gaze_y(), snapshot.devices(0).packet().gaze_y(), 1e-6);
  // The measured gaze is still the device's, in its packet.
  EXPECT_FLOAT_EQ(last, static_cast<float>(0.3 + 0.1 * 0.004 * 49));
  // A device heard from no more for longer than the stale timeout is not predicted.
  EXPECT_EQ(latch(s, 2, kLastArrival + 3'000'000).snapshot().predicted_size(), 0);
}

TEST_F(GazePredictionTest, OffByDefaultAndNeverForFrameLockedPackets) {
  StateService off(options(false));
  pursue(off, 3);
  EXPECT_EQ(latch(off, 1, kLastArrival).snapshot().predicted_size(), 0);
  StateService locked(options(true));
  pursue(locked, 4, /*frame=*/7);  // a script's packets for frame 7
  const auto snapshot = latch(locked, 7, kLastArrival).snapshot();
  EXPECT_EQ(snapshot.devices_size(), 1);
  EXPECT_EQ(snapshot.predicted_size(), 0);
}

// A snapshot over the answer limit is answered with an error at once (a renderer is told, not
// left to time out), counted, and the same for every request of a frame latched so.
TEST(StateService, ASnapshotOverTheAnswerLimitIsAnsweredWithAnError) {
  StateServiceOptions o;
  o.max_answer_bytes = 300;
  StateService service(o);
  for (uint32_t id = 1; id <= 20; ++id) {
    const std::string d = sealPacket(packet(id, 1), {});
    ASSERT_EQ(service.ingest(std::as_bytes(std::span(d.data(), d.size())), d.size(), 1, 0, 5000),
              DropReason::kNone);
  }
  const auto ask = [&](const v1::QueryRequest& request) {
    const auto answer = service.answer(request, 0, 6000);
    EXPECT_LE(answer.bytes.size(), o.max_answer_bytes);
    v1::QueryResponse response;
    EXPECT_TRUE(
        response.ParseFromArray(answer.bytes.data(), static_cast<int>(answer.bytes.size())));
    return response;
  };
  v1::QueryRequest current;
  current.set_current(true);
  const auto now = ask(current);
  ASSERT_TRUE(now.has_error());
  EXPECT_NE(now.error().find("the snapshot of 20 devices is"), std::string::npos) << now.error();
  EXPECT_NE(now.error().find("over the query answer limit of 300 bytes"), std::string::npos);
  v1::QueryRequest frame;
  frame.set_snapshot_frame(1);
  EXPECT_TRUE(ask(frame).has_error());
  EXPECT_TRUE(ask(frame).has_error());
  EXPECT_EQ(service.latches(), 1u);  // latched once: the renderers stay in step
  EXPECT_EQ(service.refusedTooLarge(), 3u);
  v1::QueryRequest stats;
  stats.set_stats(true);
  EXPECT_TRUE(ask(stats).has_stats());
  // Within the limit, the same service answers as ever.
  StateService roomy(StateServiceOptions{});
  EXPECT_EQ(roomy.refusedTooLarge(), 0u);
}

TEST(StateService, ADeviceCapWhoseSnapshotCannotFitIsRefusedSayingWhatFits) {
  EXPECT_TRUE(checkSnapshotFits(kDefaultMaxDevices, kDefaultMaxAnswerBytes));
  EXPECT_LE(maxSnapshotBytes(kDefaultMaxDevices), kDefaultMaxAnswerBytes);
  size_t fit = 1;
  while (maxSnapshotBytes(fit + 1) <= kDefaultMaxAnswerBytes) ++fit;
  EXPECT_TRUE(checkSnapshotFits(fit, kDefaultMaxAnswerBytes));
  const auto too_many = checkSnapshotFits(fit + 1, kDefaultMaxAnswerBytes);
  ASSERT_FALSE(too_many);
  EXPECT_NE(too_many.error().message().find(fmt::format("at most {} devices fit", fit)),
            std::string::npos)
      << too_many.error().message();
  const auto twenty_k = checkSnapshotFits(20'000, kDefaultMaxAnswerBytes);
  ASSERT_FALSE(twenty_k);
  EXPECT_NE(twenty_k.error().message().find("a snapshot of 20000 devices may take"),
            std::string::npos)
      << twenty_k.error().message();
}

// Once frames are latched, a frame-locked packet far beyond the newest is dropped and counted
// like any other datagram; the table's own drops and evictions show in the stats.
TEST_F(StateServiceTest, AFrameLockedPacketFarAheadOfTheWallIsDroppedAndCounted) {
  ASSERT_EQ(send(sealPacket(packet(1, 1, 0.5f, 1'000'000'000'000), kKey)), DropReason::kNone);
  EXPECT_EQ(service_.devices().counts(now_us_).pending, 1u);
  ASSERT_TRUE(latch(10).has_snapshot());
  EXPECT_EQ(service_.devices().newestLatched(), 10u);
  EXPECT_EQ(service_.devices().counts(now_us_).pending, 0u);  // forgotten at the latch
  EXPECT_EQ(send(sealPacket(packet(1, 2, 0.5f, 10 + kDefaultMaxPendingPerDevice + 1), kKey)),
            DropReason::kFrameTooFarAhead);
  EXPECT_EQ(send(sealPacket(packet(1, 3, 0.5f, 10 + kDefaultMaxPendingPerDevice), kKey)),
            DropReason::kNone);
  const auto stats = service_.stats(now_us_);
  EXPECT_EQ(stats.dropped().at("frame_too_far_ahead"), 1u);
  EXPECT_EQ(stats.pending_dropped().at("too_far_ahead"), 1u);
  EXPECT_EQ(stats.pending_packets(), 1u);
  EXPECT_EQ(stats.devices_evicted(), 0u);
  EXPECT_EQ(stats.newest_latched_frame(), 10u);
}

}  // namespace
}  // namespace metawall::state

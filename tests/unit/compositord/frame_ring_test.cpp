// One compositor's frames from grant to present (daemons/compositord frame_ring.h), without
// processes: frames composite in order once complete or at their deadline, the ring of D + 1
// slots holds composited frames until their release, releases drop older frames unshown, a
// renderer that left is named missing, skips and a start over, and what reaches the sinks and
// the stats log.
#include <gtest/gtest.h>

#include <google/protobuf/util/json_util.h>

#include <algorithm>
#include <filesystem>
#include <fstream>
#include <memory>
#include <string>
#include <vector>

#include "frame_ring.h"
#include "metawall/net/metrics.h"
#include "metawall/pixels/fragment_codec.h"
#include "metawall/pixels/image.h"
#include "metawall/pixels/overlay.h"
#include "metawall/scanout/png_io.h"
#include "metawall/scanout/png_tile_sink.h"
#include "metawall/v1/frame_stats.pb.h"
#include "temp_dir.h"

namespace metawall::compositord {
namespace {

namespace fs = std::filesystem;

constexpr int kTile = 16;
constexpr uint64_t kT0 = 1'000'000'000;  // a wall clock, µs
constexpr uint64_t kFar = kT0 + 60'000'000;
const uint32_t kBackground = pixels::packRgba(0x10, 0x20, 0x30);
const uint32_t kRed = pixels::packRgba(200, 0, 0);
const uint32_t kBlue = pixels::packRgba(0, 0, 200);

// One 16 x 16 tile at the wall's origin, renderers 0 and 1, D = 2.
FrameRingConfig oneTile() {
  FrameRingConfig c;
  c.compositor_id = 3;
  c.tile_width_px = kTile;
  c.tile_height_px = kTile;
  c.tile_coords = {{0, 0}};
  c.tile_rects = {{0, 0, kTile, kTile}};
  c.renderers = {0, 1};
  c.frames_in_flight = 2;
  c.background_rgba = kBackground;
  return c;
}

// Renderer `renderer`'s fragment of `frame`: its whole 16 x 16 viewport over the tile in one
// colour at one depth, or nothing drawn (`vacant`).
v1::Fragment fragment(uint64_t frame, uint32_t renderer, uint32_t rgba, uint32_t depth,
                      bool vacant = false) {
  pixels::ViewportImage image(kTile, kTile);
  if (!vacant) {
    std::fill(image.rgba().begin(), image.rgba().end(), rgba);
    std::fill(image.depth().begin(), image.depth().end(), depth);
  }
  pixels::FragmentEncoder encoder;
  v1::Fragment f;
  const wall::Rect tiles[] = {{0, 0, kTile, kTile}};
  encoder.encode(image, pixels::ViewportPlacement{0, 0, 1}, tiles, f);
  f.set_frame(frame);
  f.set_renderer_id(renderer);
  f.set_level(renderer);
  return f;
}

class FrameRingTest : public ::testing::Test {
 protected:
  FrameRingTest() : m(registry), ring(oneTile(), {}, std::nullopt, m) {}

  void add(uint64_t frame, uint32_t renderer, uint32_t rgba = 0, bool vacant = true) {
    ASSERT_TRUE(ring.add(fragment(frame, renderer, rgba, 100 + renderer, vacant), 0))
        << "frame " << frame << " renderer " << renderer;
  }
  // Grants `frame` and has both renderers send it; composites it.
  FrameRing::Slot* completeFrame(uint64_t frame) {
    ring.granted(frame, kFar, kT0);
    add(frame, 0);
    add(frame, 1);
    return ring.compositeNext(kT0);
  }

  net::MetricsRegistry registry;
  CompositorMetrics m;
  FrameRing ring;
};

TEST_F(FrameRingTest, FrameCompositesOnceEveryRendererSentIt) {
  ring.granted(1, kFar, kT0 + 5);
  add(1, 0);
  EXPECT_EQ(ring.compositeNext(kT0), nullptr) << "renderer 1 has not sent frame 1";
  add(1, 1);
  FrameRing::Slot* slot = ring.compositeNext(kT0);
  ASSERT_NE(slot, nullptr);
  EXPECT_EQ(slot->frame, 1u);
  EXPECT_FALSE(slot->stats.degraded);
  EXPECT_EQ(slot->stats.compositor, 3u);
  EXPECT_EQ(slot->stats.grant_time_us, kT0 + 5);
  ASSERT_EQ(slot->stats.renderers.size(), 2u);
  EXPECT_EQ(slot->stats.renderers[1].id, 1u);
  const auto& sr = slot->swap_ready.swap_ready();
  EXPECT_EQ(sr.frame(), 1u);
  EXPECT_EQ(sr.compositor_id(), 3u);
  EXPECT_FALSE(sr.degraded());
  EXPECT_EQ(ring.lastCompleted(), 1u);
  EXPECT_EQ(ring.framesComposited(), 1u);
  EXPECT_EQ(m.composited.value(), 1u);
  EXPECT_EQ(m.fragments.value(), 2u);
  EXPECT_EQ(ring.compositeNext(kT0), nullptr);
}

TEST_F(FrameRingTest, FrameMissingARendererCompositesAtItsDeadlineDegraded) {
  ring.granted(1, kT0 + 500, kT0);
  add(1, 1);
  ASSERT_EQ(ring.nextDeadline(), kT0 + 500);
  EXPECT_TRUE(ring.frameOpen());
  EXPECT_EQ(ring.compositeNext(kT0 + 499), nullptr);
  FrameRing::Slot* slot = ring.compositeNext(kT0 + 500);
  ASSERT_NE(slot, nullptr);
  EXPECT_TRUE(slot->stats.degraded);
  EXPECT_EQ(slot->stats.missing_renderers, (std::vector<uint32_t>{0}));
  EXPECT_TRUE(slot->swap_ready.swap_ready().degraded());
  ASSERT_EQ(slot->swap_ready.swap_ready().missing_renderers_size(), 1);
  EXPECT_EQ(slot->swap_ready.swap_ready().missing_renderers(0), 0u);
  EXPECT_EQ(ring.framesDegraded(), 1u);
  EXPECT_EQ(m.degraded.value(), 1u);
  EXPECT_FALSE(ring.frameOpen());
  EXPECT_FALSE(ring.nextDeadline().has_value());
}

TEST_F(FrameRingTest, LaterFrameWaitsForTheOneBefore) {
  ring.granted(1, kFar, kT0);
  ring.granted(2, kFar, kT0);
  add(2, 0);
  add(2, 1);
  EXPECT_EQ(ring.compositeNext(kT0), nullptr);
  add(1, 0);
  add(1, 1);
  FrameRing::Slot* first = ring.compositeNext(kT0);
  ASSERT_NE(first, nullptr);
  EXPECT_EQ(first->frame, 1u);
  FrameRing::Slot* second = ring.compositeNext(kT0);
  ASSERT_NE(second, nullptr);
  EXPECT_EQ(second->frame, 2u);
}

TEST_F(FrameRingTest, DroppedFragmentsAreCountedByReason) {
  ring.granted(1, kFar, kT0);
  add(1, 0);
  EXPECT_FALSE(ring.add(fragment(1, 0, 0, 100, true), 0)) << "a second fragment of renderer 0";
  EXPECT_FALSE(ring.add(fragment(1, 7, 0, 100, true), 0)) << "renderer 7 is not expected";
  EXPECT_FALSE(ring.add(fragment(4, 1, 0, 100, true), 0)) << "beyond the window of D = 2";
  add(1, 1);
  ASSERT_NE(ring.compositeNext(kT0), nullptr);
  EXPECT_FALSE(ring.add(fragment(1, 1, 0, 100, true), 0)) << "frame 1 is composited";
  EXPECT_EQ(m.dropped.with("duplicate").value(), 1u);
  EXPECT_EQ(m.dropped.with("unexpected_renderer").value(), 1u);
  EXPECT_EQ(m.dropped.with("too_far_ahead").value(), 1u);
  EXPECT_EQ(m.dropped.with("late").value(), 1u);
}

// D = 2: three slots. Frames 1..3 composited and unreleased fill them; frame 4 would take
// frame 1's slot, so it waits for frame 1's release.
TEST_F(FrameRingTest, RingHoldsDPlusOneFramesUntilTheirRelease) {
  ASSERT_NE(completeFrame(1), nullptr);
  ASSERT_NE(completeFrame(2), nullptr);
  ASSERT_NE(completeFrame(3), nullptr);
  ring.granted(4, kT0 + 10, kT0);
  add(4, 0);
  add(4, 1);
  EXPECT_EQ(ring.compositeNext(kFar), nullptr);
  EXPECT_FALSE(ring.nextDeadline().has_value()) << "a release frees the slot, not a time";
  EXPECT_TRUE(ring.frameOpen());
  EXPECT_EQ(ring.heldSlots().size(), 3u);

  EXPECT_TRUE(ring.release(1, kT0 + 100, kT0 + 130));
  EXPECT_EQ(ring.lastPresented(), 1u);
  EXPECT_EQ(m.presented.value(), 1u);
  FrameRing::Slot* slot = ring.compositeNext(kT0);
  ASSERT_NE(slot, nullptr);
  EXPECT_EQ(slot->frame, 4u);
}

TEST_F(FrameRingTest, ReleaseDropsOlderFramesUnshownAndIgnoresOldReleases) {
  ASSERT_NE(completeFrame(1), nullptr);
  ASSERT_NE(completeFrame(2), nullptr);
  // Frame 2 released: frame 1, composited here, was released without this compositor.
  EXPECT_TRUE(ring.release(2, kT0, kT0));
  EXPECT_EQ(m.unpresented.value(), 1u);
  EXPECT_EQ(m.presented.value(), 1u);
  EXPECT_EQ(ring.lastPresented(), 2u);
  EXPECT_EQ(ring.releasedThrough(), 2u);
  EXPECT_TRUE(ring.heldSlots().empty());
  EXPECT_FALSE(ring.release(1, kT0, kT0));
  EXPECT_FALSE(ring.release(2, kT0, kT0));
  // A release of a frame not composited here presents nothing.
  EXPECT_FALSE(ring.release(3, kT0, kT0));
  EXPECT_EQ(ring.releasedThrough(), 3u);
  EXPECT_EQ(m.presented.value(), 1u);
}

TEST_F(FrameRingTest, DropBeforeDiscardsOnlyOlderComposited) {
  ASSERT_NE(completeFrame(1), nullptr);
  ASSERT_NE(completeFrame(2), nullptr);
  ring.dropBefore(2);
  const auto held = ring.heldSlots();
  ASSERT_EQ(held.size(), 1u);
  EXPECT_EQ(held[0]->frame, 2u);
  EXPECT_EQ(held[0]->swap_ready.swap_ready().frame(), 2u);
  EXPECT_EQ(m.unpresented.value(), 1u);
}

TEST_F(FrameRingTest, RendererThatLeftIsNamedMissingUntilItComesBack) {
  ring.rendererLeft(1);
  ring.granted(1, kFar, kT0);
  add(1, 0);
  FrameRing::Slot* slot = ring.compositeNext(kT0);
  ASSERT_NE(slot, nullptr) << "frames stop waiting for renderer 1";
  EXPECT_TRUE(slot->stats.degraded);
  EXPECT_EQ(slot->stats.missing_renderers, (std::vector<uint32_t>{1}));

  ring.rendererJoined(1);
  ring.granted(2, kFar, kT0);
  add(2, 0);
  EXPECT_EQ(ring.compositeNext(kT0), nullptr) << "frames wait for renderer 1 again";
  add(2, 1);
  slot = ring.compositeNext(kT0);
  ASSERT_NE(slot, nullptr);
  EXPECT_FALSE(slot->stats.degraded);
}

TEST_F(FrameRingTest, FastForwardCountsTheFramesSkippedAndSkipPastDoesNot) {
  ring.fastForward(4);
  EXPECT_EQ(ring.lastCompleted(), 4u);
  EXPECT_EQ(m.skipped.value(), 4u);
  ring.fastForward(3);  // already behind
  EXPECT_EQ(m.skipped.value(), 4u);
  ring.skipPast(700);
  EXPECT_EQ(ring.lastCompleted(), 700u);
  EXPECT_EQ(m.skipped.value(), 4u);
  FrameRing::Slot* slot = completeFrame(701);
  ASSERT_NE(slot, nullptr);
  EXPECT_EQ(slot->frame, 701u);
}

TEST_F(FrameRingTest, StartOverForgetsEveryFrame) {
  for (uint64_t f = 1; f <= 5; ++f) {
    ASSERT_NE(completeFrame(f), nullptr);
    ASSERT_TRUE(ring.release(f, kT0, kT0));
  }
  ASSERT_NE(completeFrame(6), nullptr);
  ring.rendererLeft(1);
  ring.startOver();
  EXPECT_EQ(ring.lastPresented(), 0u);
  EXPECT_EQ(ring.releasedThrough(), 0u);
  EXPECT_EQ(ring.lastCompleted(), 0u);
  EXPECT_TRUE(ring.heldSlots().empty());
  // Numbering starts over, still without the renderer that left.
  ring.granted(1, kFar, kT0);
  add(1, 0);
  FrameRing::Slot* slot = ring.compositeNext(kT0);
  ASSERT_NE(slot, nullptr);
  EXPECT_EQ(slot->frame, 1u);
  EXPECT_EQ(slot->stats.missing_renderers, (std::vector<uint32_t>{1}));
  EXPECT_TRUE(ring.release(1, kT0, kT0));
  EXPECT_EQ(ring.lastPresented(), 1u);
}

TEST_F(FrameRingTest, FinishWithoutSinksSucceeds) {
  EXPECT_TRUE(ring.finish().ok());
}

// With a PNG sink and a stats log: only presented frames reach them, each tile composited from
// the nearest fragment.
class FrameRingOutputTest : public ::testing::Test {
 protected:
  static std::vector<std::unique_ptr<scanout::Sink>> pngSink(const fs::path& dir) {
    std::vector<std::unique_ptr<scanout::Sink>> sinks;
    sinks.push_back(std::make_unique<scanout::PngTileSink>(dir));
    return sinks;
  }
  static std::optional<FrameStatsLog> statsLog(const fs::path& path) {
    auto log = FrameStatsLog::open(path.string());
    EXPECT_TRUE(log.ok());
    if (!log) return std::nullopt;
    return std::optional<FrameStatsLog>(std::move(*log));
  }
  static std::vector<std::string> lines(const fs::path& path) {
    std::vector<std::string> out;
    std::ifstream in(path);
    for (std::string l; std::getline(in, l);) out.push_back(l);
    return out;
  }

  testing::TempDir dir;
  net::MetricsRegistry registry;
  CompositorMetrics m{registry};
  FrameRing ring{oneTile(), pngSink(dir.path()), statsLog(dir.path() / "stats.jsonl"), m};
};

TEST_F(FrameRingOutputTest, PresentedFramesReachTheSinksAndTheStatsLog) {
  // Frame 1: renderer 0 red at depth 100 in front of renderer 1 blue at depth 200.
  // Renderer 0 drew 50 triangles, 20 of them in the seam band, from a packet stated accepted.
  ring.granted(1, kFar, kT0);
  v1::Fragment first = fragment(1, 0, kRed, 100);
  first.set_triangles_drawn(50);
  first.set_band_triangles(20);
  first.set_gaze_arrival_time_us(kT0 + 500);
  ASSERT_TRUE(ring.add(std::move(first), 0));
  ASSERT_TRUE(ring.add(fragment(1, 1, kBlue, 200), 0));
  ASSERT_NE(ring.compositeNext(kT0), nullptr);
  // Frame 2: renderer 1 alone drew something; frame 3 composited, never released here.
  ring.granted(2, kFar, kT0);
  ASSERT_TRUE(ring.add(fragment(2, 0, 0, 0, /*vacant=*/true), 0));
  ASSERT_TRUE(ring.add(fragment(2, 1, kBlue, 200), 0));
  ASSERT_NE(ring.compositeNext(kT0), nullptr);
  ring.granted(3, kFar, kT0);
  ASSERT_TRUE(ring.add(fragment(3, 0, kRed, 100), 0));
  ASSERT_TRUE(ring.add(fragment(3, 1, kRed, 100), 0));
  ASSERT_NE(ring.compositeNext(kT0), nullptr);

  ASSERT_TRUE(ring.release(1, kT0 + 1000, kT0 + 1040));
  ASSERT_TRUE(ring.release(2, kT0 + 2000, kT0 + 2000));
  ASSERT_TRUE(ring.finish().ok());

  auto one = scanout::readPng(scanout::tileFramePath(dir.path(), 0, 0, 1));
  ASSERT_TRUE(one.ok()) << one.error().message();
  EXPECT_EQ(one->pixel(5, 5), kRed);
  auto two = scanout::readPng(scanout::tileFramePath(dir.path(), 0, 0, 2));
  ASSERT_TRUE(two.ok()) << two.error().message();
  EXPECT_EQ(two->pixel(5, 5), kBlue);
  EXPECT_FALSE(fs::exists(scanout::tileFramePath(dir.path(), 0, 0, 3)));

  // The lines read back as the launcher reads them (frame_stats.proto in the JSON mapping).
  const auto stats = lines(dir.path() / "stats.jsonl");
  ASSERT_EQ(stats.size(), 2u);
  v1::FrameStats s1, s2;
  ASSERT_TRUE(google::protobuf::util::JsonStringToMessage(stats[0], &s1).ok()) << stats[0];
  ASSERT_TRUE(google::protobuf::util::JsonStringToMessage(stats[1], &s2).ok()) << stats[1];
  EXPECT_EQ(s1.frame(), 1u);
  EXPECT_EQ(s1.skew_us(), 40);
  EXPECT_EQ(s1.compositor(), 3u);
  EXPECT_EQ(s1.release_time_us(), kT0 + 1000);
  ASSERT_EQ(s1.renderers_size(), 2);
  EXPECT_EQ(s1.renderers(0).triangles_drawn(), 50u);
  EXPECT_EQ(s1.renderers(0).band_triangles(), 20u);
  EXPECT_EQ(s1.renderers(0).partition_triangles(), 30u);
  // The compositor fills gaze-to-photon when it presents: from the packet's arrival on.
  ASSERT_TRUE(s1.has_gaze_to_photon_us()) << stats[0];
  EXPECT_EQ(s1.gaze_to_photon_us(), static_cast<int64_t>(s1.present_time_us() - (kT0 + 500)));
  EXPECT_EQ(s2.frame(), 2u);
  EXPECT_EQ(s2.skew_us(), 0);
  EXPECT_FALSE(s2.has_gaze_to_photon_us()) << stats[1];
  EXPECT_EQ(m.skew_seconds.count(), 2u);
}

// The overlay goes into the tiles after compositing, before the sinks, only while it is on.
TEST(FrameRingOverlayTest, IsDrawnIntoPresentedTilesWhileOn) {
  testing::TempDir dir;
  net::MetricsRegistry registry;
  CompositorMetrics m{registry};
  FrameRingConfig config = oneTile();
  config.plane = {0, 0, kTile, kTile};
  config.viewport_width_px = kTile;
  config.viewport_height_px = kTile;
  std::vector<std::unique_ptr<scanout::Sink>> sinks;
  sinks.push_back(std::make_unique<scanout::PngTileSink>(dir.path()));
  FrameRing ring{config, std::move(sinks), std::nullopt, m};
  EXPECT_FALSE(ring.overlay());
  for (uint64_t frame = 1; frame <= 2; ++frame) {
    ring.setOverlay(frame == 2);
    ring.granted(frame, kFar, kT0);
    v1::Fragment f = fragment(frame, 0, kRed, 100);
    f.set_gaze_x_px(8.5f);
    f.set_gaze_y_px(7.0f);
    ASSERT_TRUE(ring.add(std::move(f), 0));
    ASSERT_TRUE(ring.add(fragment(frame, 1, kBlue, 200), 0));
    ASSERT_NE(ring.compositeNext(kT0), nullptr);
    ASSERT_TRUE(ring.release(frame, kT0, kT0));
  }
  auto off = scanout::readPng(scanout::tileFramePath(dir.path(), 0, 0, 1));
  ASSERT_TRUE(off.ok()) << off.error().message();
  EXPECT_EQ(off->pixel(0, 0), kRed);
  EXPECT_EQ(off->pixel(8, 7), kRed);
  auto on = scanout::readPng(scanout::tileFramePath(dir.path(), 0, 0, 2));
  ASSERT_TRUE(on.ok()) << on.error().message();
  // Renderer 1 (level 1) shares renderer 0's viewport here: the finer level's colour is on top.
  EXPECT_EQ(on->pixel(0, 0), pixels::overlayLevelRgba(0));
  EXPECT_EQ(on->pixel(15, 15), pixels::overlayLevelRgba(0));
  EXPECT_EQ(on->pixel(8, 7), pixels::kOverlayGazeRgba);
  EXPECT_EQ(on->pixel(3, 12), kRed);  // the picture itself, away from lines and marker
}

}  // namespace
}  // namespace metawall::compositord

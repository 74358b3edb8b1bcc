// The fragments a renderer's frame becomes (daemons/renderd fragment_sender.h): one per
// compositor with the runs on its tiles and the frame's fields, and how each is sent or dropped:
// not up (not connected, or its handshake not done), backed up, or queued and counted.
#include "fragment_sender.h"

#include <gtest/gtest.h>

#include <memory>
#include <span>
#include <string>
#include <vector>

#include "metawall/net/event_loop.h"
#include "metawall/net/framed_stream.h"
#include "metawall/net/metrics.h"
#include "run_until.h"

namespace metawall::renderd {
namespace {

using testing::runUntil;

struct Counters {
  net::MetricsRegistry registry;
  net::Counter& sent = registry.counter("sent_total", "fragments sent");
  net::Counter& bytes = registry.counter("bytes_total", "bytes sent");
  net::CounterFamily& dropped = registry.counterFamily("dropped_total", "dropped", "reason");

  uint64_t droppedFor(const std::string& reason) {
    const auto& c = dropped.counters();
    const auto it = c.find(reason);
    return it == c.end() ? 0 : it->second.value();
  }
};

// Two compositors side by side, each scanning out one 4 x 4 tile of an 8 x 4 wall.
std::vector<CompositorLink> twoLinks() {
  std::vector<CompositorLink> links(2);
  links[0].id = 0;
  links[0].tiles = {wall::Rect{0, 0, 4, 4}};
  links[1].id = 1;
  links[1].tiles = {wall::Rect{4, 0, 4, 4}};
  return links;
}

FragmentHeader header() {
  FragmentHeader h;
  h.frame = 12;
  h.renderer_id = 3;
  h.level = 1;
  h.render_us = 4567;
  h.triangles_drawn = 900;
  h.band_triangles = 40;
  h.cluster_lod = true;
  h.tau_px = 0.75;
  h.quality_step = 2;
  h.gaze_x_px = 10.5;
  h.gaze_y_px = 2.25;
  h.gaze_arrival_time_us = 1'700'000'000'000'000;
  h.times.set_gaze_send_us(1'699'999'999'990'000);
  h.times.set_latch_us(1'700'000'000'050'000);
  h.times.set_render_start_us(1'700'000'000'100'000);
  h.times.set_render_end_us(1'700'000'000'104'000);
  h.times.set_readback_end_us(1'700'000'000'105'000);
  return h;
}

TEST(FragmentSenderTest, EachCompositorGetsTheRunsOnItsTilesAndTheFramesFields) {
  Counters c;
  FragmentSender sender(c.sent, c.bytes, c.dropped);
  // An 8 x 4 viewport over the whole wall at scale 1, drawn only in row 1, columns 1..2.
  pixels::ViewportImage image(8, 4);
  image.set(1, 1, 0xff0000ffu, 100);
  image.set(2, 1, 0xff00ff00u, 200);
  auto links = twoLinks();
  sender.encode(image, pixels::ViewportPlacement{0, 0, 1}, /*nothing_drawn=*/false, header(),
                links);

  const v1::Fragment& left = links[0].out.fragment();
  EXPECT_FALSE(left.empty());
  ASSERT_EQ(left.runs_size(), 1);
  EXPECT_EQ(left.runs(0).y(), 1u);
  EXPECT_EQ(left.runs(0).x(), 1u);
  EXPECT_EQ(left.runs(0).rgba().size(), 2u * 4u);
  const v1::Fragment& right = links[1].out.fragment();
  EXPECT_TRUE(right.empty());  // sent all the same: the compositor need not wait for it
  EXPECT_EQ(right.runs_size(), 0);

  for (const auto& link : links) {
    const v1::Fragment& f = link.out.fragment();
    EXPECT_EQ(f.frame(), 12u);
    EXPECT_EQ(f.renderer_id(), 3u);
    EXPECT_EQ(f.level(), 1u);
    EXPECT_EQ(f.scale(), 1u);
    EXPECT_EQ(f.render_us(), 4567u);
    EXPECT_EQ(f.triangles_drawn(), 900u);
    EXPECT_EQ(f.band_triangles(), 40u);
    EXPECT_TRUE(f.cluster_lod());
    EXPECT_FLOAT_EQ(f.tau_px(), 0.75f);
    EXPECT_EQ(f.quality_step(), 2u);
    EXPECT_FLOAT_EQ(f.gaze_x_px(), 10.5f);
    EXPECT_FLOAT_EQ(f.gaze_y_px(), 2.25f);
    EXPECT_EQ(f.gaze_arrival_time_us(), 1'700'000'000'000'000u);
    EXPECT_EQ(f.cpu_us(), 0u);  // send()'s to set
    EXPECT_EQ(f.times().gaze_send_us(), 1'699'999'999'990'000u);
    EXPECT_EQ(f.times().latch_us(), 1'700'000'000'050'000u);
    EXPECT_EQ(f.times().render_start_us(), 1'700'000'000'100'000u);
    EXPECT_EQ(f.times().render_end_us(), 1'700'000'000'104'000u);
    EXPECT_EQ(f.times().readback_end_us(), 1'700'000'000'105'000u);
    EXPECT_EQ(f.times().sent_us(), 0u);  // send()'s to set
  }
  // Encoding touches no stream.
  EXPECT_EQ(c.sent.value(), 0u);
  EXPECT_TRUE(c.dropped.counters().empty());
}

TEST(FragmentSenderTest, RenderTimeIsClampedToTheFieldAndNothingDrawnGivesEmptyFragments) {
  Counters c;
  FragmentSender sender(c.sent, c.bytes, c.dropped);
  pixels::ViewportImage image(8, 4);
  image.set(5, 2, 0xffffffffu, 10);  // a drawn pixel the caller says is not there: not scanned
  auto links = twoLinks();
  FragmentHeader h = header();
  h.render_us = -5;
  sender.encode(image, pixels::ViewportPlacement{0, 0, 1}, /*nothing_drawn=*/true, h, links);
  for (const auto& link : links) {
    EXPECT_TRUE(link.out.fragment().empty());
    EXPECT_EQ(link.out.fragment().runs_size(), 0);
    EXPECT_EQ(link.out.fragment().render_us(), 0u);
  }
  h.render_us = int64_t{1} << 40;
  sender.encode(image, pixels::ViewportPlacement{0, 0, 1}, false, h, links);
  EXPECT_EQ(links[0].out.fragment().render_us(), UINT32_MAX);
  EXPECT_EQ(links[1].out.fragment().runs_size(), 1);  // now it is scanned
}

TEST(FragmentSenderTest, FragmentsForCompositorsNotConnectedAreDroppedAndCounted) {
  net::EventLoop loop;
  Counters c;
  FragmentSender sender(c.sent, c.bytes, c.dropped);
  auto links = twoLinks();
  // links[0] has no stream at all; links[1] one that is still connecting to a port nobody holds.
  uint16_t port = 0;
  {
    auto probe = net::FramedListener::listen(loop, "tcp:127.0.0.1:0", [](auto) {});
    ASSERT_TRUE(probe);
    port = (*probe)->localPort();
  }
  auto r = net::Reconnector::create(loop, "tcp:127.0.0.1:" + std::to_string(port), {});
  ASSERT_TRUE(r);
  links[1].stream = std::move(*r);
  pixels::ViewportImage image(8, 4);
  sender.encode(image, pixels::ViewportPlacement{0, 0, 1}, true, header(), links);
  sender.send(777, 1'700'000'000'123'456u, links);
  EXPECT_EQ(c.droppedFor("not_connected"), 2u);
  EXPECT_EQ(c.sent.value(), 0u);
  EXPECT_EQ(c.bytes.value(), 0u);
  EXPECT_EQ(links[0].out.fragment().cpu_us(), 777u);
  EXPECT_EQ(links[1].out.fragment().cpu_us(), 777u);
  // The send time goes with it, beside the path the header carried.
  EXPECT_EQ(links[1].out.fragment().times().sent_us(), 1'700'000'000'123'456u);
  EXPECT_EQ(links[1].out.fragment().times().render_start_us(), 1'700'000'000'100'000u);
}

TEST(FragmentSenderTest, QueuesOnAConnectedStreamAndDropsWhileItIsBackedUp) {
  net::EventLoop loop;
  std::vector<std::unique_ptr<net::FramedConnection>> accepted;
  std::vector<v1::StreamMessage> received;
  auto listener = net::FramedListener::listen(
      loop, "tcp:127.0.0.1:0", [&](std::unique_ptr<net::FramedConnection> conn) {
        net::FramedCallbacks cb;
        cb.on_message = [&](std::span<const std::byte> d) {
          ASSERT_TRUE(received.emplace_back().ParseFromArray(d.data(), static_cast<int>(d.size())));
        };
        conn->setCallbacks(std::move(cb));
        accepted.push_back(std::move(conn));
      });
  ASSERT_TRUE(listener);
  // A high-water mark of one byte: one queued fragment the loop has not written yet backs it up.
  net::ReconnectOptions options;
  options.framed.high_water_bytes = 1;
  std::vector<CompositorLink> links(1);
  links[0].tiles = {wall::Rect{0, 0, 8, 4}};
  auto r = net::Reconnector::create(loop, (*listener)->localAddress(), {}, options);
  ASSERT_TRUE(r);
  links[0].stream = std::move(*r);
  ASSERT_TRUE(runUntil(loop, [&] { return links[0].stream->isConnected(); }));

  Counters c;
  FragmentSender sender(c.sent, c.bytes, c.dropped);
  pixels::ViewportImage image(8, 4);
  image.set(0, 0, 0xff0000ffu, 5);
  sender.encode(image, pixels::ViewportPlacement{0, 0, 1}, false, header(), links);
  // Connected, but its handshake not done: the compositor has not proved the wall's key, so it
  // gets nothing, as if the stream were down.
  sender.send(30, 1, links);
  EXPECT_EQ(c.droppedFor("not_connected"), 1u);
  EXPECT_EQ(c.sent.value(), 0u);
  links[0].up = true;
  sender.send(31, 2, links);
  const uint64_t expected_bytes = links[0].out.ByteSizeLong() + net::kFrameHeaderBytes;
  EXPECT_EQ(c.sent.value(), 1u);
  EXPECT_EQ(c.bytes.value(), expected_bytes);
  sender.send(32, 3, links);  // the first is still queued: this one would only be late too
  EXPECT_EQ(c.droppedFor("backpressure"), 1u);
  EXPECT_EQ(c.sent.value(), 1u);

  ASSERT_TRUE(runUntil(loop, [&] { return !received.empty(); }));
  ASSERT_TRUE(received[0].has_fragment());
  EXPECT_EQ(received[0].fragment().frame(), 12u);
  EXPECT_EQ(received[0].fragment().cpu_us(), 31u);
  EXPECT_EQ(received[0].fragment().runs_size(), 1);
  // Written out, the stream takes the next frame again.
  ASSERT_TRUE(runUntil(loop, [&] {
    auto* conn = links[0].stream->connection();
    return conn != nullptr && conn->pendingBytes() == 0;
  }));
  sender.send(33, 4, links);
  EXPECT_EQ(c.sent.value(), 2u);
  ASSERT_TRUE(runUntil(loop, [&] { return received.size() == 2; }));
  EXPECT_EQ(received[1].fragment().cpu_us(), 33u);
  EXPECT_EQ(received.size(), 2u);  // the dropped one never went out
}

}  // namespace
}  // namespace metawall::renderd

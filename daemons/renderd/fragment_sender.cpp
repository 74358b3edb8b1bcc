#include "fragment_sender.h"

#include <algorithm>
#include <cstddef>

namespace metawall::renderd {

FragmentSender::FragmentSender(net::Counter& fragments_sent, net::Counter& bytes_sent,
                               net::CounterFamily& fragments_dropped)
    : fragments_sent_(fragments_sent),
      bytes_sent_(bytes_sent),
      fragments_dropped_(fragments_dropped) {}

void FragmentSender::encode(const pixels::ViewportImage& image,
                            const pixels::ViewportPlacement& placement, bool nothing_drawn,
                            const FragmentHeader& header, std::span<CompositorLink> links) {
  for (CompositorLink& link : links) {
    auto* f = link.out.mutable_fragment();
    encoder_.encode(image, placement, link.tiles, *f, nothing_drawn);
    f->set_frame(header.frame);
    f->set_renderer_id(header.renderer_id);
    f->set_level(header.level);
    f->set_render_us(static_cast<uint32_t>(std::clamp<int64_t>(header.render_us, 0, UINT32_MAX)));
    f->set_triangles_drawn(header.triangles_drawn);
    f->set_band_triangles(header.band_triangles);
    f->set_cluster_lod(header.cluster_lod);
    f->set_tau_px(static_cast<float>(header.tau_px));
    f->set_quality_step(header.quality_step);
    f->set_gaze_x_px(static_cast<float>(header.gaze_x_px));
    f->set_gaze_y_px(static_cast<float>(header.gaze_y_px));
    f->set_gaze_arrival_time_us(header.gaze_arrival_time_us);
    f->set_state_frame(header.state_frame);
    *f->mutable_times() = header.times;
    f->set_viewer(header.viewer);
    f->mutable_viewers()->Assign(header.viewers.begin(), header.viewers.end());
    f->clear_clips();
    for (const wall::Rect& r : header.clips) {
      v1::WallRect* c = f->add_clips();
      c->set_x(r.x);
      c->set_y(r.y);
      c->set_width(r.width);
      c->set_height(r.height);
    }
  }
}

void FragmentSender::send(uint32_t cpu_us, uint64_t sent_us, std::span<CompositorLink> links) {
  for (CompositorLink& link : links) {
    link.out.mutable_fragment()->set_cpu_us(cpu_us);
    link.out.mutable_fragment()->mutable_times()->set_sent_us(sent_us);
    net::FramedConnection* conn = link.stream && link.up ? link.stream->connection() : nullptr;
    if (conn == nullptr) {
      fragments_dropped_.with("not_connected").inc();
      continue;
    }
    if (conn->aboveHighWater()) {
      // Queueing behind older frames would only make this one late too.
      fragments_dropped_.with("backpressure").inc();
      continue;
    }
    const size_t bytes = link.out.ByteSizeLong() + net::kFrameHeaderBytes;
    if (conn->send(link.out)) {
      fragments_sent_.inc();
      bytes_sent_.inc(bytes);
    } else {
      fragments_dropped_.with("send_failed").inc();
    }
  }
}

}  // namespace metawall::renderd

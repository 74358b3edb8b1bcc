// A renderer's side of the crossbar (docs/ARCHITECTURE.md data flow step 6): its viewport cut
// along tile lines into one Fragment per compositor, holding only the runs of drawn pixels on
// that compositor's tiles (an empty one when none land there, so the compositor need not wait
// for the deadline), and each fragment queued on its compositor's stream.
//
// A fragment goes only on a stream that is up: connected, and its handshake done (the compositor
// proved itself and our Proof is sent; compositor_session.h). On any other it is dropped as for
// a stream that is down, so a compositor that cannot prove the wall's key never sees a pixel.
//
// Backpressure: a fragment is dropped, never queued, when its compositor's stream is not up or
// already holds more than its high-water mark: queueing behind older frames would only make this
// one late too. Each drop is counted by reason ("not_connected" for a stream that is not up,
// "backpressure", "send_failed").
//
// Threads: the loop's (the streams are the loop's); one sender per renderer.
#pragma once

#include <cstdint>
#include <memory>
#include <span>
#include <string>
#include <vector>

#include "metawall/net/framed_stream.h"
#include "metawall/net/metrics.h"
#include "metawall/pixels/fragment_codec.h"
#include "metawall/pixels/image.h"
#include "metawall/v1/stream.pb.h"
#include "metawall/wall/geometry.h"

namespace metawall::renderd {

// One compositor as a renderer sees it.
struct CompositorLink {
  uint32_t id = 0;                           // compositor id; 0 is the master
  std::string address;                       // its listen address, for logs
  std::vector<wall::Rect> tiles;             // the tiles it scans out, wall pixels
  std::unique_ptr<net::Reconnector> stream;  // may be null: nothing is sent then
  // The stream's handshake is done (CompositorSession::up()): fragments may go on it. Cleared
  // whenever the stream (re)connects or closes.
  bool up = false;
  v1::StreamMessage out;  // this frame's fragment for the link, reused from frame to frame
};

// What every fragment of a frame carries besides its pixels (stream.proto Fragment).
struct FragmentHeader {
  uint64_t frame = 0;
  uint32_t renderer_id = 0;
  uint32_t level = 0;
  int64_t render_us = 0;  // clamped to the field's 32 bits
  uint64_t triangles_drawn = 0;
  uint64_t band_triangles = 0;
  bool cluster_lod = false;
  double tau_px = 0;
  uint32_t quality_step = 0;
  double gaze_x_px = 0;
  double gaze_y_px = 0;
  uint64_t gaze_arrival_time_us = 0;
  // HandheldPacket.frame of the gaze device's state in the snapshot drawn (0: not
  // frame-locked, or no device), so the run can tell a frame drawn with its script's state.
  uint64_t state_frame = 0;
  // The frame's path so far (stream.proto FrameTimes); send() sets sent_us.
  v1::FrameTimes times;
  // Several viewers: whose pyramid this renderer drew, and every viewer of the frame (empty with
  // one viewer).
  uint32_t viewer = 0;
  std::vector<v1::FrameViewer> viewers;
  // Where its pixels must not land (Fragment.clips): the interiors of the viewports that win.
  std::vector<wall::Rect> clips;
};

class FragmentSender {
 public:
  // The counters each send() adds to (metawall_renderer_fragments_sent_total, _bytes_sent_total
  // and _fragments_dropped_total); they must outlive the sender.
  FragmentSender(net::Counter& fragments_sent, net::Counter& bytes_sent,
                 net::CounterFamily& fragments_dropped);

  // Fills every link's `out` with its Fragment of `image` drawn at `placement`: the runs on the
  // link's tiles and `header`'s fields (cpu_us is left to send()). `nothing_drawn` says every
  // pixel is vacant, so the rows need not be scanned. Touches no stream. Preconditions as for
  // pixels::FragmentEncoder::encode.
  void encode(const pixels::ViewportImage& image, const pixels::ViewportPlacement& placement,
              bool nothing_drawn, const FragmentHeader& header, std::span<CompositorLink> links);

  // Sets each link's fragment's cpu_us and times.sent_us (wall clock, µs) and queues it on the
  // link's stream if the link is up, or drops it (see above). Never blocks.
  void send(uint32_t cpu_us, uint64_t sent_us, std::span<CompositorLink> links);

 private:
  pixels::FragmentEncoder encoder_;
  net::Counter& fragments_sent_;
  net::Counter& bytes_sent_;
  net::CounterFamily& fragments_dropped_;
};

}  // namespace metawall::renderd

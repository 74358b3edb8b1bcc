// CompositorDaemon: the loop of metawall-compositord (docs/ARCHITECTURE.md data flow steps 2, 7,
// 8), a thin shell that wires the daemon's parts to the loop, its timers and sinks:
//   compositor_config.h  the options resolved against the wall file (tiles, renderers, sinks);
//   peer_table.h         the accepted streams: the handshake, whom it accepts, replacement;
//   master_pacing.h      the master's rules: start wait, grants, releases, numbering, governor;
//   follower_pacing.h    how the other compositors take the master's grants (restarts, gaps);
//   follower_link.h      their stream to the master;
//   frame_ring.h         every compositor's frames from grant to composite to present.
// The pacing parts are pure (no sockets or clocks) and lean on libs/pacing's FrameAssembler,
// GrantWindow and SwapBarrier; the compositing itself is libs/pixels'.
//
// Roles. Every compositor listens for framed streams (proto/metawall/v1/stream.proto): renderers
// open one to every compositor and send Fragments. Every stream, both ways, opens with the
// handshake on the wall's stream key (libs/auth handshake.h, docs/SECURITY.md); a peer takes part
// only once it proved itself. Compositor 0 is the master: it also accepts
// the other compositors' streams, grants frames (at most frames_in_flight in flight) to every
// renderer and every compositor, and releases the swap barrier. The others keep one stream to
// the master up (Reconnector) and get Grants and SwapReleases on it.
//
// Rejoining. A renderer or compositor whose stream closes is dropped at once: frames stop waiting
// for it (a frame without a renderer's part is still marked degraded, that renderer named in the
// stats), and the barrier goes on without a compositor. When it comes back (proved again) the
// master sends it the grants still in flight, so it can take part in them, and it is expected
// again from then on. A compositor that finds a gap in the frames it was granted (it was away)
// skips the frames it never got; one that sees the master grant a frame it already presented
// (a restarted master that heard of no newer frame) starts over. A compositor whose stream stays
// open but that does not report a frame by the barrier's deadline is dropped from the barrier
// until it reports in step again (master_pacing.h "Barrier deadline"); the master's stats name
// it (FrameStats.missing_compositors).
//
// Frame numbers. Every peer's Hello carries the newest frame it saw (Hello.last_frame). A master
// that restarted grants its first frame after the largest of them, and when a peer that saw a
// larger one joins later, grants past it once the frames in flight finish (pacing::GrantWindow::
// skipPast), so frame numbers keep increasing across a master restart.
//
// Threads: everything runs on the loop's thread except the compositing itself, which
// pixels::Compositor spreads over its worker threads while the loop thread waits.
#pragma once

#include <cstdint>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "metawall/core/result.h"
#include "metawall/net/event_loop.h"
#include "metawall/wall/frame_view.h"

namespace metawall::compositord {

struct CompositorDaemonOptions {
  std::string wall_path;  // the wall file (required)
  uint32_t id = 0;        // compositor id; 0 is the master
  // "HOST:PORT" to listen on; empty: the wall file's compositors[id].listen. Port 0 lets the
  // kernel pick (see port_file).
  std::string listen;
  // Where the master listens; empty: the wall file's compositors[0].listen. Non-master only.
  std::string master;
  std::vector<std::string> outs;  // sink specs (scanout::makeSink), in order
  // The overlay (libs/pixels overlay.h: the gaze and each level's viewport) drawn into the tiles
  // of every presented frame from the start; the key 'o' in a window output toggles it.
  bool overlay = false;
  // A PNG the overlay shows at the wall's top-left corner (a live run's pairing QR code), read
  // again when the file changes; empty: none.
  std::string overlay_image;
  // Frames to run: the master grants 1..frames and stops once the last is presented; another
  // compositor stops after presenting frame `frames`. 0 = until SIGINT/SIGTERM.
  uint64_t frames = 0;
  // "/metrics" on "HOST:PORT"; empty: the wall file's metrics_port on the listen host, or none.
  std::string metrics;
  int threads = 1;           // compositing threads, >= 1
  uint32_t deadline_ms = 0;  // master: overrides frame_deadline_ms when > 0
  // Master: the governor's frame-time budget in ms, overriding the wall file's target_frame_ms
  // (0: no governor).
  std::optional<double> target_ms;
  // Master: at most this many grants a second (a live window needs no more frames than its
  // display shows); 0: as fast as the frames in flight allow.
  double max_fps = 0;
  // Renderer ids every frame waits for; nullopt: every renderer of the wall file.
  std::optional<std::vector<uint32_t>> renderers;
  // Per-frame stats, one JSON object per presented frame per line (see frame_stats_log.h).
  std::string stats_path;
  // Written once listening: "listen PORT\nmetrics PORT\n" (0 without metrics), atomically.
  std::string port_file;
  // Master: the first grant waits until every expected renderer and every compositor is
  // connected, but no longer than this.
  uint32_t start_wait_ms = 10000;
  int fps = 30;  // frame rate of movie sinks
  // kFoveated: every renderer draws one tile's pixels (tile_width_px x tile_height_px) at any
  // level's scale, the pyramid of docs/ARCHITECTURE.md. kFullres, the baseline of `metawall-launch
  // --mode fullres`: every renderer draws its share of the full LOD over the whole wall at full
  // resolution, so a fragment's viewport is the whole pixel plane (widthPx() x heightPx(), bezels
  // included) at scale 1; fragments of any other size or scale are refused as bad input.
  wall::ViewMode mode = wall::ViewMode::kFoveated;
  // The wall's stream key file (auth::loadStreamKey); empty: the systemd credential
  // "stream-key". Without either, create() fails: every stream is authenticated
  // (docs/SECURITY.md).
  std::string stream_key;
  // Streams that have not proved the key yet, held at once: a stream beyond them is closed at
  // its accept and counted (connections_refused_total{reason="unproven_cap"}). Each is closed
  // 5 s after its accept anyway (peer_table.h); this keeps a flood of strangers from taking the
  // descriptors the wall's own peers need.
  uint32_t max_unproven_streams = 64;
  // Streams held at once in all, at the listener (connections_refused_total{reason=
  // "connection_cap"}); 0: sized from the wall (CompositorConfig::max_streams).
  uint32_t max_streams = 0;
};

class CompositorDaemon {
 public:
  // Loads and checks the wall file and the options, loads the stream key
  // (auth::loadRequiredStreamKey), binds the listener and the metrics server,
  // opens the sinks and (non-master) starts connecting to the master; then notifies systemd
  // READY=1. Errors name what failed ("listen 127.0.0.1:7810: Address already in use").
  // `loop` must outlive the daemon.
  static core::Result<std::unique_ptr<CompositorDaemon>> create(net::EventLoop& loop,
                                                                CompositorDaemonOptions options);
  ~CompositorDaemon();
  CompositorDaemon(const CompositorDaemon&) = delete;
  CompositorDaemon& operator=(const CompositorDaemon&) = delete;

  // Runs the loop until SIGINT/SIGTERM, the last frame (--frames) or a closed window; then
  // finishes the sinks (movies get their trailer) and the stats file. An error from finishing a
  // sink is returned; the run itself never fails on network input.
  core::Status run();

 private:
  struct Impl;
  explicit CompositorDaemon(std::unique_ptr<Impl> impl);
  std::unique_ptr<Impl> impl_;
};

}  // namespace metawall::compositord

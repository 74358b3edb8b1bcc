// RenderDaemon: the loop of metawall-renderd (docs/ARCHITECTURE.md data flow steps 3-6), a thin
// shell around the libraries: libs/wall's frame view (what every renderer computes alike from the
// snapshot), libs/render's PartitionRenderer (culling, stencil, seams, readback) and libs/pixels'
// FragmentEncoder (the crossbar's cut along tile lines).
//
// Per granted frame N (Grant from the master compositor, compositor 0): ask stated for snapshot N
// (QueryRequest on a framed stream; the first request for N latches it, so every renderer draws
// the same gaze and view), compute the frame view, render this renderer's level of it, and send
// each compositor one Fragment of frame N holding the rows and spans that land on its tiles (an
// empty one when none do, so the compositor need not wait for the deadline). A frame is rendered
// only when granted, at most once, in grant order. When stated cannot answer (down, slow, or it
// refused the frame) the frame is drawn with the last snapshot that arrived (the default view
// before any) and counted; a frame whose deadline passed while a newer one waits is skipped.
//
// Streams: one Reconnector per compositor and one to stated's query endpoint; each reconnects
// with backoff, so the daemon survives restarts of either, and a restarted renderer rejoins at
// the next grant. Every compositor stream opens with the handshake on the wall's stream key
// (stream.proto; compositor_session.h): the renderer says Hello, checks that the compositor's
// Challenge comes from the compositor it dialled and proves the key, and answers Proof. Only
// then does the stream carry fragments and (from the master) grants. A compositor that fails its
// proof, or refuses us, is counted (metawall_auth_failures_total{reason}), logged at a limited
// rate and dialled again after the backoff; nothing it sent is used. stated's query stream opens
// with the same handshake (snapshot_fetcher.h), as renderer <id> proving the same key.
//
// Threads: one. The GL context is current on the loop thread and rendering runs there; the loop
// goes back to its sockets between frames.
#pragma once

#include <cstdint>
#include <memory>
#include <optional>
#include <string>

#include "metawall/core/result.h"
#include "metawall/net/event_loop.h"
#include "metawall/render/partition_renderer.h"
#include "metawall/wall/frame_view.h"

namespace metawall::renderd {

struct RenderDaemonOptions {
  std::string wall_path;    // the wall file (required)
  uint32_t id = 0;          // renderer id in the wall file
  std::string dataset_dir;  // the data set (metawall-prep --out), with manifest.textproto
  wall::ViewMode mode = wall::ViewMode::kFoveated;
  // stated's query address ("tcp:HOST:PORT" or "unix:PATH"); empty: the wall file's stated.query.
  std::string stated;
  // The wall's stream key file (auth::loadRequiredStreamKey); empty: the systemd credential
  // "stream-key". Required: without a key, create() fails.
  std::string stream_key;
  // "/metrics" on "HOST:PORT"; empty: the wall file's renderers[id].metrics_port on its host, or
  // none. Port 0 lets the kernel pick (see port_file).
  std::string metrics;
  render::ColourMode colour = render::ColourMode::kShaded;
  std::string egl_device = "auto";  // render::ContextOptions::device
  bool cull = true;
  // The LOD to draw; unset: the wall file's `lod`.
  std::optional<render::LodMode> lod;
  // How long a frame waits for its snapshot before it is drawn with the last known state.
  uint32_t snapshot_timeout_ms = 200;
  // Written once serving: "metrics PORT\n" (0 without metrics), atomically.
  std::string port_file;
};

class RenderDaemon {
 public:
  // Loads and checks the wall file, the stream key, the data set's manifest and this renderer's
  // partition (libs/dataset), makes the GL context, uploads the partition, binds /metrics and
  // starts connecting to the compositors and stated; then notifies systemd READY=1. Every failure
  // before that is an Error naming what failed, e.g. "renderer 9 is not in the wall file (ids
  // 0..5)". `loop` must outlive the daemon; the GL context is made current on the calling thread,
  // which must be the loop's.
  static core::Result<std::unique_ptr<RenderDaemon>> create(net::EventLoop& loop,
                                                            RenderDaemonOptions options);
  ~RenderDaemon();
  RenderDaemon(const RenderDaemon&) = delete;
  RenderDaemon& operator=(const RenderDaemon&) = delete;

  // Runs the loop until SIGINT/SIGTERM. Network input never makes it fail.
  void run();

 private:
  struct Impl;
  explicit RenderDaemon(std::unique_ptr<Impl> impl);
  std::unique_ptr<Impl> impl_;
};

}  // namespace metawall::renderd

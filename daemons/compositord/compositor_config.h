// CompositorConfig: what one compositor is, resolved once at start from its options
// (CompositorDaemonOptions) and the wall file: the wall, this compositor's tiles, the renderers
// every frame waits for, the pacing parameters, the addresses, the fragment limits of the mode,
// and its sinks. Nothing here touches the network.
#pragma once

#include <cstdint>
#include <functional>
#include <memory>
#include <string>
#include <vector>

#include "compositor_daemon.h"
#include "metawall/core/result.h"
#include "metawall/pixels/fragment_codec.h"
#include "metawall/scanout/sink.h"
#include "metawall/scanout/wall_canvas.h"
#include "metawall/scanout/window_sink.h"
#include "metawall/v1/wall.pb.h"
#include "metawall/wall/geometry.h"
#include "metawall/wall/lod_governor.h"

namespace metawall::compositord {

struct CompositorConfig {
  v1::WallFile wall;
  wall::WallGeometry geometry;
  uint64_t fingerprint = 0;  // wall::wallFingerprint of the wall, which every Hello must carry
  uint32_t id = 0;
  bool is_master = false;  // id 0
  // This compositor's tiles, in the wall file's order: on the grid, and on the wall plane.
  std::vector<scanout::TileCoord> tile_coords;
  std::vector<wall::Rect> tile_rects;
  // The renderers every frame waits for (--renderers, else every renderer of the wall): sorted,
  // unique.
  std::vector<uint32_t> renderers;
  // The wall's other compositors (every id but 0), whom the master's start waits for.
  std::vector<uint32_t> followers;
  uint32_t compositors = 0;       // the wall's number of compositors
  uint32_t frames_in_flight = 2;  // D, at least 1
  uint32_t deadline_ms = 500;     // --deadline-ms, else the wall's frame_deadline_ms
  // The master paces the renderers' starts (Grant.start_at_us): the wall latches at draw.
  bool pace_starts = true;
  uint32_t background_rgba = 0;
  pixels::FragmentLimits limits;  // what a fragment may carry in this mode
  std::string listen_address;     // --listen, else the wall's compositors[id].listen
  std::string master_address;     // --master, else the wall's compositors[0].listen
  // The --out specs, a bare "kms" completed with this compositor's kms_connector and kms_mode.
  std::vector<std::string> outs;
  // The master's governor (--target-ms, else the wall's target_frame_ms); unused by the others.
  wall::GovernorConfig governor;

  // Bounds on the streams (docs/SECURITY.md), from the options and the wall:
  // streams not yet proven (--max-unproven-streams);
  size_t max_unproven_streams = 64;
  // streams in all (--max-streams, else twice the wall's renderers and compositors, for
  // restarted peers whose old streams have not timed out yet, plus the unproven ones and a few
  // tools);
  size_t max_streams = 0;
  // the unsent bytes a peer stream may hold before it is closed as a slow reader
  // (net::FramedOptions::max_pending_bytes, peerOutputBudget).
  size_t peer_output_budget_bytes = 0;
};

// What a compositor may leave unsent on one peer stream. It sends only handshake answers,
// Grants and SwapReleases (a follower: SwapReadys), each far below 1 KiB, about one of each per
// frame, and at most `frames_in_flight` frames are in flight; so a healthy peer never has more
// than a few KiB waiting. The budget is that bound 256 times over (at least 256 KiB), on top of
// the kernel's socket buffers: only a peer that stopped reading for minutes reaches it.
size_t peerOutputBudget(uint32_t frames_in_flight);

// Loads and validates the wall file and resolves `options` against it. Errors name what is wrong:
// the wall file's own errors (file, line, column, field), "--threads 0 must be >= 1",
// "wall.textproto: no compositor 5 (the wall has 3)", "--renderers: renderer 9 is not in the wall
// file (0..3)", or a fullres wall too large for one fragment's viewport.
core::Result<CompositorConfig> resolveConfig(const CompositorDaemonOptions& options);

struct Sinks {
  std::vector<std::unique_ptr<scanout::Sink>> sinks;  // in the order of config.outs
  std::vector<scanout::WindowSink*> windows;          // those of `sinks` that are windows
};

// Opens a sink per config.outs (scanout::makeSink), movies at `fps` frames per second; a window's
// close calls `on_window_close`, a key typed in a window `on_window_key` (may be empty). A stitched
// output (wall:, movie:, window:wall) on a compositor that owns only some tiles shows only those (a
// warning says so). The first sink that fails to open is the error, naming its spec.
core::Result<Sinks> openSinks(const CompositorConfig& config, int fps,
                              std::function<void()> on_window_close,
                              std::function<void(char)> on_window_key = {});

}  // namespace metawall::compositord

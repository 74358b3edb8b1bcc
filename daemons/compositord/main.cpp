// metawall-compositord: one compositor of the wall (docs/ARCHITECTURE.md data flow steps 2, 7, 8).
// It composites the renderers' fragments into the tiles the wall file gives it, meets the other
// compositors at the swap barrier and scans the tiles out to its sinks; compositor 0, the master,
// also grants the frames and releases the barrier. The loop is CompositorDaemon.
//
//   metawall-compositord --wall FILE --id C [--listen HOST:PORT] [--master HOST:PORT]
//                        [--out SPEC]... [--overlay] [--frames N] [--metrics HOST:PORT] [--threads
//                        N]
//                        [--deadline-ms N] [--renderers LIST] [--stats FILE] [--port-file FILE]
//                        [--start-wait-ms N] [--fps N] [--mode foveated|fullres]
//                        [--stream-key FILE]
#include <cstdio>
#include <string>
#include <vector>

#include <fmt/format.h>
#include <CLI/CLI.hpp>

#include "compositor_daemon.h"
#include "metawall/core/exit_codes.h"
#include "metawall/core/log.h"
#include "metawall/daemon/command_line.h"
#include "metawall/net/event_loop.h"
#include "metawall/scanout/make_sink.h"
#include "metawall/wall/frame_view.h"

using metawall::core::kExitFailure;

int main(int argc, char** argv) {
  metawall::core::initLogging("metawall-compositord");
  CLI::App app{
      "metawall-compositord: composite renderers' fragments into this compositor's wall tiles,\n"
      "meet the other compositors at the swap barrier and scan the tiles out.\n"
      "Compositor 0 is the master: it grants frames and releases the barrier."};
  app.set_version_flag("--version", std::string("metawall-compositord ") + METAWALL_VERSION);

  metawall::compositord::CompositorDaemonOptions o;
  std::vector<uint32_t> renderers;
  app.add_option("--wall", o.wall_path, "wall file (protobuf text format)")
      ->required()
      ->check(CLI::ExistingFile);
  app.add_option("--id", o.id, "compositor id (0 = master)")->required();
  app.add_option("--listen", o.listen,
                 "HOST:PORT for renderer (and, master, compositor) streams; overrides the wall "
                 "file; port 0 lets the kernel pick");
  app.add_option("--master", o.master, "where the master listens (default: the wall file)");
  app.add_option("--out", o.outs, "output, repeatable: " + metawall::scanout::sinkSpecHelp());
  app.add_option("--overlay-image", o.overlay_image,
                 "with the overlay, also this PNG at the wall's top-left corner (e.g. the web "
                 "handheld's pairing QR code), read again when the file changes");
  app.add_flag("--overlay", o.overlay,
               "draw the overlay into every output: a marker at the gaze and the outline of each "
               "level's viewport, a colour per level (green: the fovea); the key 'o' in a window "
               "output toggles it");
  app.add_option("--frames", o.frames,
                 "stop after presenting frame N (the master grants 1..N); 0 = until signalled")
      ->capture_default_str();
  app.add_option("--metrics", o.metrics,
                 "serve /metrics on HOST:PORT (default: the wall file's metrics_port)");
  app.add_option("--threads", o.threads, "compositing threads")->capture_default_str();
  app.add_option("--deadline-ms", o.deadline_ms,
                 "master: compositing deadline after a grant (default: the wall file's)");
  app.add_option("--target-ms", o.target_ms,
                 "master: the governor's frame-time budget in ms, coarsening the LOD cut while "
                 "frames take longer (default: the wall file's target_frame_ms; 0: off)")
      ->check(CLI::Range(0.0, 60000.0));
  app.add_option("--max-fps", o.max_fps,
                 "master: at most this many frames a second, e.g. a live window's refresh rate "
                 "(default 0: as fast as the frames in flight allow)")
      ->check(CLI::Range(0.0, 1000.0));
  auto* renderers_opt =
      app.add_option("--renderers", renderers,
                     "renderer ids every frame waits for, e.g. 0,1,2 (default: all of the wall)")
          ->delimiter(',');
  app.add_option("--stats", o.stats_path,
                 "per-frame stats, one JSON object per line, appended as frames are presented");
  app.add_option("--port-file", o.port_file,
                 "write 'listen=PORT' and 'metrics=PORT' lines here once listening");
  app.add_option("--start-wait-ms", o.start_wait_ms,
                 "master: wait at most this long for every renderer and compositor before the "
                 "first grant")
      ->capture_default_str();
  app.add_option("--fps", o.fps, "frame rate of movie outputs")->capture_default_str();
  std::string mode(metawall::wall::viewModeName(metawall::wall::ViewMode::kFoveated));
  app.add_option("--mode", mode,
                 "foveated: every renderer's viewport is one tile's pixels at its level's scale; "
                 "fullres (the baseline): every renderer's viewport is the whole wall at scale 1")
      ->check(CLI::IsMember(metawall::wall::viewModeNames()))
      ->capture_default_str();
  app.add_option("--stream-key", o.stream_key,
                 "the wall's stream key (one line of 64 hex digits, mode 0600) that every stream "
                 "proves (default: the systemd credential stream-key)");
  app.add_option("--max-unproven-streams", o.max_unproven_streams,
                 "streams that have not proved the stream key yet, held at once; more are closed "
                 "at their accept")
      ->check(CLI::PositiveNumber)
      ->capture_default_str();
  app.add_option("--max-streams", o.max_streams,
                 "streams held at once in all (default: twice the wall's renderers and "
                 "compositors, plus the unproven ones and 16)");
  if (auto code = metawall::daemon::parseCommandLine(app, argc, argv)) return *code;
  if (renderers_opt->count() > 0) o.renderers = renderers;
  // --mode's check admits only the names parseViewMode knows.
  o.mode = metawall::wall::parseViewMode(mode).value_or(metawall::wall::ViewMode::kFoveated);

  metawall::net::EventLoop loop;
  auto daemon = metawall::compositord::CompositorDaemon::create(loop, std::move(o));
  if (!daemon) return metawall::daemon::setupFailed("metawall-compositord", daemon.error());
  if (auto s = (*daemon)->run(); !s) {
    fmt::print(stderr, "metawall-compositord: {}\n", s.error().message());
    return kExitFailure;
  }
  return 0;
}

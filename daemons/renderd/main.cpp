// metawall-renderd: one render node of the wall (docs/ARCHITECTURE.md data flow steps 3-6). For
// every frame the master compositor grants, it pulls the latched snapshot from stated, draws its
// own partition of its level's LOD into its viewport (headless EGL, OpenGL 4.5 core) and sends each
// compositor the part that lands on its tiles. The loop is RenderDaemon.
//
//   metawall-renderd --wall FILE --id R --dataset DIR [--stream-key FILE]
//                    [--mode foveated|fullres] [--stated ADDR]
//                    [--metrics HOST:PORT] [--colour shaded|renderer]
//                    [--egl-device auto|gpu|surfaceless|device:N] [--no-cull]
//                    [--lod cluster|exact]
//                    [--snapshot-timeout-ms N] [--port-file FILE] [--verbose]
#include <cstdio>
#include <string>

#include <fmt/format.h>
#include <CLI/CLI.hpp>

#include "metawall/core/exit_codes.h"
#include "metawall/core/log.h"
#include "metawall/daemon/command_line.h"
#include "metawall/net/event_loop.h"
#include "metawall/wall/frame_view.h"
#include "render_daemon.h"

int main(int argc, char** argv) {
  metawall::core::initLogging("metawall-renderd");
  CLI::App app{
      "metawall-renderd: draw this renderer's partition of the data set for every frame the\n"
      "master compositor grants, with the view latched in stated, and send each compositor the\n"
      "part of the viewport that lands on its tiles."};
  app.set_version_flag("--version", std::string("metawall-renderd ") + METAWALL_VERSION);

  metawall::renderd::RenderDaemonOptions o;
  std::string mode(metawall::wall::viewModeName(metawall::wall::ViewMode::kFoveated));
  std::string colour = "shaded";
  bool no_cull = false;
  bool verbose = false;
  std::string lod;
  app.add_option("--wall", o.wall_path, "wall file (protobuf text format)")
      ->required()
      ->check(CLI::ExistingFile);
  app.add_option("--id", o.id, "renderer id in the wall file")->required();
  app.add_option("--dataset", o.dataset_dir, "data set directory (metawall-prep --out)")
      ->required()
      ->check(CLI::ExistingDirectory);
  app.add_option("--mode", mode,
                 "foveated: draw this renderer's level of the pyramid; fullres (the baseline): "
                 "draw its share of the full LOD over the whole wall at scale 1")
      ->check(CLI::IsMember(metawall::wall::viewModeNames()))
      ->capture_default_str();
  app.add_option("--stream-key", o.stream_key,
                 "the wall's stream key, one line of 64 hex digits, mode 0600 (default: the "
                 "systemd credential stream-key); required");
  app.add_option("--stated", o.stated,
                 "stated's query address, tcp:HOST:PORT or unix:PATH (default: the wall file's)");
  app.add_option("--metrics", o.metrics,
                 "serve /metrics on HOST:PORT (default: the wall file's metrics_port); port 0 "
                 "lets the kernel pick");
  app.add_option("--colour", colour, "shaded, or renderer: a distinct colour per renderer")
      ->check(CLI::IsMember({"shaded", "renderer"}))
      ->capture_default_str();
  app.add_option("--egl-device", o.egl_device,
                 "auto (a GPU's EGL device if there is one, else Mesa's software renderer), gpu "
                 "(a GPU's or refuse to start), surfaceless, or device:N")
      ->capture_default_str();
  app.add_option("--lod", lod,
                 "cluster: the view-dependent cut of the cluster LOD hierarchy; exact: the "
                 "level's discrete LOD mesh (the paper's method); default: the wall file's lod")
      ->check(CLI::IsMember({"cluster", "exact"}));
  app.add_flag("--no-cull", no_cull, "draw every cluster (for comparisons; the image is the same)");
  app.add_option("--snapshot-timeout-ms", o.snapshot_timeout_ms,
                 "how long a frame waits for its snapshot before it is drawn with the last "
                 "known state")
      ->capture_default_str();
  app.add_option("--port-file", o.port_file, "write 'metrics=PORT' here once serving");
  app.add_flag("--verbose", verbose, "debug log lines (one per frame)");
  if (auto code = metawall::daemon::parseCommandLine(app, argc, argv)) return *code;
  if (verbose) metawall::core::setLogLevel(metawall::core::LogLevel::kDebug);
  // --mode's check admits only the names parseViewMode knows.
  o.mode = metawall::wall::parseViewMode(mode).value_or(metawall::wall::ViewMode::kFoveated);
  o.colour = colour == "renderer" ? metawall::render::ColourMode::kByRenderer
                                  : metawall::render::ColourMode::kShaded;
  o.cull = !no_cull;
  if (!lod.empty()) {
    o.lod =
        lod == "exact" ? metawall::render::LodMode::kExact : metawall::render::LodMode::kCluster;
  }

  metawall::net::EventLoop loop;
  auto daemon = metawall::renderd::RenderDaemon::create(loop, std::move(o));
  if (!daemon) return metawall::daemon::setupFailed("metawall-renderd", daemon.error());
  (*daemon)->run();
  return 0;
}

// metawall-handheld: a handheld of the wall (docs/ARCHITECTURE.md data flow step 1). It sends the
// viewer's gaze and the hypervolume axes to metawall-stated as numbered, signed UDP packets at a
// steady rate, from a scripted path (--orbit, --script) or from its touch UI (--ui).
//
//   metawall-handheld (--wall FILE | --udp HOST:PORT) --device N [--keys FILE] [--rate HZ]
//                     [--frame-locked [--follow [--stated ADDRESS] [--stream-key FILE]
//                     [--window N]]] (--ui | --script FILE [--viewer N] | --orbit) [--frames N]
//                     [--realtime] [--exit-at-end] [--screenshot FILE] [--ui-layout FILE]
//                     [--ui-size WxH]
//
// stated's addresses come from the wall file (stated.udp, stated.query) unless --udp and
// --stated say otherwise; the flags are the ones every metawall program uses for them. Frame-
// locked with --follow, it sends only the frames up to stated's newest latched frame plus a
// window, and sends the window again when stated restarts (handheld/ frame_window.h), so that a
// run of any length finds every frame's packet pending at stated. A script for several viewers
// (its viewer column, script.h) is played one viewer per handheld: --viewer N plays viewer N's
// rows alone, each its own device (metawall-launch starts one per viewer).
#include <algorithm>
#include <csignal>
#include <cstdio>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include <fmt/format.h>
#include <CLI/CLI.hpp>

#include "metawall/auth/stream_key.h"
#include "metawall/core/exit_codes.h"
#include "metawall/core/file_io.h"
#include "metawall/core/log.h"
#include "metawall/daemon/command_line.h"
#include "metawall/handheld/frame_window.h"
#include "metawall/handheld/handheld_client.h"
#include "metawall/handheld/orbit.h"
#include "metawall/handheld/path.h"
#include "metawall/handheld/script.h"
#include "metawall/handheld/stated_follower.h"
#include "metawall/net/event_loop.h"
#include "metawall/state/packet_codec.h"
#include "metawall/wall/from_wall_file.h"
#include "metawall/wall/gaze_trace.h"
#include "metawall/wall/wall_file.h"
#include "ui/handheld_ui.h"

using metawall::core::kExitFailure;

namespace {

using metawall::core::Error;
using metawall::core::Result;

Result<std::vector<uint8_t>> keyOf(const std::string& path, uint32_t device) {
  auto keys = metawall::state::loadKeysFile(path);
  if (!keys) return keys.error();
  const auto it = keys->find(device);
  if (it == keys->end()) return Error(fmt::format("{}: no key for device {}", path, device));
  return it->second;
}

// Frames a following handheld sends ahead of the wall by default: a quarter of a second even of
// a tiny wall at 2,000 frames a second (the handheld learns the wall's progress every 25 ms), and
// far below the 4,096 stated keeps pending per device.
constexpr uint64_t kDefaultWindow = 512;
constexpr uint64_t kMaxWindow = 1024;
// Packets one tick sends at most while the window fills: a window of 512 goes out in 16 ticks,
// within stated's per-source burst (2,000 packets by default) and its socket buffer; the
// largest, 1,024, too.
constexpr uint64_t kMaxPacketsPerTick = 32;

}  // namespace

int main(int argc, char** argv) {
  metawall::core::initLogging("metawall-handheld");
  CLI::App app{
      "metawall-handheld: send the viewer's gaze and the model's axes to metawall-stated as\n"
      "numbered, signed UDP packets, from a path (--orbit, --script) or a touch UI (--ui)."};
  app.set_version_flag("--version", std::string("metawall-handheld ") + METAWALL_VERSION);

  metawall::handheld::HandheldClientOptions client_options;
  std::string key_path, script_path, wall_path, screenshot_path, layout_path, ui_size = "960x720";
  std::string follow_address, stream_key_path;
  bool orbit = false, ui = false, frame_locked = false, exit_at_end = false, realtime = false;
  uint64_t start_at_us = 0;
  uint64_t frames = 0, orbit_stride = 1, frame_window_size = kDefaultWindow;
  int viewer = 0;
  app.add_option("--udp,--server", client_options.server,
                 "stated's UDP ingest, HOST:PORT (default: the wall file's stated.udp)");
  auto* device_opt =
      app.add_option("--device", client_options.device_id, "this handheld's device id");
  app.add_option("--keys,--key", key_path,
                 "keys file (lines 'DEVICE_ID HEXKEY'); the line of --device signs the packets "
                 "(without it they go unsigned)")
      ->check(CLI::ExistingFile);
  app.add_option("--rate", client_options.rate_hz, "packets per second")
      ->capture_default_str()
      ->check(CLI::Range(0.001, 10000.0));
  auto* mode = app.add_option_group("mode", "where the states come from");
  mode->add_flag("--orbit", orbit,
                 "the deterministic 720-frame orbit (zooming while turning, the gaze wandering "
                 "over the whole wall)");
  mode->add_option("--script", script_path,
                   "gaze script CSV: " + std::string(metawall::handheld::kScriptHeader))
      ->check(CLI::ExistingFile);
  mode->add_flag("--ui", ui, "touch UI (needs --wall)");
  auto* viewer_opt =
      app.add_option("--viewer", viewer,
                     "script: play only this viewer's rows (the script's viewer column; a "
                     "script without it is all viewer 0)")
          ->capture_default_str()
          ->check(CLI::Range(0, metawall::handheld::kMaxScriptViewers - 1));
  mode->require_option(0, 1);  // and exactly one without the trace subcommand (checked below)
  app.add_flag("--realtime", realtime,
               "script: send each row at its own t_s (an eye tracker's trace at its own sample "
               "rate), not one per --rate tick; --rate then only re-sends the last row");
  app.add_option("--start-at-us", start_at_us,
                 "--realtime: the script's time 0 is this wall-clock instant, microseconds since "
                 "the Unix epoch (default: when it starts)");
  app.add_flag("--frame-locked", frame_locked,
               "row i (orbit frame i) is sent with frame = i+1, one per tick; then the last is "
               "re-sent until killed");
  bool follow = false;
  app.add_flag("--follow", follow,
               "frame-locked: send only the frames up to stated's newest latched frame + "
               "--window, and the window again when stated restarts (asks stated's query "
               "address, --stated)");
  app.add_option("--stated", follow_address,
                 "--follow: stated's query address, tcp:HOST:PORT or unix:PATH (default: the "
                 "wall file's stated.query)");
  app.add_option("--stream-key", stream_key_path,
                 "--follow: the wall's stream key file, for the query stream's handshake "
                 "(default: the systemd credential stream-key, else no handshake); needs --wall")
      ->check(CLI::ExistingFile);
  app.add_option("--window", frame_window_size,
                 "--follow: frames sent ahead of stated's newest latched one")
      ->capture_default_str()
      ->check(CLI::Range(uint64_t{1}, kMaxWindow));
  app.add_option("--frames", frames,
                 "play only the first N orbit frames / script rows (orbit frame-locked: default "
                 "720; orbit: default endless)");
  app.add_option("--orbit-stride", orbit_stride,
                 "orbit: play every K-th orbit frame (frame i shows orbit frame i*K), a sample "
                 "of the whole orbit in fewer frames")
      ->capture_default_str()
      ->check(CLI::Range(uint64_t{1}, uint64_t{720}));
  app.add_option("--wall", wall_path,
                 "wall file: stated's addresses, the fingerprint of --follow's handshake, the "
                 "UI's miniature of the tiles")
      ->check(CLI::ExistingFile);
  app.add_flag("--exit-at-end", exit_at_end,
               "exit once the path's last state was sent, instead of re-sending it until killed");
  app.add_option("--screenshot", screenshot_path,
                 "UI: on exit, write what the window shows as a PNG here");
  app.add_option("--ui-layout", layout_path,
                 "UI: write the window layout (miniature, pad, slider rectangles) here once shown");
  app.add_option("--ui-size", ui_size, "UI: window size WxH")->capture_default_str();
  // `trace`: a synthetic eye-tracker trace, as a script for --script FILE --realtime.
  app.fallthrough();
  auto* trace = app.add_subcommand(
      "trace",
      "write a synthetic eye-tracker trace of the wall (fixations with drift and microsaccades, "
      "main-sequence saccades, smooth pursuit, blinks) as a gaze script, then exit");
  metawall::wall::EyeTraceOptions trace_options;
  std::string trace_out;
  trace->add_option("--out", trace_out, "the script to write (CSV)")->required();
  trace->add_option("--seconds", trace_options.seconds, "length of the trace")
      ->capture_default_str()
      ->check(CLI::Range(0.0, 86400.0));
  trace->add_option("--rate", trace_options.rate_hz, "samples per second, as an eye tracker's")
      ->capture_default_str()
      ->check(CLI::Range(1.0, 2000.0));
  trace->add_option("--seed", trace_options.seed, "random seed (the same seed, the same trace)")
      ->capture_default_str();
  trace->add_option("--noise-deg", trace_options.noise_deg, "the tracker's noise, RMS per axis")
      ->capture_default_str()
      ->check(CLI::Range(0.0, 5.0));
  if (auto code = metawall::daemon::parseCommandLine(app, argc, argv)) return *code;
  const auto usage = [](const std::string& message) {
    return metawall::daemon::usageFailed("metawall-handheld", message);
  };
  const auto setupError = [](const Error& error) {
    return metawall::daemon::setupFailed("metawall-handheld", error);
  };
  if (trace->parsed()) {
    if (wall_path.empty()) return usage("trace needs --wall FILE: its angles are the wall's");
    auto loaded = metawall::wall::loadWallFile(wall_path);
    if (!loaded) return setupError(loaded.error());
    const auto geometry = metawall::wall::geometryOf(*loaded);
    const auto rows = metawall::handheld::scriptOfTrace(
        metawall::wall::generateEyeTrace(geometry, trace_options));
    if (rows.empty()) return usage("trace: --seconds and --rate give no sample");
    if (auto s = metawall::core::writeFileAtomic(trace_out, metawall::handheld::formatScript(rows));
        !s) {
      return setupError(s.error());
    }
    fmt::print("wrote {} samples ({} s at {} Hz, seed {}) to {}\n", rows.size(),
               trace_options.seconds, trace_options.rate_hz, trace_options.seed, trace_out);
    return 0;
  }
  if (orbit + ui + !script_path.empty() != 1) {
    return usage("where do the states come from? Give one of --orbit, --script FILE, --ui");
  }
  if (device_opt->count() == 0) return usage("--device is required");
  std::optional<metawall::v1::WallFile> wall;
  if (!wall_path.empty()) {
    auto loaded = metawall::wall::loadWallFile(wall_path);
    if (!loaded) return setupError(loaded.error());
    wall.emplace(std::move(*loaded));
    if (client_options.server.empty()) client_options.server = wall->stated().udp();
    if (follow && follow_address.empty()) follow_address = wall->stated().query();
  }
  if (client_options.server.empty()) {
    return usage("where is stated? Give --wall FILE (its stated.udp) or --udp HOST:PORT");
  }
  if (ui && !wall) return usage("--ui needs --wall FILE");
  if (ui && frame_locked) return usage("--frame-locked plays a path; it does not go with --ui");
  if (follow && !frame_locked) return usage("--follow goes with --frame-locked");
  if (realtime && script_path.empty()) return usage("--realtime plays a --script");
  if (viewer_opt->count() > 0 && script_path.empty()) {
    return usage("--viewer N plays viewer N's rows of a --script");
  }
  if (start_at_us != 0 && !realtime) return usage("--start-at-us goes with --realtime");
  if (realtime && frame_locked) {
    return usage("--realtime plays the script's own times; --frame-locked plays a row a frame");
  }
  if (!follow && !follow_address.empty()) return usage("--stated goes with --follow");
  if (follow && follow_address.empty()) {
    return usage("--follow: where is stated's query address? Give --wall FILE or --stated ADDR");
  }
  if (!follow && !stream_key_path.empty()) return usage("--stream-key goes with --follow");
  if (!ui && (!screenshot_path.empty() || !layout_path.empty())) {
    return usage("--screenshot and --ui-layout go with --ui");
  }
  int ui_width = 0, ui_height = 0;
  if (std::sscanf(ui_size.c_str(), "%dx%d", &ui_width, &ui_height) != 2 || ui_width < 200 ||
      ui_height < 200 || ui_width > 8192 || ui_height > 8192) {
    return usage(fmt::format("--ui-size '{}': expected WxH, each 200..8192", ui_size));
  }

  if (!key_path.empty()) {
    auto key = keyOf(key_path, client_options.device_id);
    if (!key) return setupError(key.error());
    client_options.key = std::move(*key);
  }
  std::vector<metawall::handheld::ScriptRow> script;
  if (!script_path.empty()) {
    auto rows = metawall::handheld::loadScriptFile(script_path);
    if (!rows) return setupError(rows.error());
    // This handheld is one viewer's: its rows alone, frame-locked its k-th row for frame k + 1.
    script = metawall::handheld::rowsOfViewer(*rows, viewer);
    if (script.empty()) {
      return setupError(Error(
          fmt::format("--viewer {}: {} has no row for viewer {} (its viewers are 0..{})", viewer,
                      script_path, viewer, metawall::handheld::scriptViewers(*rows) - 1)));
    }
  }

  // The stream key of the follower's handshake, which needs the wall's fingerprint.
  std::optional<metawall::auth::StreamKey> stream_key;
  uint64_t wall_fingerprint = 0;
  if (follow) {
    if (const auto path = metawall::auth::resolveStreamKeyPath(stream_key_path)) {
      if (!wall) return usage("--follow with a stream key needs --wall FILE");
      auto key = metawall::auth::loadStreamKey(*path);
      if (!key) return setupError(key.error().context("--stream-key"));
      stream_key.emplace(std::move(*key));
      wall_fingerprint = metawall::wall::wallFingerprint(*wall);
    }
  }

  metawall::net::EventLoop loop;
  auto client = metawall::handheld::HandheldClient::create(loop, client_options);
  if (!client) return setupError(client.error());
  metawall::net::SignalHandler signals(loop, {SIGINT, SIGTERM}, [&](int) { loop.stop(); });

  std::unique_ptr<metawall::handheld::HandheldUi> window;
  metawall::handheld::HandheldClient::Source source;
  if (ui) {
    metawall::handheld::UiOptions ui_options;
    ui_options.geometry = metawall::wall::geometryOf(*wall);
    ui_options.title = fmt::format("metawall-handheld: device {} -> {}", client_options.device_id,
                                   client_options.server);
    ui_options.width = ui_width;
    ui_options.height = ui_height;
    ui_options.layout_path = layout_path;
    auto created = metawall::handheld::HandheldUi::create(
        loop, std::move(ui_options),
        [&](const metawall::handheld::HandheldState& state) { (*client)->sendNow(state); },
        [&] { loop.stop(); });
    if (!created) return setupError(created.error().context("ui"));
    window = std::move(*created);
    source = [&](uint64_t, double) {
      return metawall::handheld::PathStep{window->state(), 0, false};
    };
  } else if (orbit) {
    source = [&](uint64_t tick, double) {
      return metawall::handheld::orbitStep(tick, frames, frame_locked, orbit_stride);
    };
  } else if (realtime) {
    source = [&](uint64_t tick, double) {
      return metawall::handheld::realtimeStep(script, tick, frames);
    };
  } else {
    source = [&](uint64_t tick, double elapsed_s) {
      return metawall::handheld::scriptStep(script, tick, elapsed_s, frames, frame_locked);
    };
  }
  const auto on_sent = [&](const metawall::handheld::PathStep& step, uint64_t) {
    if (exit_at_end && step.at_end) loop.stop();
  };
  std::optional<metawall::handheld::FrameWindow> frame_window;
  std::unique_ptr<metawall::handheld::StatedFollower> follower;
  if (realtime) {
    (*client)->startScheduled(
        [&](uint64_t tick) { return metawall::handheld::realtimeDue(script, tick, frames); },
        source, on_sent, start_at_us);
  } else if (!follow) {
    (*client)->start(source, on_sent);
  } else {
    // Frame f is the path's tick f - 1 (path.h); the last frame is the one it ends on, which
    // every later frame shows.
    const uint64_t last_frame =
        orbit ? (frames > 0 ? frames : metawall::handheld::kOrbitFrames)
              : (frames > 0 ? std::min<uint64_t>(frames, script.size()) : script.size());
    frame_window.emplace(metawall::handheld::FrameWindowOptions{
        .last_frame = last_frame, .window = frame_window_size, .max_per_tick = kMaxPacketsPerTick});
    metawall::handheld::StatedFollower::Options follow_options;
    follow_options.address = follow_address;
    follow_options.key = stream_key ? &*stream_key : nullptr;
    follow_options.tool_id = client_options.device_id;
    follow_options.wall_fingerprint = wall_fingerprint;
    metawall::handheld::StatedFollower::Callbacks callbacks;
    callbacks.on_stats = [&](const metawall::v1::StatedStats& stats) {
      frame_window->onStats(stats.newest_latched_frame(), stats.instance());
    };
    callbacks.on_up = [&] { frame_window->reconnected(); };
    callbacks.on_down = [&] { frame_window->reconnected(); };
    auto created =
        metawall::handheld::StatedFollower::create(loop, follow_options, std::move(callbacks));
    if (!created) return setupError(created.error().context("--follow"));
    follower = std::move(*created);
    std::vector<uint64_t> due;
    (*client)->startBatch(
        [&](uint64_t, double elapsed_s, std::vector<metawall::handheld::PathStep>& out) {
          frame_window->tick(due);
          for (uint64_t frame : due) out.push_back(source(frame - 1, elapsed_s));
        },
        on_sent);
  }
  MW_INFO("device {} boot {:016x}: sending to {} at {} Hz, {}", client_options.device_id,
          (*client)->sequencer().bootId(), (*client)->serverAddress().toString(),
          client_options.rate_hz, client_options.key.empty() ? "unsigned" : "signed");
  loop.run();

  const auto& counters = (*client)->counters();
  MW_INFO("sent {} packets ({} refused by the kernel)", counters.sent, counters.send_errors);
  if (follower) {
    const auto& f = follower->counters();
    MW_INFO(
        "followed stated: {} stream(s), {} stats, {} problem(s); the window started {} time(s), "
        "newest latched frame {}",
        f.streams, f.answers, f.problems, frame_window->restarts(), frame_window->newestLatched());
  }
  if (window && !screenshot_path.empty()) {
    if (auto s = window->writeScreenshot(screenshot_path); !s) {
      fmt::print(stderr, "metawall-handheld: {}\n", s.error().message());
      return kExitFailure;
    }
    MW_INFO("screenshot: {}", screenshot_path);
  }
  return 0;
}

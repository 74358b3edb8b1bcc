// metawall-handheld: a handheld of the wall (docs/ARCHITECTURE.md data flow step 1). It sends the
// viewer's gaze and the hypervolume axes to metawall-stated as numbered, signed UDP packets at a
// steady rate, from a scripted path (--orbit, --script) or from its touch UI (--ui).
//
//   metawall-handheld --server HOST:PORT --device N [--key FILE] [--rate HZ] [--frame-locked]
//                     (--ui | --script FILE | --orbit) [--frames N] [--wall FILE]
//                     [--exit-at-end] [--screenshot FILE] [--ui-layout FILE] [--ui-size WxH]
#include <csignal>
#include <cstdio>
#include <string>

#include <fmt/format.h>
#include <CLI/CLI.hpp>

#include "metawall/core/exit_codes.h"
#include "metawall/core/log.h"
#include "metawall/daemon/command_line.h"
#include "metawall/handheld/handheld_client.h"
#include "metawall/handheld/path.h"
#include "metawall/handheld/script.h"
#include "metawall/net/event_loop.h"
#include "metawall/state/packet_codec.h"
#include "metawall/wall/from_wall_file.h"
#include "metawall/wall/wall_file.h"
#include "ui/handheld_ui.h"

using metawall::core::kExitFailure;
using metawall::core::kExitUsage;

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

}  // namespace

int main(int argc, char** argv) {
  metawall::core::initLogging("metawall-handheld");
  CLI::App app{
      "metawall-handheld: send the viewer's gaze and the model's axes to metawall-stated as\n"
      "numbered, signed UDP packets, from a path (--orbit, --script) or a touch UI (--ui)."};
  app.set_version_flag("--version", std::string("metawall-handheld ") + METAWALL_VERSION);

  metawall::handheld::HandheldClientOptions client_options;
  std::string key_path, script_path, wall_path, screenshot_path, layout_path, ui_size = "960x720";
  bool orbit = false, ui = false, frame_locked = false, exit_at_end = false;
  uint64_t frames = 0, orbit_stride = 1;
  app.add_option("--server", client_options.server, "stated's UDP ingest, HOST:PORT")->required();
  app.add_option("--device", client_options.device_id, "this handheld's device id")->required();
  app.add_option("--key", key_path,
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
  mode->require_option(1);
  app.add_flag("--frame-locked", frame_locked,
               "row i (orbit frame i) is sent with frame = i+1, one per tick; then the last is "
               "re-sent until killed");
  app.add_option("--frames", frames,
                 "play only the first N orbit frames / script rows (orbit frame-locked: default "
                 "720; orbit: default endless)");
  app.add_option("--orbit-stride", orbit_stride,
                 "orbit: play every K-th orbit frame (frame i shows orbit frame i*K), a sample "
                 "of the whole orbit in fewer frames")
      ->capture_default_str()
      ->check(CLI::Range(uint64_t{1}, uint64_t{720}));
  app.add_option("--wall", wall_path, "wall file, for the UI's miniature of the tiles")
      ->check(CLI::ExistingFile);
  app.add_flag("--exit-at-end", exit_at_end,
               "exit once the path's last state was sent, instead of re-sending it until killed");
  app.add_option("--screenshot", screenshot_path,
                 "UI: on exit, write what the window shows as a PNG here");
  app.add_option("--ui-layout", layout_path,
                 "UI: write the window layout (miniature, pad, slider rectangles) here once shown");
  app.add_option("--ui-size", ui_size, "UI: window size WxH")->capture_default_str();
  if (auto code = metawall::daemon::parseCommandLine(app, argc, argv)) return *code;
  const auto usage = [](const std::string& message) {
    fmt::print(stderr, "metawall-handheld: {}\n", message);
    return kExitUsage;
  };
  if (ui && wall_path.empty()) return usage("--ui needs --wall FILE");
  if (ui && frame_locked) return usage("--frame-locked plays a path; it does not go with --ui");
  if (!ui && (!screenshot_path.empty() || !layout_path.empty())) {
    return usage("--screenshot and --ui-layout go with --ui");
  }
  int ui_width = 0, ui_height = 0;
  if (std::sscanf(ui_size.c_str(), "%dx%d", &ui_width, &ui_height) != 2 || ui_width < 200 ||
      ui_height < 200 || ui_width > 8192 || ui_height > 8192) {
    return usage(fmt::format("--ui-size '{}': expected WxH, each 200..8192", ui_size));
  }

  const auto setupError = [](const Error& error) {
    return metawall::daemon::setupFailed("metawall-handheld", error);
  };
  if (!key_path.empty()) {
    auto key = keyOf(key_path, client_options.device_id);
    if (!key) return setupError(key.error());
    client_options.key = std::move(*key);
  }
  std::vector<metawall::handheld::ScriptRow> script;
  if (!script_path.empty()) {
    auto rows = metawall::handheld::loadScriptFile(script_path);
    if (!rows) return setupError(rows.error());
    script = std::move(*rows);
  }

  metawall::net::EventLoop loop;
  auto client = metawall::handheld::HandheldClient::create(loop, client_options);
  if (!client) return setupError(client.error());
  metawall::net::SignalHandler signals(loop, {SIGINT, SIGTERM}, [&](int) { loop.stop(); });

  std::unique_ptr<metawall::handheld::HandheldUi> window;
  metawall::handheld::HandheldClient::Source source;
  if (ui) {
    auto wall = metawall::wall::loadWallFile(wall_path);
    if (!wall) return setupError(wall.error());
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
  } else {
    source = [&](uint64_t tick, double elapsed_s) {
      return metawall::handheld::scriptStep(script, tick, elapsed_s, frames, frame_locked);
    };
  }
  (*client)->start(source, [&](const metawall::handheld::PathStep& step, uint64_t) {
    if (exit_at_end && step.at_end) loop.stop();
  });
  MW_INFO("device {} boot {:016x}: sending to {} at {} Hz, {}", client_options.device_id,
          (*client)->sequencer().bootId(), (*client)->serverAddress().toString(),
          client_options.rate_hz, client_options.key.empty() ? "unsigned" : "signed");
  loop.run();

  const auto& counters = (*client)->counters();
  MW_INFO("sent {} packets ({} refused by the kernel)", counters.sent, counters.send_errors);
  if (window && !screenshot_path.empty()) {
    if (auto s = window->writeScreenshot(screenshot_path); !s) {
      fmt::print(stderr, "metawall-handheld: {}\n", s.error().message());
      return kExitFailure;
    }
    MW_INFO("screenshot: {}", screenshot_path);
  }
  return 0;
}

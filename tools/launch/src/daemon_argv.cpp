#include "metawall/launch/daemon_argv.h"

#include <algorithm>
#include <cstddef>

#include <fmt/format.h>

namespace metawall::launch {
namespace {

void addStreamKey(const RunSetup& setup, std::vector<std::string>& argv) {
  if (!setup.stream_key.empty())
    argv.insert(argv.end(), {"--stream-key", setup.stream_key.string()});
}

}  // namespace

std::vector<std::string> statedArgv(const RunSetup& setup, bool live) {
  std::vector<std::string> argv = {setup.bin_dir.string() + "/metawall-stated", "--wall",
                                   setup.wall_copy.string()};
  addStreamKey(setup, argv);
  // The printed `metawall-ctl --query ADDR state` needs no key; stated is on 127.0.0.1 alone.
  if (live) argv.push_back("--open-queries");
  return argv;
}

std::vector<std::string> rendererArgv(const LaunchOptions& options, const RunSetup& setup,
                                      uint32_t id) {
  std::vector<std::string> argv = {setup.bin_dir.string() + "/metawall-renderd",
                                   "--wall",
                                   setup.wall_copy.string(),
                                   "--id",
                                   std::to_string(id),
                                   "--dataset",
                                   setup.dataset_dir.string(),
                                   "--mode",
                                   std::string(wall::viewModeName(options.mode))};
  addStreamKey(setup, argv);
  if (!options.cull) argv.push_back("--no-cull");
  if (!options.lod.empty()) argv.insert(argv.end(), {"--lod", options.lod});
  return argv;
}

std::vector<std::string> compositorArgv(const LaunchOptions& options, const RunSetup& setup,
                                        uint32_t id) {
  std::vector<std::string> argv = {setup.bin_dir.string() + "/metawall-compositord",
                                   "--wall",
                                   setup.wall_copy.string(),
                                   "--id",
                                   std::to_string(id),
                                   "--frames",
                                   std::to_string(options.frames),
                                   "--mode",
                                   std::string(wall::viewModeName(options.mode)),
                                   "--start-wait-ms",
                                   std::to_string(static_cast<int>(options.ready_timeout_s * 1000)),
                                   "--fps",
                                   std::to_string(options.fps)};
  addStreamKey(setup, argv);
  if (options.live) {
    if (id == 0) {
      argv.insert(argv.end(),
                  {"--out", kLiveWindowSpec, "--out", "thumb:" + setup.thumbnail.string()});
      if (options.max_fps > 0) {
        argv.insert(argv.end(), {"--max-fps", fmt::format("{}", options.max_fps)});
      }
      // The pairing's QR code on the wall, once metawall-ctl pair has written it.
      if (options.web && !setup.pair_png.empty()) {
        argv.insert(argv.end(), {"--overlay-image", setup.pair_png.string()});
      }
    }
  } else if (options.images) {
    argv.insert(argv.end(), {"--out", "png:" + setup.out_dir.string()});
  }
  if (options.overlay) argv.push_back("--overlay");
  // The governor runs in the master alone; the others follow its grants.
  if (options.target_ms && id == 0) {
    argv.insert(argv.end(), {"--target-ms", fmt::format("{}", *options.target_ms)});
  }
  if (options.deadline_ms > 0) {
    argv.insert(argv.end(), {"--deadline-ms", std::to_string(options.deadline_ms)});
  }
  return argv;
}

std::vector<std::string> handheldArgv(const LaunchOptions& options, const RunSetup& setup,
                                      const std::string& stated_udp,
                                      const std::string& stated_query, uint32_t viewer) {
  // One viewer: today's command line, whatever `viewer` says.
  const bool several = setup.viewer_devices.size() > 1;
  const uint32_t device = several && viewer < setup.viewer_devices.size()
                              ? setup.viewer_devices[viewer]
                              : setup.handheld_device;
  std::vector<std::string> argv = {setup.bin_dir.string() + "/metawall-handheld",
                                   "--udp",
                                   stated_udp,
                                   "--device",
                                   std::to_string(device),
                                   "--rate",
                                   std::to_string(kHandheldRate)};
  // Each viewer's handheld plays that viewer's rows of the script alone.
  const auto addViewer = [&] {
    if (several) argv.insert(argv.end(), {"--viewer", std::to_string(viewer)});
  };
  // A real-time trace plays at its own times (the launcher adds --start-at-us when the frames
  // begin); every other path is frame-locked.
  if (options.realtime) {
    argv.insert(argv.end(), {"--wall", setup.wall_copy.string(), "--script",
                             setup.gaze_script.string(), "--realtime"});
    addViewer();
    if (!setup.handheld_keys_file.empty()) {
      argv.insert(argv.end(), {"--keys", setup.handheld_keys_file});
    }
    return argv;
  }
  argv.insert(argv.end(), {"--frame-locked", "--wall", setup.wall_copy.string()});
  // It keeps within a window of the frames stated latched, and sends it again when stated
  // restarts: a run of any length, or one whose stated was restarted, finds every frame's packet.
  if (!stated_query.empty()) {
    argv.insert(argv.end(), {"--follow", "--stated", stated_query});
    addStreamKey(setup, argv);
  }
  if (!setup.handheld_keys_file.empty()) {
    argv.insert(argv.end(), {"--keys", setup.handheld_keys_file});
  }
  if (setup.gaze_script.empty()) {
    argv.insert(argv.end(), {"--orbit", "--frames", std::to_string(options.frames),
                             "--orbit-stride", std::to_string(options.orbit_stride)});
  } else {
    argv.insert(argv.end(), {"--script", setup.gaze_script.string()});
    addViewer();
  }
  return argv;
}

core::Result<std::vector<uint32_t>> viewerDevices(int viewers, uint32_t first_device,
                                                  const std::vector<uint32_t>& key_devices,
                                                  const std::string& keys_file) {
  std::vector<uint32_t> devices;
  const auto count = static_cast<size_t>(std::max(viewers, 1));
  if (keys_file.empty()) {
    for (size_t v = 0; v < count; ++v) devices.push_back(first_device + static_cast<uint32_t>(v));
    return devices;
  }
  // A signed wall's handhelds sign with its keys: one device of the file per viewer.
  if (key_devices.size() < count) {
    return core::Error(fmt::format(
        "{} has keys for {} device{}; {} viewers need a device each (wall file field keys_file)",
        keys_file, key_devices.size(), key_devices.size() == 1 ? "" : "s", count));
  }
  devices.assign(key_devices.begin(), key_devices.begin() + static_cast<ptrdiff_t>(count));
  return devices;
}

std::string handheldName(uint32_t viewer) {
  return viewer == 0 ? std::string("handheld") : fmt::format("handheld-{}", viewer);
}

std::vector<std::string> handheldUiArgv(const RunSetup& setup, const std::string& stated_udp) {
  std::vector<std::string> argv = {setup.bin_dir.string() + "/metawall-handheld",
                                   "--wall",
                                   setup.wall_copy.string(),
                                   "--udp",
                                   stated_udp,
                                   "--device",
                                   std::to_string(setup.handheld_device),
                                   "--ui"};
  if (!setup.handheld_keys_file.empty()) {
    argv.insert(argv.end(), {"--keys", setup.handheld_keys_file});
  }
  return argv;
}

std::vector<std::string> webdArgv(const RunSetup& setup, const std::string& listen) {
  std::vector<std::string> argv = {setup.bin_dir.string() + "/metawall-webd", "--wall",
                                   setup.wall_copy.string()};
  addStreamKey(setup, argv);
  argv.insert(argv.end(), {"--listen", listen, "--port-file", setup.webd_port_file.string(),
                           "--thumbnail", setup.thumbnail.string()});
  return argv;
}

std::vector<DaemonSpec> runDaemons(const v1::WallFile& wall, const LaunchOptions& options,
                                   const RunSetup& setup) {
  std::vector<DaemonSpec> daemons;
  daemons.push_back({"stated", DaemonKind::kStated, 0, statedArgv(setup, options.live)});
  for (const auto& r : wall.renderers()) {
    daemons.push_back({fmt::format("renderd-{}", r.id()), DaemonKind::kRenderer, r.id(),
                       rendererArgv(options, setup, r.id())});
  }
  for (const auto& c : wall.compositors()) {
    daemons.push_back({fmt::format("compositord-{}", c.id()), DaemonKind::kCompositor, c.id(),
                       compositorArgv(options, setup, c.id())});
  }
  if (options.live) {
    if (options.ui) {
      daemons.push_back(
          {"handheld", DaemonKind::kHandheld, 0, handheldUiArgv(setup, wall.stated().udp())});
    }
    if (options.web)
      daemons.push_back({"webd", DaemonKind::kWebd, 0, webdArgv(setup, wall.web().listen())});
    return daemons;
  }
  const uint32_t viewers = static_cast<uint32_t>(std::max<size_t>(setup.viewer_devices.size(), 1));
  for (uint32_t v = 0; v < viewers; ++v) {
    daemons.push_back(
        {handheldName(v), DaemonKind::kHandheld, v,
         handheldArgv(options, setup, wall.stated().udp(), wall.stated().query(), v)});
  }
  return daemons;
}

std::filesystem::path compositorStatsPath(const std::filesystem::path& out_dir, uint32_t id,
                                          int start) {
  return out_dir / "stats" /
         (start == 0 ? fmt::format("compositor-{}.jsonl", id)
                     : fmt::format("compositor-{}.restart{}.jsonl", id, start));
}

}  // namespace metawall::launch

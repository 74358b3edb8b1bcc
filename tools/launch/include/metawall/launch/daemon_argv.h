// The command line of every daemon of a launcher run (launcher.h): stated, each renderd and
// compositord of the wall file, and the frame-locked handheld (one per viewer of a gaze script
// with a viewer column), in the order the run knows them.
// Flags are the README's, per program; every daemon reads the same wall copy, and stated, every
// renderd, every compositord and the handheld (for its queries to stated) the run's stream key
// (--stream-key; docs/SECURITY.md).
//
// Pure: the wall, the options and what set-up decided (paths, the handheld's identity) in, argv
// vectors out; no files are read and no path is made absolute here. Thread-safe.
#pragma once

#include <cstdint>
#include <filesystem>
#include <string>
#include <vector>

#include "metawall/core/result.h"
#include "metawall/launch/launcher.h"
#include "metawall/v1/wall.pb.h"

namespace metawall::launch {

// Frame-locked packets a second: far above any frame rate here, so that every row is pending at
// stated long before its frame (stated keeps 4096 per device, and allows 10,000/s per source);
// the handheld follows stated (--follow), so it sends no more than a window ahead of the wall.
inline constexpr int kHandheldRate = 1000;

enum class DaemonKind { kStated, kRenderer, kCompositor, kHandheld, kWebd };

// One daemon of the run.
struct DaemonSpec {
  std::string name;  // "renderd-3": its log is logs/<name>.log
  DaemonKind kind = DaemonKind::kStated;
  // Renderer or compositor id; the viewer of a frame-locked handheld; 0 for stated and the others.
  uint32_t id = 0;
  std::vector<std::string> argv;  // argv[0] is the program's path
};

// What set-up decided for the run. The paths should be absolute: the daemons may resolve them
// from another directory.
struct RunSetup {
  std::filesystem::path bin_dir;      // where metawall-* are
  std::filesystem::path wall_copy;    // the loopback wall copy every daemon reads
  std::filesystem::path dataset_dir;  // metawall-prep's output
  std::filesystem::path out_dir;      // the run's output directory (the compositors' png: sink)
  std::filesystem::path gaze_script;  // empty: the orbit
  // The run's stream key (out_dir/stream.key), given to stated, every renderd and every
  // compositord as --stream-key; empty: no flag (a daemon then looks for the systemd credential,
  // and renderd and compositord refuse to start without one).
  std::filesystem::path stream_key;
  uint32_t handheld_device = 1;    // the device the handheld sends as (viewer 0's)
  std::string handheld_keys_file;  // a signed wall's keys file (--key); empty: unsigned
  // A gaze script of several viewers (its viewer column, handheld script.h): the device each
  // viewer's handheld sends as, viewer v's at v (viewerDevices), viewer 0's handheld_device.
  // Empty or one entry: one viewer, one handheld on handheld_device, without --viewer.
  std::vector<uint32_t> viewer_devices;
  // A live run: the master's thumbnail (thumb: output, metawall-webd --thumbnail) and webd's
  // port file.
  std::filesystem::path thumbnail;
  std::filesystem::path webd_port_file;
  // A live run's pairing QR code (metawall-ctl pair --png), which the master's overlay shows.
  std::filesystem::path pair_png;
};

// The live master's window: the whole wall, scaled to fit 1280x720 (scanout::WindowOptions).
inline constexpr const char* kLiveWindowSpec = "window:wall";

// metawall-stated, with --stream-key; --open-queries in a live run (launcher.h "Live").
std::vector<std::string> statedArgv(const RunSetup& setup, bool live = false);
// metawall-renderd for renderer `id`: --mode, --stream-key, and --no-cull / --lod when the
// options ask.
std::vector<std::string> rendererArgv(const LaunchOptions& options, const RunSetup& setup,
                                      uint32_t id);
// metawall-compositord for compositor `id`: the run's frames, --start-wait-ms from
// ready_timeout_s, --stream-key, png: tiles under out_dir unless images is off, the governor's
// --target-ms for the master (id 0) only, --deadline-ms when set and --overlay when asked. A live
// run's compositors run until signalled (--frames 0) and its master scans out to kLiveWindowSpec
// and thumb:setup.thumbnail instead of png: tiles. Without --stats: each start
// adds its own (compositorStatsPath), so that a restart does not truncate the earlier lines.
std::vector<std::string> compositorArgv(const LaunchOptions& options, const RunSetup& setup,
                                        uint32_t id);
// metawall-handheld, frame-locked at kHandheldRate to stated's UDP address `stated_udp`: the
// orbit for options.frames frames at options.orbit_stride, or the gaze script; --key on a
// signed wall; and, with stated's query address
// `stated_query` (not empty), --follow it with the run's --stream-key, so that it sends only a
// window ahead of the frames stated latched and sends it again after a restart of stated (handheld/
// frame_window.h).
// With several viewers (setup.viewer_devices), viewer `viewer`'s handheld: its device
// (setup.viewer_devices[viewer]) and --viewer `viewer`, so that it plays that viewer's rows
// alone; `viewer` must be below the viewers' count then, and is ignored with one viewer.
std::vector<std::string> handheldArgv(const LaunchOptions& options, const RunSetup& setup,
                                      const std::string& stated_udp,
                                      const std::string& stated_query = {}, uint32_t viewer = 0);

// The device each of `viewers` viewers' handhelds sends as (viewer v's at v), for
// RunSetup::viewer_devices. An unsigned wall (`keys_file` empty): first_device + v. A signed
// wall: the v-th device of its keys file in id order, `key_devices` (the file's devices,
// ascending); an error naming the file when it has fewer devices than viewers: "keys.txt has
// keys for 2 devices; 3 viewers need a device each (wall file field keys_file)". Pure.
core::Result<std::vector<uint32_t>> viewerDevices(int viewers, uint32_t first_device,
                                                  const std::vector<uint32_t>& key_devices,
                                                  const std::string& keys_file);

// The daemon name of viewer `viewer`'s frame-locked handheld: "handheld" for viewer 0 (a one-
// viewer run's), "handheld-V" for the others; its log is logs/<name>.log.
std::string handheldName(uint32_t viewer);
// A live run's desktop UI: metawall-handheld --ui on setup.handheld_device (--keys on a signed
// wall), sending to `stated_udp`.
std::vector<std::string> handheldUiArgv(const RunSetup& setup, const std::string& stated_udp);
// metawall-webd on the wall copy, listening on `listen` (the copy's web.listen), with the run's
// stream key, its port file and the master's thumbnail.
std::vector<std::string> webdArgv(const RunSetup& setup, const std::string& listen);

// Every daemon of `wall` (the loopback copy), in the order above: stated, the renderers and the
// compositors in wall-file order, the handheld, or with several viewers (setup.viewer_devices)
// one handheld per viewer in viewer order (handheldName, DaemonSpec::id the viewer).
// `options.frames` must be resolved already (not 0). A live run has no frame-locked handheld:
// the desktop UI with options.ui, then webd with options.web.
std::vector<DaemonSpec> runDaemons(const v1::WallFile& wall, const LaunchOptions& options,
                                   const RunSetup& setup);

// The --stats file of compositor `id`'s start number `start` (0 for the first):
// out_dir/stats/compositor-ID.jsonl, then compositor-ID.restartN.jsonl.
std::filesystem::path compositorStatsPath(const std::filesystem::path& out_dir, uint32_t id,
                                          int start);

}  // namespace metawall::launch

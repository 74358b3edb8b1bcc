// metawall-launch: the whole stack on one machine (the README's "stats.json"), and the systemd
// units of one node of a real wall (deploy/systemd).
//
//   metawall-launch --wall FILE --dataset DIR --out DIR [--frames N] [--gaze orbit|FILE]
//                   [--mode foveated|fullres] [--bin-dir DIR] [--ready-timeout S] [--fps N]
//                   [--deadline-ms N] [--orbit-stride K] [--no-movie] [--no-images]
//                   [--no-cull] [--no-progress] [--lod cluster|exact] [--target-ms T]
//                   [--realtime] [--overlay]
//   metawall-launch --live --wall FILE --dataset DIR --out DIR [--overlay] [--ui]
//                   [--web-listen HOST:PORT] [--no-web] [--mode M] [--lod L] [the options above
//                   that are not about frames]
//   metawall-launch units --wall FILE --node HOST --out DIR [--bin-dir DIR] [--config-dir DIR]
//                   [--dataset DIR] [--mode M] [--compositor-out SPEC] [--usb-group NAME]
//                   [--gpu mesa|nvidia|none] [--nvidia-gpus N]
//   metawall-launch units --wall FILE --node HOST --check [--root DIR] [--out DIR] [the options
//                   above]: checks what the node must have (NODE-NEEDS.txt) on this machine
//
// Exit codes (the --help footer says the same): 0 done; 1 a daemon failed for good or an output
// failed; 2 a bad command line; 3 a bad wall file, data set, gaze script, option or binary, found
// before any daemon starts, or a daemon's own set-up error (not restarted); 130 / 143 ended by
// SIGINT / SIGTERM, after the outputs of the frames made so far were written.
#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>
#include <utility>

#include <fmt/format.h>
#include <CLI/CLI.hpp>

#include "metawall/core/exit_codes.h"
#include "metawall/core/log.h"
#include "metawall/daemon/command_line.h"
#include "metawall/launch/launcher.h"
#include "metawall/launch/node_check.h"
#include "metawall/launch/systemd_units.h"
#include "metawall/wall/frame_view.h"
#include "metawall/wall/wall_file.h"

namespace {

int runUnits(const std::string& wall_path, const std::string& out_dir,
             const metawall::launch::UnitOptions& options) {
  auto wall = metawall::wall::loadWallFile(wall_path);
  if (!wall) {
    fmt::print(stderr, "metawall-launch units: {}\n", wall.error().message());
    return metawall::launch::kExitSetup;
  }
  std::ifstream in(wall_path);
  std::stringstream text;
  text << in.rdbuf();
  auto units = metawall::launch::nodeUnits(*wall, text.str(), options);
  if (!units) {
    fmt::print(stderr, "metawall-launch units: {}\n", units.error().message());
    return metawall::launch::kExitSetup;
  }
  if (auto s = metawall::launch::writeFiles(units->files, out_dir); !s) {
    fmt::print(stderr, "metawall-launch units: {}\n", s.error().message());
    return metawall::launch::kExitFailed;
  }
  // One key per wall, beside the wall copy: made on the first run into this directory, kept on
  // every later one (the wall's other nodes hold a copy of it).
  const std::filesystem::path key =
      std::filesystem::path(out_dir) / "metawall" / metawall::launch::kStreamKeyFile;
  auto made = metawall::launch::ensureStreamKey(key);
  if (!made) {
    fmt::print(stderr, "metawall-launch units: {}\n", made.error().message());
    return metawall::launch::kExitFailed;
  }
  fmt::print("node {} of wall '{}': {}\n", options.node, wall->name(),
             fmt::join(units->instances, " "));
  if (!units->renderers.empty()) {
    fmt::print("renderd may open the devices of GPU '{}'{} (--gpu mesa|nvidia|none)\n", options.gpu,
               options.gpu == "nvidia" ? fmt::format(", {} of them", options.nvidia_gpus) : "");
  }
  fmt::print(
      "wrote {}/: systemd/ (units, metawall.target), metawall/ (for {}: the wall copy, "
      "environment files, stream.key){}\n",
      out_dir, options.config_dir.string(), units->stated ? ", udev/, sysusers.d/" : "");
  bool has_rule = false;
  for (const auto& f : units->files) has_rule = has_rule || f.path.string().starts_with("udev/");
  // The key is installed only where the node has none: an installed key is the wall's, shared
  // with its other nodes, and a copy of this directory's must not replace it.
  std::string install = fmt::format(
      "cp -r {0}/systemd/* /etc/systemd/system/ && mkdir -p {1} && "
      "cp {0}/metawall/wall.textproto {0}/metawall/*.env {1}/ && "
      "{{ [ -e {1}/{2} ] || install -m 0600 {0}/metawall/{2} {1}/; }}",
      out_dir, options.config_dir.string(), metawall::launch::kStreamKeyFile);
  if (units->stated) {
    install += fmt::format(" && cp {}/sysusers.d/* /etc/sysusers.d/ && systemd-sysusers", out_dir);
  }
  if (has_rule) {
    install += fmt::format(
        " && cp {}/udev/* /etc/udev/rules.d/ && udevadm control --reload && "
        "udevadm trigger --subsystem-match=usb",
        out_dir);
  }
  install += " && systemctl daemon-reload && systemctl enable --now metawall.target";
  fmt::print("install: {}\n", install);
  // What the node must have besides these files, and the command that checks it there.
  const auto needs = metawall::launch::nodeNeeds(*wall, *units, options);
  const std::string needs_text =
      metawall::launch::formatNodeNeeds(needs, metawall::launch::checkCommand(wall_path, options));
  const auto needs_path = std::filesystem::path(out_dir) / metawall::launch::kNodeNeedsFile;
  if (auto s =
          metawall::launch::writeFiles({{metawall::launch::kNodeNeedsFile, needs_text}}, out_dir);
      !s) {
    fmt::print(stderr, "metawall-launch units: {}\n", s.error().message());
    return metawall::launch::kExitFailed;
  }
  fmt::print("node needs ({}):\n{}", needs_path.string(), needs_text);
  const std::string installed_key =
      (options.config_dir / metawall::launch::kStreamKeyFile).string();
  fmt::print(
      "stream key: {} {}; every node of wall '{}' needs this same key as {} (mode 0600, owned by "
      "root): copy it there on the other nodes. To rotate it: delete {} and run units again, copy "
      "the new key to {} on every node, then restart metawall.target on all of them together\n",
      *made ? "made" : "kept", key.string(), wall->name(), installed_key, key.string(),
      installed_key);
  // Only stated reads the keys: other nodes need no copy.
  if (units->stated && !wall->keys_file().empty()) {
    fmt::print(
        "keys: install {} as the wall file names it (relative to {}/), mode 0600, owned by root: "
        "metawall-stated gets it as its credential 'keys'\n",
        wall->keys_file(), options.config_dir.string());
  }
  return 0;
}

}  // namespace

int main(int argc, char** argv) {
  metawall::core::initLogging("metawall-launch");
  CLI::App app{
      "metawall-launch: run the whole metawall stack on this machine (stated, every renderd, "
      "every\n"
      "compositord and a handheld, each its own process on loopback) and write tiles, stitched\n"
      "wall frames, a movie and stats.json; or, with `units`, write a node's systemd units."};
  app.footer(
      "Exit codes: 0 done; 1 a daemon failed for good or an output failed; 2 bad command line;\n"
      "3 bad wall file, data set (checked against the wall as the renderers do), gaze script,\n"
      "option or binary, found before any daemon starts, or a daemon's own set-up error (not\n"
      "restarted); 130 / 143 ended by SIGINT / SIGTERM: every daemon is stopped within 2 s, and\n"
      "stats.json, the stitched frames and wall.mp4 of the frames made so far are written (a\n"
      "second signal meanwhile ends the launcher at once).");
  app.set_version_flag("--version", std::string("metawall-launch ") + METAWALL_VERSION);
  app.require_subcommand(0, 1);

  metawall::launch::LaunchOptions o;
  std::string wall, dataset, out, bin_dir;
  app.add_option("--wall", wall, "wall file (protobuf text format)")->check(CLI::ExistingFile);
  app.add_option("--dataset", dataset, "data set directory made by metawall-prep");
  app.add_option("--out", out, "output directory");
  app.add_option("--frames", o.frames,
                 "frames to run (default: the script's rows, or 120 of the orbit or of a "
                 "--realtime script)");
  app.add_option("--gaze", o.gaze,
                 "orbit (the handheld's deterministic orbit) or a gaze script (CSV); either way "
                 "frame-locked: row i drives frame i+1 (but see --realtime); a script with a "
                 "viewer column starts a handheld per viewer (each viewer's own rows; at most "
                 "the wall's max_viewers)")
      ->capture_default_str();
  app.add_flag("--realtime", o.realtime,
               "with --gaze FILE: play the script at its rows' own times (an eye tracker's trace, "
               "metawall-handheld trace), the stack running free; stats.json then says where the "
               "trace's gaze was at each frame's swap (--frames: default 120)");
  // The modes as text here only (IsMember: nothing else gets through); ViewMode inside.
  std::string mode(metawall::wall::viewModeName(o.mode));
  app.add_option("--mode", mode, "foveated, or fullres (the full-resolution baseline)")
      ->check(CLI::IsMember(metawall::wall::viewModeNames()))
      ->capture_default_str();
  app.add_option("--orbit-stride", o.orbit_stride,
                 "with --gaze orbit: frame i shows orbit frame i*K, the whole orbit sampled in "
                 "fewer frames")
      ->capture_default_str()
      ->check(CLI::Range(uint64_t{1}, uint64_t{720}));
  app.add_option("--bin-dir", bin_dir, "where metawall-* are (default: next to this program)");
  app.add_option("--ready-timeout", o.ready_timeout_s,
                 "seconds each start phase may take before the daemons that did not say READY=1 "
                 "are named")
      ->capture_default_str();
  app.add_option("--fps", o.fps, "frame rate of wall.mp4")->capture_default_str();
  app.add_option("--deadline-ms", o.deadline_ms,
                 "compositing deadline after a grant, ms (default: the wall file's "
                 "frame_deadline_ms); a renderer later than that leaves its frame degraded");
  app.add_option("--lod", o.lod,
                 "cluster: every renderer draws the view-dependent cut of its cluster LOD "
                 "hierarchy; exact: each level's discrete LOD (the paper's method); default: the "
                 "wall file's lod")
      ->check(CLI::IsMember({"cluster", "exact"}));
  app.add_option("--target-ms", o.target_ms,
                 "the governor's frame-time budget, ms: the master coarsens the LOD cut while "
                 "frames take longer (default: the wall file's target_frame_ms; 0: off)")
      ->check(CLI::Range(0.0, 60000.0));
  bool no_movie = false, no_progress = false, no_cull = false, no_images = false;
  app.add_flag("--no-movie", no_movie, "do not write wall.mp4");
  app.add_flag("--no-images", no_images,
               "compositors scan out to nothing: no tiles, frames or movie, only stats.json "
               "(frame times of rendering and compositing without a PNG encoder)");
  app.add_flag("--no-cull", no_cull,
               "renderers draw their whole partition every frame (the paper's flat timings); "
               "the images are the same");
  app.add_flag("--no-progress", no_progress, "no progress bar");
  app.add_flag("--overlay", o.overlay,
               "every compositor draws the overlay into its outputs: a marker at the gaze and the "
               "outline of each level's viewport, a colour per level (in a window the key 'o' "
               "toggles it)");
  app.add_flag("--live", o.live,
               "run free until Ctrl-C, the whole wall in one window (scaled to fit 1280x720) and "
               "in OUT/thumbnail.png, steered by the web handheld (metawall-webd), the desktop UI "
               "(--ui) or the wall file's USB pointers; prints the handheld page's address with a "
               "QR code and the command that shows the state");
  app.add_flag("--ui", o.ui,
               "with --live: also the desktop touch UI (metawall-handheld --ui) on a device of its "
               "own");
  app.add_option("--web-listen", o.web_listen,
                 "with --live: where metawall-webd listens, HOST:PORT (port 0: the kernel picks)")
      ->capture_default_str();
  bool no_web = false;
  app.add_flag("--no-web", no_web, "with --live: no web handheld (no metawall-webd)");
  app.add_option("--max-fps", o.max_fps,
                 "with --live: at most this many frames a second (0: as fast as the stack can)")
      ->check(CLI::Range(0.0, 1000.0))
      ->capture_default_str();

  auto* units = app.add_subcommand(
      "units",
      "write the systemd units, environment files and udev rule of one node, and the list of "
      "what the node must have (NODE-NEEDS.txt); with --check, check that list on this machine");
  metawall::launch::UnitOptions uo;
  std::string u_wall, u_out, u_bin, u_cfg, u_data;
  units->add_option("--wall", u_wall, "wall file")->required()->check(CLI::ExistingFile);
  units->add_option("--node", uo.node, "this node's host as the wall file writes it")->required();
  // Required to write; with --check optional (its stream key is then the wall's reference).
  units->add_option("--out", u_out,
                    "output directory (with --check, optional: the node's stream key must be "
                    "the one in its metawall/)");
  bool u_check = false;
  std::string u_root;
  units->add_flag("--check", u_check,
                  "write nothing: check that this machine has what the node needs (programs, "
                  "configuration, stream key, data set, GPU devices, installed units), one line "
                  "each; exit 0 when all are ok, 1 when any is not");
  units->add_option("--root", u_root,
                    "with --check: look for every absolute path under DIR (like systemd-analyze "
                    "--root)");
  units->add_option("--bin-dir", u_bin, "installed binaries")->default_str(uo.bin_dir.string());
  units->add_option("--config-dir", u_cfg, "installed configuration")->default_str("/etc/metawall");
  units->add_option("--dataset", u_data, "installed data set")
      ->default_str("/srv/metawall/dataset");
  std::string u_mode(metawall::wall::viewModeName(uo.mode));
  units->add_option("--mode", u_mode, "foveated or fullres")
      ->check(CLI::IsMember(metawall::wall::viewModeNames()))
      ->capture_default_str();
  units->add_option("--compositor-out", uo.compositor_out, "every compositor's --out")
      ->capture_default_str();
  units->add_option("--usb-group", uo.usb_group, "group of the USB pointers")
      ->capture_default_str();
  std::string u_gpu;
  int u_nvidia_gpus = 0;
  units
      ->add_option("--gpu", u_gpu,
                   "the node's GPU, for renderd's DeviceAllow=: mesa (/dev/dri), nvidia "
                   "(/dev/dri and /dev/nvidia*) or none (llvmpipe); default: what this machine's "
                   "/dev has when --node is this machine, else mesa")
      ->check(CLI::IsMember({"mesa", "nvidia", "none"}));
  units
      ->add_option("--nvidia-gpus", u_nvidia_gpus,
                   "with --gpu nvidia: how many GPUs (/dev/nvidia0..N-1); default: this "
                   "machine's count when --node is this machine, else 1")
      ->check(CLI::Range(1, 64));

  if (auto code = metawall::daemon::parseCommandLine(app, argc, argv)) return *code;

  if (units->parsed()) {
    if (!u_bin.empty()) uo.bin_dir = u_bin;
    if (!u_cfg.empty()) uo.config_dir = u_cfg;
    if (!u_data.empty()) uo.dataset_dir = u_data;
    uo.mode = metawall::wall::parseViewMode(u_mode).value();
    // The local /dev tells only about this machine: another node's GPU must be said.
    const bool local = metawall::launch::isLocalNode(uo.node);
    int detected_gpus = 1;
    const std::string detected =
        local ? metawall::launch::detectGpu(u_root.empty() ? std::filesystem::path("/dev")
                                                           : std::filesystem::path(u_root) / "dev",
                                            detected_gpus)
              : "mesa";
    uo.gpu = u_gpu.empty() ? detected : u_gpu;
    uo.nvidia_gpus = u_nvidia_gpus > 0 ? u_nvidia_gpus : (local ? detected_gpus : 1);
    if (u_check) return metawall::launch::runNodeCheck(u_wall, uo, u_root, u_out);
    if (!u_root.empty()) {
      return metawall::daemon::usageFailed("metawall-launch units", "--root goes with --check");
    }
    if (u_out.empty()) {
      return metawall::daemon::usageFailed("metawall-launch units",
                                           "--out is required (or --check)");
    }
    return runUnits(u_wall, u_out, uo);
  }
  if (wall.empty() || dataset.empty() || out.empty()) {
    return metawall::daemon::usageFailed("metawall-launch",
                                         "--wall, --dataset and --out are required");
  }
  if (o.live) {
    for (const auto& [flag, given] :
         {std::pair<const char*, bool>{"--frames", app.count("--frames") > 0},
          {"--gaze", app.count("--gaze") > 0},
          {"--realtime", o.realtime},
          {"--orbit-stride", app.count("--orbit-stride") > 0},
          {"--no-movie", no_movie},
          {"--no-images", no_images}}) {
      if (given) {
        return metawall::daemon::usageFailed(
            "metawall-launch",
            fmt::format("--live runs until Ctrl-C, steered live: {} does not go with it", flag));
      }
    }
  } else {
    for (const auto& [flag, given] : {std::pair<const char*, bool>{"--ui", o.ui},
                                      {"--web-listen", app.count("--web-listen") > 0},
                                      {"--no-web", no_web},
                                      {"--max-fps", app.count("--max-fps") > 0}}) {
      if (given) {
        return metawall::daemon::usageFailed("metawall-launch",
                                             fmt::format("{} goes with --live", flag));
      }
    }
  }
  o.web = !no_web;
  if (o.realtime && o.gaze == "orbit") {
    return metawall::daemon::usageFailed("metawall-launch", "--realtime plays a --gaze FILE");
  }
  if (o.orbit_stride != 1 && o.gaze != "orbit") {
    return metawall::daemon::usageFailed("metawall-launch",
                                         "--orbit-stride goes with --gaze orbit");
  }
  o.mode = metawall::wall::parseViewMode(mode).value();
  o.wall_path = wall;
  o.dataset_dir = dataset;
  o.out_dir = out;
  o.bin_dir = bin_dir;
  o.movie = !no_movie;
  o.images = !no_images;
  o.cull = !no_cull;
  o.progress = !no_progress;
  return metawall::launch::run(o);
}

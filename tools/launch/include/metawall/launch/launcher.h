// metawall-launch's run (the README's "stats.json"): the whole stack on loopback, each daemon
// its own process, supervised the way systemd would (Type=notify readiness through our own
// NOTIFY_SOCKET, Restart=on-failure with backoff), then the run's products: stitched wall
// frames, a movie and stats.json.
//
// Order. A copy of the wall file with free loopback ports (loopback_wall.h) goes to every
// daemon, and a stream key made for this run (stream.key, before any daemon starts; a rerun into
// the same out_dir makes a new one) to stated, every renderd and every compositord, so that
// their streams authenticate as a wall's do (docs/SECURITY.md); the launcher's own queries to
// stated prove it as {TOOL, 0}. stated starts first; once it says READY=1 the handheld starts,
// frame-locked (row i of the script, or orbit frame i, applies from frame i+1) and following
// stated (it keeps its packets within a window ahead of the newest latched frame, and sends them
// again when stated restarts), and the launcher waits until stated holds the first frames'
// packets, so every frame finds its packet pending whatever the timing (two runs with one script
// see the same views; a frame that did not is counted off-script in stats.json). Then every renderd
// and compositord start; the master compositor grants frames once every renderer and compositor is
// connected. The run ends when every compositor has presented the last frame and exited.
//
// Several viewers. A gaze script with a viewer column (handheld script.h) naming viewers 0..V-1
// starts a handheld per viewer ("handheld" for viewer 0, "handheld-V" for the others), each
// playing its viewer's rows alone (metawall-handheld --viewer) as a device of its own: on an
// unsigned wall the first handheld's device + V, on a signed wall the keys file's V-th device in
// id order (daemon_argv.h viewerDevices); each is supervised as the one handheld is, and the wait
// for stated's packets counts every viewer's first frames. A script of more viewers than the
// wall's max_viewers, or a signed wall's keys file of fewer devices than viewers, stops the run
// before any daemon starts.
//
// Failure. A daemon that exits early is restarted (up to kMaxRestarts times, backoff 0.5 s
// doubling); one that exits again after that, or one that does not say READY=1 within
// ready_timeout_s, fails the run: the launcher names it and shows the end of its log. A daemon
// that exits with a set-up error (libs/daemon setupFailed: exit code 3, or 2 for a command line it
// refuses) is not restarted, as the same configuration fails the same way: the run stops with
// its message. Before any daemon starts, the launcher checks everything it can itself
// (preflight.h): the wall file, the options, the data set against the wall (the renderers' own
// check) and the gaze script (the handheld's parser); the first problem stops it with exit code 3.
//
// Interruption. SIGINT and SIGTERM are loop events, honoured in every phase: daemons start a few
// per loop pass, so a wall of many renderers stays interruptible while they are forked. The run
// then stops every daemon: SIGTERM, the notify socket drained meanwhile (a daemon blocked in
// sd_notify("STOPPING=1") would otherwise never exit), SIGKILL after grace_s to one that really
// hangs, so every daemon is gone within 2 s of the signal. The frames every compositor presented
// so far are then written as a finished run's are (stats.json, wall/frame_NNNNN.png, wall.mp4),
// the summary says the run was interrupted after how many frames, and the exit code is 128 + the
// signal (130 for SIGINT, 143 for SIGTERM). A second signal while those are written ends the
// launcher at once. A failure also stops every daemon the same way and writes stats.json from
// what was presented, with a non-zero exit code. Each daemon runs in its own process group (a
// terminal's Ctrl-C reaches only the launcher, which stops them in order) and gets SIGTERM if the
// launcher dies (PR_SET_PDEATHSIG).
//
// Live (--live). The loopback copy gives every tile to compositor 0 (live_wall.h), so that the
// master holds the whole wall: it scans out to window:wall (scaled to fit 1280x720) and to
// thumb:out_dir/thumbnail.png, nothing else; the compositors run until signalled (no --frames) and
// no frame-locked handheld is started. Steering comes from metawall-webd (the page's phones, a
// device each from web.first_device on), metawall-handheld --ui (with ui) and the wall file's USB
// pointers, which stated reads itself. stated serves its queries without the stream key's
// handshake (--open-queries; it listens on 127.0.0.1 only), so that the printed
// `metawall-ctl --query ADDR state` works as it stands. Once every renderer, compositor and webd
// said READY=1, the launcher prints the pairing of `metawall-ctl pair` (its `handheld page: URL`
// line and QR code) and `state: metawall-ctl --query ADDR state`. The run ends at a signal (exit
// 130 / 143) or when the window is closed (exit 0); it then writes stats.json of the frames shown
// (no wall frames, movie or frames.png). The web handheld's base URL is webd's bound port on its
// listen host, a wildcard host replaced by this machine's first non-loopback IPv4 address
// (web_url.h).
//
// Output (`out_dir`): wall.textproto (the copy), stream.key (the run's stream key, mode 0600:
// what a tool that queries this run's stated needs, e.g. metawall-ctl --stream-key),
// logs/<name>.log (stdout and stderr of stated, renderd-R, compositord-C, handheld and each
// further viewer's handheld-V),
// stats/compositor-C.jsonl (one file per start), tiles/ (png: sinks), wall/frame_NNNNN.png,
// wall.mp4, stats.json (stats_merge.h).
#pragma once

#include <cstdint>
#include <filesystem>
#include <optional>
#include <string>

#include "metawall/core/exit_codes.h"
#include "metawall/wall/frame_view.h"

namespace metawall::launch {

inline constexpr int kMaxRestarts = 3;

struct LaunchOptions {
  std::filesystem::path wall_path;
  std::filesystem::path dataset_dir;
  std::filesystem::path out_dir;
  uint64_t frames = 0;         // 0: the script's rows, or 120 for the orbit
  std::string gaze = "orbit";  // "orbit" or a script file (CSV, docs/ARCHITECTURE.md)
  // The script played in real time, at its rows' own times (an eye tracker's trace), not frame
  // by frame: the stack runs free, the handheld starts with the frames, and stats.json says where
  // the trace's gaze was at each frame's swap. frames 0 then means 120.
  bool realtime = false;
  // The orbit: frame i shows orbit frame i * orbit_stride (metawall-handheld --orbit-stride), a
  // sample of the whole orbit in fewer frames (a baseline that cannot afford all 720).
  uint64_t orbit_stride = 1;
  wall::ViewMode mode = wall::ViewMode::kFoveated;  // --mode, as wall::viewModeName spells it
  std::filesystem::path bin_dir;  // where metawall-* are; empty: next to this program
  double ready_timeout_s = 120;   // per start phase
  // SIGTERM to SIGKILL when the daemons are stopped: short enough that every daemon is gone
  // within 2 s of a Ctrl-C, long enough for a daemon to flush its last frame's stats line.
  double grace_s = 1.5;
  int fps = 30;  // of wall.mp4
  // The compositing deadline after a grant (compositord --deadline-ms); 0: the wall file's.
  uint32_t deadline_ms = 0;
  // The LOD every renderer draws (renderd --lod): "cluster" or "exact"; empty: the wall file's.
  std::string lod;
  // The governor's frame-time budget (the master's --target-ms); unset: the wall file's.
  std::optional<double> target_ms;
  bool progress = true;  // the progress bar (on a terminal; a line per 10% otherwise)
  bool movie = true;
  // false: the compositors scan out to nothing (no tiles, no stitched frames, no movie; stats.json
  // as ever), as a wall's display costs next to nothing beside a PNG encoder: for frame times of
  // the rendering and compositing alone.
  bool images = true;
  // false: every renderer draws its whole partition each frame (metawall-renderd --no-cull), as
  // the paper measured its flat timings; the images are the same.
  bool cull = true;
  // Every compositor draws the overlay (metawall-compositord --overlay): the gaze and each level's
  // viewport, into every output.
  bool overlay = false;

  // --live (launcher.h "Live"): the stack free-running until a signal, the whole wall in one
  // window and a thumbnail, steered by the web handheld, the desktop UI or a USB pointer.
  bool live = false;
  // Live: metawall-handheld --ui on a device of its own (setup: RunSetup::handheld_device).
  bool ui = false;
  // Live: metawall-webd and its pairing; false (--no-web) runs without them.
  bool web = true;
  // Live: where metawall-webd listens (the loopback wall's web.listen); port 0: the kernel picks.
  std::string web_listen = "0.0.0.0:8080";
  // Live: the master grants at most this many frames a second (metawall-compositord --max-fps),
  // a window's refresh, so the stack draws no frames nobody sees; 0: as fast as it can.
  double max_fps = 60;
};

// Exit codes of run().
inline constexpr int kExitOk = 0;
inline constexpr int kExitFailed =
    core::kExitFailure;  // a daemon failed for good, or an output failed
// Bad wall file, data set, script, option or binaries; or a daemon's own set-up error.
inline constexpr int kExitSetup = core::kExitSetup;
// Ended by a signal (SIGINT, SIGTERM): 128 + the signal, as a shell reports a program it killed.
inline constexpr int kExitInterruptedBase = 128;
inline constexpr int kExitSigint = kExitInterruptedBase + 2;    // 130
inline constexpr int kExitSigterm = kExitInterruptedBase + 15;  // 143
// The exit code after signal `signo`.
constexpr int interruptedExitCode(int signo) {
  return kExitInterruptedBase + signo;
}

// Runs the stack to the end and writes the outputs; prints progress and a summary to stdout
// and problems to stderr. Returns one of the exit codes above. Main thread only (it owns
// SIGINT/SIGTERM/SIGCHLD while it runs).
int run(const LaunchOptions& options);

}  // namespace metawall::launch

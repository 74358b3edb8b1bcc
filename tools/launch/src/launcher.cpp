// The launcher's run (launcher.h): its phases and the wiring of its parts. The parts live in
// files of their own: daemon_argv.h (each daemon's command line), supervisor.h (the child
// processes, their restarts and their stop), notify_socket.h (READY=1 from the children),
// progress_bar.h and run_outputs.h (stats.json, frames.png, wall frames, movie), preflight.h
// (what is checked before any daemon starts).
#include "metawall/launch/launcher.h"

#include <fcntl.h>
#include <poll.h>
#include <spawn.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <chrono>
#include <csignal>
#include <cstdio>
#include <cstring>
#include <deque>
#include <fstream>
#include <map>
#include <memory>
#include <optional>
#include <sstream>
#include <string>
#include <vector>

#include <fmt/format.h>

#include "metawall/auth/stream_key.h"
#include "metawall/handheld/script.h"
#include "metawall/launch/daemon_argv.h"
#include "metawall/launch/loopback_wall.h"
#include "metawall/launch/notify_socket.h"
#include "metawall/launch/preflight.h"
#include "metawall/launch/progress_bar.h"
#include "metawall/launch/run_outputs.h"
#include "metawall/launch/stats_merge.h"
#include "metawall/launch/supervisor.h"
#include "metawall/launch/web_url.h"
#include "metawall/net/event_loop.h"
#include "metawall/state/packet_codec.h"
#include "metawall/state/query_client.h"
#include "metawall/wall/frame_view.h"
#include "metawall/wall/from_wall_file.h"
#include "metawall/wall/wall_file.h"
#include "metawall/wall/wall_warnings.h"

extern char** environ;

namespace metawall::launch {
namespace {

namespace fs = std::filesystem;
using std::chrono::milliseconds;

constexpr uint64_t kDefaultOrbitFrames = 120;
// A real-time trace's time 0 this far after the frames begin: the handheld is started then and
// must be up, with its socket, before its first row is due.
constexpr uint64_t kRealtimeLeadUs = 300'000;
// A run starts once stated holds this many frame-locked packets (or one per frame of a shorter
// path); the handheld then keeps its window of frames ahead of the newest latched one (it
// follows stated, --follow), far more than the wall makes between two of its polls.
constexpr uint64_t kPacketsAhead = 240;
// How long the run waits for stated to accept a packet per frame before starting anyway.
constexpr double kPacketWaitS = 30;
// After the master presented the last frame, the other compositors get this long to follow.
constexpr double kFollowerGraceS = 15;
// Daemons forked per loop pass: between passes the loop handles SIGINT and SIGTERM, so a wall of
// a thousand renderers is interruptible while they start (a fork and exec take about a
// millisecond each).
constexpr size_t kStartsPerPass = 8;
// Each query while waiting for stated's packets blocks the loop up to three times this (connect,
// handshake, stats): short, so that a signal is still handled at once.
constexpr int kPacketQueryTimeoutMs = 250;
// A live run's `metawall-ctl pair` (it reads two files and prints): at most this long.
constexpr int kPairTimeoutMs = 10'000;

// Runs `argv` (no shell) with this process' environment, its stderr appended to `log`, and
// returns its stdout once it exits, or an error naming its exit, its log, or the timeout (then it
// is killed). Blocks the loop: only for a short tool.
core::Result<std::string> runTool(const std::vector<std::string>& argv, const fs::path& log,
                                  int timeout_ms) {
  int out[2];
  if (::pipe2(out, O_CLOEXEC) != 0) return core::Error(fmt::format("pipe: {}", strerror(errno)));
  posix_spawn_file_actions_t actions;
  posix_spawn_file_actions_init(&actions);
  posix_spawn_file_actions_adddup2(&actions, out[1], STDOUT_FILENO);
  posix_spawn_file_actions_addopen(&actions, STDERR_FILENO, log.c_str(),
                                   O_WRONLY | O_CREAT | O_APPEND, 0644);
  std::vector<char*> args;
  std::vector<std::string> copy = argv;
  for (auto& a : copy) args.push_back(a.data());
  args.push_back(nullptr);
  pid_t pid = -1;
  const int spawned = ::posix_spawn(&pid, args[0], &actions, nullptr, args.data(), environ);
  posix_spawn_file_actions_destroy(&actions);
  ::close(out[1]);
  if (spawned != 0) {
    ::close(out[0]);
    return core::Error(fmt::format("{}: cannot start: {}", argv[0], strerror(spawned)));
  }
  std::string text;
  const int64_t deadline = net::nowUs() + int64_t{timeout_ms} * 1000;
  bool timed_out = false;
  while (true) {
    const int64_t left_ms = (deadline - net::nowUs()) / 1000;
    if (left_ms <= 0) {
      timed_out = true;
      break;
    }
    pollfd p{out[0], POLLIN, 0};
    if (::poll(&p, 1, static_cast<int>(left_ms)) < 0 && errno != EINTR) break;
    if (p.revents == 0) continue;
    char buffer[4096];
    const ssize_t got = ::read(out[0], buffer, sizeof buffer);
    if (got < 0 && errno == EINTR) continue;
    if (got <= 0) break;
    text.append(buffer, static_cast<size_t>(got));
  }
  ::close(out[0]);
  if (timed_out) ::kill(pid, SIGKILL);
  int status = 0;
  while (::waitpid(pid, &status, 0) < 0 && errno == EINTR) {
  }
  if (timed_out) {
    return core::Error(
        fmt::format("{} did not finish within {} ms (log {})", argv[0], timeout_ms, log.string()));
  }
  if (!WIFEXITED(status) || WEXITSTATUS(status) != 0) {
    return core::Error(fmt::format("{} {}; the end of {}:\n{}", argv[0], describeStatus(status),
                                   log.string(), logTail(log, 6)));
  }
  return text;
}

static_assert(interruptedExitCode(SIGINT) == kExitSigint &&
              interruptedExitCode(SIGTERM) == kExitSigterm);

class Launch {
 public:
  explicit Launch(const LaunchOptions& o)
      : opt_(o), supervisor_(loop_, [this](SupervisedDaemon& d) { restartDue(d); }) {}
  int run();

 private:
  enum class Phase { kStated, kPackets, kWall, kRunning, kDone };

  core::Status setUp();
  core::Status start(SupervisedDaemon& d);
  // Queues every daemon of kind `k` to start; startPending() forks them a few per loop pass.
  void queueStarts(DaemonKind k);
  void startPending();
  void onSignal(int signo);
  void restartDue(SupervisedDaemon& d);
  void onNotify(pid_t pid, const std::string& message);
  void onChild();
  void onExit(SupervisedDaemon& d, int status);
  void enterPhase(Phase phase);
  void checkPhase();
  void pollPackets();
  void onTimeout();
  void fail(std::string message, int code = kExitFailed);
  void progressTick(bool final = false);
  // Writes the run's outputs; `interrupted`: of the frames made before a signal ended it.
  int finish(bool interrupted);
  // A live run is up: its pairing and state lines (launcher.h "Live").
  void printLive();

  LaunchOptions opt_;
  v1::WallFile wall_;
  wall::WallGeometry geometry_;
  RunSetup setup_;               // what the daemons' command lines are built from
  uint64_t packets_needed_ = 0;  // frame-locked packets stated must hold before frame 1
  int viewers_ = 1;              // the gaze script's viewers: a frame-locked handheld each
  // The frame the handheld's path ends on (a script's rows, the orbit's frames): every later
  // frame shows its state (stats_merge.h judges the frames against it).
  uint64_t path_frames_ = 0;
  // A real-time run: the trace and the wall-clock instant of its time 0 (stats_merge.h).
  std::vector<StatsMergeOptions::TraceRow> trace_;
  uint64_t trace_start_us_ = 0;
  std::string stated_query_;
  // The run's stream key (out_dir/stream.key): the launcher's own queries to stated prove it.
  std::optional<auth::StreamKey> stream_key_;
  uint64_t wall_fingerprint_ = 0;
  std::map<uint32_t, std::vector<fs::path>> stats_files_;  // compositor -> one per start

  net::EventLoop loop_;
  Supervisor supervisor_;
  std::unique_ptr<NotifySocket> notify_;
  std::unique_ptr<net::SignalHandler> signals_;
  std::unique_ptr<net::Timer> phase_timer_;
  std::unique_ptr<net::Timer> packet_timer_;
  std::unique_ptr<net::Timer> progress_timer_;
  std::unique_ptr<net::Timer> follower_timer_;
  std::unique_ptr<net::Timer> start_timer_;
  std::deque<SupervisedDaemon*> pending_starts_;
  Phase phase_ = Phase::kStated;
  int64_t phase_started_us_ = 0;
  int64_t run_started_us_ = 0;
  int result_ = kExitOk;
  int signal_ = 0;               // the first SIGINT or SIGTERM, 0 while none came
  size_t frames_presented_ = 0;  // in stats.json, once finish() wrote it
  size_t frames_whole_ = 0;      // of those, stitched into wall/ (an interrupted run's whole ones)
  std::string failure_;
  bool tty_ = false;
  ProgressBar progress_{false};
};

core::Status Launch::setUp() {
  auto loaded = wall::loadWallFile(opt_.wall_path.string());
  if (!loaded) return loaded.error();
  // A wall that runs, but not well: said, not refused.
  for (const std::string& warning : wall::wallWarnings(*loaded)) {
    fmt::print(stderr, "metawall-launch: {}: warning: {}\n", opt_.wall_path.string(), warning);
  }
  if (auto s = checkRunOptions(opt_); !s) return s;
  if (!fs::exists(opt_.dataset_dir / "manifest.textproto")) {
    return core::Error(
        fmt::format("--dataset {}: no manifest.textproto (make one with "
                    "metawall-prep --wall {} --out {} --synthetic skeleton "
                    "--triangles 300000)",
                    opt_.dataset_dir.string(), opt_.wall_path.string(), opt_.dataset_dir.string()));
  }
  // The renderers' own check, once here: a data set made for another wall is one message, not
  // every renderer failing in turn. The wall copy the renderers read differs from this file only
  // in addresses and ports, which the wall's fingerprint leaves out.
  if (auto s = checkDataset(*loaded, opt_.dataset_dir, opt_.mode); !s) {
    return s.error().context("--dataset");
  }
  if (opt_.bin_dir.empty()) opt_.bin_dir = selfDir();
  std::vector<const char*> programs = {"metawall-stated", "metawall-renderd",
                                       "metawall-compositord", "metawall-handheld"};
  if (opt_.live && opt_.web) programs.insert(programs.end(), {"metawall-webd", "metawall-ctl"});
  for (const char* b : programs) {
    if (::access((opt_.bin_dir / b).c_str(), X_OK) != 0) {
      return core::Error(fmt::format("{} is missing (build it: cmake --build build)",
                                     (opt_.bin_dir / b).string()));
    }
  }
  if (opt_.live) {
    // Free-running until a signal: no frame count, nothing judged against a path.
    opt_.frames = 0;
  } else if (opt_.gaze != "orbit") {
    setup_.gaze_script = fs::absolute(opt_.gaze);
    // Read with the handheld's own parser, so that a row the handheld would refuse stops the run
    // here, with its file, line and field, before any daemon starts.
    auto script = handheld::loadScriptFile(setup_.gaze_script.string());
    if (!script) return script.error().context("--gaze");
    // A script of several viewers (its viewer column): a handheld per viewer, as many as the wall
    // foveates at once.
    viewers_ = handheld::scriptViewers(*script);
    if (auto s = checkScriptViewers(*loaded, viewers_, setup_.gaze_script.string()); !s) return s;
    // Each viewer's rows are a path of their own: its row k drives frame k + 1.
    std::vector<uint64_t> viewer_rows;
    for (int v = 0; v < viewers_; ++v) {
      viewer_rows.push_back(handheld::rowsOfViewer(*script, v).size());
    }
    const uint64_t rows = *std::max_element(viewer_rows.begin(), viewer_rows.end());
    if (opt_.realtime) {
      // The trace runs at its own times, so its rows are no frame count; nor is any frame a
      // row's (path_frames_ 0: nothing judged against the script). The frames' gaze is viewer
      // 0's, so its trace is what stats.json holds them against.
      if (opt_.frames == 0) opt_.frames = kDefaultOrbitFrames;
      for (const auto& row : handheld::rowsOfViewer(*script, 0)) {
        trace_.push_back({row.t_s, row.state.gaze_x, row.state.gaze_y});
      }
    } else {
      if (opt_.frames == 0) opt_.frames = rows;
      path_frames_ = std::min(rows, opt_.frames);
      // stated holds every viewer's first frames before frame 1: each viewer's packets up to its
      // own path's end.
      packets_needed_ = 0;
      for (const uint64_t n : viewer_rows) {
        packets_needed_ += std::min({n, opt_.frames, kPacketsAhead});
      }
    }
  } else {
    if (opt_.frames == 0) opt_.frames = kDefaultOrbitFrames;
    path_frames_ = opt_.frames;
    packets_needed_ = std::min(path_frames_, kPacketsAhead);
  }

  std::error_code ec;
  fs::create_directories(opt_.out_dir, ec);
  if (ec) return core::Error(fmt::format("--out {}: {}", opt_.out_dir.string(), ec.message()));
  // A previous run's frames would mix with this one's.
  for (const char* sub : {"tiles", "wall", "stats", "logs"}) fs::remove_all(opt_.out_dir / sub, ec);
  for (const char* file : {"stats.json", "wall.mp4", "thumbnail.png", "webd.ports"}) {
    fs::remove(opt_.out_dir / file, ec);
  }
  for (const char* sub : {"stats", "logs"}) {
    fs::create_directories(opt_.out_dir / sub, ec);
    if (ec) return core::Error(fmt::format("{}: {}", (opt_.out_dir / sub).string(), ec.message()));
  }
  // A key of this run's own, never a previous run's: a daemon left over from another run into
  // the same directory (or anyone who read its key) cannot join this one.
  setup_.stream_key = fs::absolute(opt_.out_dir / "stream.key");
  auto key = auth::writeNewStreamKey(setup_.stream_key);
  if (!key) return key.error().context("the run's stream key");
  stream_key_.emplace(std::move(*key));

  auto ports = pickLoopbackPorts(*loaded);
  if (!ports) return ports.error();
  wall_ = loopbackWall(*loaded, *ports, fs::absolute(opt_.wall_path).parent_path());
  if (opt_.live) wall_ = liveWall(wall_, opt_.web, opt_.web_listen);
  setup_.wall_copy = fs::absolute(opt_.out_dir / "wall.textproto");
  if (auto s = writeWallFile(wall_, setup_.wall_copy); !s) return s;
  // Read back the copy as the daemons will: it must load, and its checks are theirs.
  auto copy = wall::loadWallFile(setup_.wall_copy.string());
  if (!copy) return copy.error().context("the wall copy");
  wall_ = std::move(*copy);
  geometry_ = wall::geometryOf(wall_);
  stated_query_ = wall_.stated().query();
  wall_fingerprint_ = wall::wallFingerprint(wall_);

  std::vector<uint32_t> key_devices;  // a signed wall's, ascending
  if (!wall_.keys_file().empty()) {
    // A signed wall: the handheld signs with the first device of the keys file (each viewer's
    // with the next ones).
    auto keys = state::loadKeysFile(wall_.keys_file());
    if (!keys) return keys.error().context("keys_file");
    if (keys->empty()) return core::Error(fmt::format("{}: no device keys", wall_.keys_file()));
    setup_.handheld_device = keys->begin()->first;
    setup_.handheld_keys_file = wall_.keys_file();
    for (const auto& entry : *keys) key_devices.push_back(entry.first);
  }
  if (viewers_ > 1) {
    auto devices =
        viewerDevices(viewers_, setup_.handheld_device, key_devices, setup_.handheld_keys_file);
    if (!devices) {
      return devices.error().context(fmt::format("gaze script {}", setup_.gaze_script.string()));
    }
    setup_.viewer_devices = std::move(*devices);
  }

  auto n = NotifySocket::open(loop_, [this](pid_t pid, const std::string& m) { onNotify(pid, m); });
  if (!n) return n.error();
  notify_ = std::move(*n);
  // The children's environment: ours, with our NOTIFY_SOCKET and without a watchdog of ours.
  supervisor_.setEnvironment(childEnvironment(environ, notify_->address()));

  setup_.bin_dir = opt_.bin_dir;
  setup_.dataset_dir = fs::absolute(opt_.dataset_dir);
  setup_.out_dir = fs::absolute(opt_.out_dir);
  setup_.thumbnail = setup_.out_dir / "thumbnail.png";
  setup_.webd_port_file = setup_.out_dir / "webd.ports";
  setup_.pair_png = setup_.out_dir / "pair.png";
  for (DaemonSpec& spec : runDaemons(wall_, opt_, setup_)) {
    fs::path log = opt_.out_dir / "logs" / (spec.name + ".log");
    supervisor_.add(std::move(spec), std::move(log));
  }
  return {};
}

// A compositor's start gets a --stats file of its own, so that a restart does not truncate the
// lines of the start before.
core::Status Launch::start(SupervisedDaemon& d) {
  std::vector<std::string> extra;
  if (d.spec.kind == DaemonKind::kCompositor) {
    const fs::path path = compositorStatsPath(setup_.out_dir, d.spec.id, d.starts);
    stats_files_[d.spec.id].push_back(path);
    extra = {"--stats", path.string()};
  }
  return supervisor_.start(d, extra);
}

void Launch::restartDue(SupervisedDaemon& d) {
  if (phase_ == Phase::kDone) return;
  if (auto s = start(d); !s) fail(s.error().message());
}

void Launch::queueStarts(DaemonKind k) {
  for (const auto& d : supervisor_.daemons()) {
    if (d->spec.kind == k) pending_starts_.push_back(d.get());
  }
  if (!pending_starts_.empty() && !start_timer_->active()) start_timer_->start(milliseconds(0));
}

void Launch::startPending() {
  for (size_t n = 0; n < kStartsPerPass && !pending_starts_.empty(); ++n) {
    if (phase_ == Phase::kDone || result_ != kExitOk) {
      pending_starts_.clear();
      return;
    }
    SupervisedDaemon& d = *pending_starts_.front();
    pending_starts_.pop_front();
    if (auto s = start(d); !s) {
      pending_starts_.clear();
      fail(s.error().message());
      return;
    }
  }
  // The rest in the next pass, after the loop has seen any signal that came meanwhile.
  if (!pending_starts_.empty()) start_timer_->start(milliseconds(0));
}

void Launch::onSignal(int signo) {
  if (signal_ == 0) {
    signal_ = signo;
    fmt::print(stderr, "\nmetawall-launch: signal {} ({}): stopping every daemon\n", signo,
               strsignal(signo));
  }
  pending_starts_.clear();
  phase_ = Phase::kDone;
  loop_.stop();
}

void Launch::onNotify(pid_t pid, const std::string& message) {
  if (supervisor_.notified(pid, message) != nullptr) checkPhase();
}

void Launch::onChild() {
  supervisor_.reapExited([this](SupervisedDaemon& d, int status) { onExit(d, status); });
}

void Launch::onExit(SupervisedDaemon& d, int status) {
  d.last_exit = describeStatus(status);
  if (phase_ == Phase::kDone) return;
  // The desktop UI's window was closed: the wall goes on, steered by the others.
  if (opt_.live && d.spec.kind == DaemonKind::kHandheld && WIFEXITED(status) &&
      WEXITSTATUS(status) == 0) {
    d.finished = true;
    fmt::print(stderr, "metawall-launch: the desktop UI (handheld) ended; the wall goes on\n");
    return;
  }
  if (d.spec.kind == DaemonKind::kCompositor && WIFEXITED(status) && WEXITSTATUS(status) == 0 &&
      phase_ == Phase::kRunning) {
    d.finished = true;
    if (d.spec.id == 0 && !follower_timer_->active()) {
      follower_timer_->start(milliseconds(static_cast<int64_t>(kFollowerGraceS * 1000)));
    }
    bool all = true;
    for (const auto& x : supervisor_.daemons()) {
      all = all && (x->spec.kind != DaemonKind::kCompositor || x->finished);
    }
    if (all) {
      if (opt_.live) fmt::print(stderr, "metawall-launch: the wall's window was closed\n");
      enterPhase(Phase::kDone);
    }
    return;
  }
  if (isSetupFailure(status)) {
    fail(fmt::format("{} {}, a set-up error: its configuration is refused, and a restart would "
                     "fail the same way (not restarted); the end of {}:\n{}",
                     d.spec.name, d.last_exit, d.log.string(), logTail(d.log, 6)),
         kExitSetup);
    return;
  }
  const auto delay = restartDelay(d.restarts);
  if (!delay) {
    fail(fmt::format("{} failed for good: it {} after {} restart(s); the end of {}:\n{}",
                     d.spec.name, d.last_exit, d.restarts, d.log.string(), logTail(d.log)));
    return;
  }
  ++d.restarts;
  fmt::print(stderr, "metawall-launch: {} {}; restart {}/{} in {} ms (log {})\n", d.spec.name,
             d.last_exit, d.restarts, kMaxRestarts, delay->count(), d.log.string());
  supervisor_.restartLater(d, *delay);
}

void Launch::enterPhase(Phase phase) {
  phase_ = phase;
  phase_started_us_ = net::nowUs();
  switch (phase) {
    case Phase::kStated:
      queueStarts(DaemonKind::kStated);
      break;
    case Phase::kPackets:
      // A real-time trace starts with the frames (kRunning), and nothing waits at stated; a live
      // run has no frame-locked handheld.
      if (opt_.realtime || opt_.live) {
        enterPhase(Phase::kWall);
        return;
      }
      queueStarts(DaemonKind::kHandheld);
      packet_timer_->startPeriodic(milliseconds(100));
      break;
    case Phase::kWall:
      packet_timer_->stop();
      queueStarts(DaemonKind::kRenderer);
      queueStarts(DaemonKind::kCompositor);
      if (opt_.live) {
        queueStarts(DaemonKind::kWebd);
        queueStarts(DaemonKind::kHandheld);
      }
      break;
    case Phase::kRunning:
      run_started_us_ = net::nowUs();
      if (opt_.realtime) {
        // The trace's time 0 a moment ahead, time for the handheld to start; a restarted
        // handheld keeps it, so the trace stays on the same clock.
        trace_start_us_ = net::wallClockUs() + kRealtimeLeadUs;
        for (auto& d : supervisor_.daemons()) {
          if (d->spec.kind != DaemonKind::kHandheld) continue;
          d->spec.argv.insert(d->spec.argv.end(),
                              {"--start-at-us", std::to_string(trace_start_us_)});
        }
        queueStarts(DaemonKind::kHandheld);
      }
      if (opt_.live) {
        printLive();
      } else if (opt_.progress) {
        progress_timer_->startPeriodic(milliseconds(250));
      }
      break;
    case Phase::kDone:
      loop_.stop();
      return;
  }
  if (phase_ != Phase::kDone) {
    phase_timer_->start(milliseconds(static_cast<int64_t>(opt_.ready_timeout_s * 1000)));
  }
  checkPhase();
}

void Launch::checkPhase() {
  if (phase_ == Phase::kStated) {
    for (const auto& d : supervisor_.daemons()) {
      if (d->spec.kind == DaemonKind::kStated && !d->ready) return;
    }
    enterPhase(Phase::kPackets);
  } else if (phase_ == Phase::kWall) {
    for (const auto& d : supervisor_.daemons()) {
      if ((d->spec.kind == DaemonKind::kRenderer || d->spec.kind == DaemonKind::kCompositor ||
           d->spec.kind == DaemonKind::kWebd) &&
          !d->ready) {
        return;
      }
    }
    phase_timer_->stop();
    if (opt_.live) {
      fmt::print(
          "metawall-launch: {} renderers and {} compositor are up; live on {} ({}{}), "
          "Ctrl-C stops it\n",
          wall_.renderers_size(), wall_.compositors_size(), wall_.name(),
          wall::viewModeName(opt_.mode), opt_.overlay ? ", overlay on" : "");
    } else {
      fmt::print("metawall-launch: {} renderers and {} compositors are up; {} frames of {} ({})\n",
                 wall_.renderers_size(), wall_.compositors_size(), opt_.frames, wall_.name(),
                 wall::viewModeName(opt_.mode));
    }
    std::fflush(stdout);
    enterPhase(Phase::kRunning);
  }
}

// Waits until stated holds the first frames' packets (packets_needed_): every early frame finds
// its row pending there; the handheld keeps its window ahead of the frames from then on.
void Launch::pollPackets() {
  if (phase_ != Phase::kPackets) return;
  uint64_t accepted = 0;  // frame-locked packets pending at stated
  const state::QueryAuth as_tool{&*stream_key_, {v1::Hello::TOOL, 0}, wall_fingerprint_};
  // Why the last query failed, for the warning below: a refused handshake reads like silence.
  std::string query_error;
  if (auto client = state::QueryClient::connect(stated_query_, kPacketQueryTimeoutMs, as_tool)) {
    if (auto stats = client->stats()) {
      accepted = stats->pending_packets();
    } else {
      query_error = stats.error().message();
    }
  } else {
    query_error = client.error().message();
  }
  const double waited = static_cast<double>(net::nowUs() - phase_started_us_) / 1e6;
  if (accepted >= packets_needed_ || waited > kPacketWaitS) {
    if (accepted < packets_needed_) {
      fmt::print(
          stderr,
          "metawall-launch: stated holds only {} of {} handheld packets after {:.0f} s; "
          "starting anyway (see {}){}\n",
          accepted, packets_needed_, waited,
          (opt_.out_dir / (viewers_ > 1 ? "logs/handheld*.log" : "logs/handheld.log")).string(),
          query_error.empty() ? "" : "; the last query to stated failed: " + query_error);
    }
    enterPhase(Phase::kWall);
  }
}

void Launch::onTimeout() {
  if (phase_ == Phase::kRunning || phase_ == Phase::kDone || phase_ == Phase::kPackets) return;
  std::string who;
  for (const auto& d : supervisor_.daemons()) {
    const DaemonKind k = d->spec.kind;
    const bool due = phase_ == Phase::kStated
                         ? k == DaemonKind::kStated
                         : (k == DaemonKind::kRenderer || k == DaemonKind::kCompositor ||
                            k == DaemonKind::kWebd);
    if (due && !d->ready) {
      who += fmt::format("  {} did not say READY=1 ({}); the end of {}:\n{}", d->spec.name,
                         d->pid > 0 ? "still running" : d->last_exit, d->log.string(),
                         logTail(d->log));
    }
  }
  fail(fmt::format("not ready within {:.0f} s:\n{}", opt_.ready_timeout_s, who));
}

void Launch::fail(std::string message, int code) {
  if (result_ != kExitOk) return;
  result_ = code;
  failure_ = std::move(message);
  phase_ = Phase::kDone;
  loop_.stop();
}

void Launch::progressTick(bool final) {
  if (phase_ != Phase::kRunning && !final) return;
  if (run_started_us_ == 0) return;  // never got to the frames
  const size_t done = framesPresented(stats_files_[0]);
  const double secs = static_cast<double>(net::nowUs() - run_started_us_) / 1e6;
  const std::string text = progress_.update(done, opt_.frames, secs, final);
  if (!text.empty()) {
    fmt::print("{}", text);
    std::fflush(stdout);
  }
}

int Launch::finish(bool interrupted) {
  // stats.json from whatever was presented (also after a failure: it says how far it got).
  const MergedStats merged = mergeRunStats(wall_, geometry_, opt_.mode, stats_files_, path_frames_,
                                           trace_, trace_start_us_, /*frame_locked=*/!opt_.live);
  frames_presented_ = merged.frames.size();
  if (!writeStatsJson(opt_.out_dir, merged)) {
    if (result_ == kExitOk) result_ = kExitFailed;
  } else if (merged.frames.empty() || opt_.live) {
    // Nothing to draw (a run stopped before its first frame); a previous run's picture must not
    // pass for this one's.
    std::error_code ec;
    fs::remove(opt_.out_dir / "frames.png", ec);
  } else {
    plotFrames(opt_.out_dir);
  }
  if (result_ != kExitOk) return result_;
  if (opt_.live) {
    fmt::print("metawall-launch: wrote {}: stats.json, thumbnail.png, logs/\n",
               opt_.out_dir.string());
    return result_;
  }
  if (!opt_.images) {
    fmt::print("metawall-launch: wrote {}: stats.json, logs/ (no images: --no-images)\n",
               opt_.out_dir.string());
    return result_;
  }
  // An interrupted run has the frames every compositor presented; the few still under way when
  // it stopped lack some compositor's tiles and are left out, not counted as failures.
  const std::vector<uint64_t> frames =
      interrupted ? framesEveryCompositorReported(merged.json,
                                                  static_cast<size_t>(wall_.compositors_size()))
                  : merged.frames;
  frames_whole_ = frames.size();
  const uint64_t expected = interrupted ? frames.size() : opt_.frames;
  if (!writeWallFramesAndMovie(opt_.out_dir, geometry_, frames, expected, opt_.movie, opt_.fps)) {
    result_ = kExitFailed;
  }
  return result_;
}

void Launch::printLive() {
  if (opt_.web) {
    // The port webd bound (its READY=1 came after its port file), on its listen host or, for a
    // wildcard, this machine's address that a phone on the same network reaches.
    const fs::path ports = setup_.webd_port_file;
    std::ifstream in(ports);
    std::stringstream text;
    text << in.rdbuf();
    auto port = webdPortFromFile(text.str());
    core::Result<std::string> base =
        port ? webBaseUrl(wall_.web().listen(), *port, firstNonLoopbackIpv4())
             : core::Result<std::string>(port.error());
    core::Result<std::string> paired =
        base ? runTool({(opt_.bin_dir / "metawall-ctl").string(), "pair", "--wall",
                        setup_.wall_copy.string(), "--stream-key", setup_.stream_key.string(),
                        "--url", *base, "--png", setup_.pair_png.string(), "--png-scale", "4"},
                       opt_.out_dir / "logs" / "ctl-pair.log", kPairTimeoutMs)
             : core::Result<std::string>(base.error().context(ports.string()));
    if (paired) {
      fmt::print("{}", *paired);
      if (!paired->empty() && paired->back() != '\n') fmt::print("\n");
    } else {
      fmt::print(stderr,
                 "metawall-launch: warning: no web handheld page to show: {}; the wall runs on "
                 "(metawall-ctl pair prints the page's address)\n",
                 paired.error().message());
    }
  }
  fmt::print("state: metawall-ctl --query {} state\n", stated_query_);
  std::fflush(stdout);
}

int Launch::run() {
  tty_ = ::isatty(STDOUT_FILENO) == 1;
  progress_ = ProgressBar(tty_);
  phase_timer_ = std::make_unique<net::Timer>(loop_, [this] { onTimeout(); });
  packet_timer_ = std::make_unique<net::Timer>(loop_, [this] { pollPackets(); });
  progress_timer_ = std::make_unique<net::Timer>(loop_, [this] { progressTick(); });
  start_timer_ = std::make_unique<net::Timer>(loop_, [this] { startPending(); });
  follower_timer_ = std::make_unique<net::Timer>(loop_, [this] {
    // The master is done; a compositor that missed the last frame (it was away) would wait for
    // it forever: the run is over without it.
    for (const auto& d : supervisor_.daemons()) {
      if (d->spec.kind == DaemonKind::kCompositor && !d->finished) {
        fmt::print(stderr,
                   "metawall-launch: {} did not finish {:.0f} s after the master; "
                   "stopping it\n",
                   d->spec.name, kFollowerGraceS);
      }
    }
    enterPhase(Phase::kDone);
  });
  // From before the checks on: a signal that comes while they run ends the run once the loop
  // starts, before any daemon does.
  signals_ = std::make_unique<net::SignalHandler>(
      loop_, std::initializer_list<int>{SIGINT, SIGTERM, SIGCHLD}, [this](int signo) {
        if (signo == SIGCHLD) {
          onChild();
        } else {
          onSignal(signo);
        }
      });
  if (auto s = setUp(); !s) {
    fmt::print(stderr, "metawall-launch: {}\n", s.error().message());
    return kExitSetup;
  }
  fmt::print(
      "metawall-launch: wall {} ({} x {} tiles of {} x {}), {} renderers, {} compositors, "
      "logs in {}\n",
      wall_.name(), geometry_.columns, geometry_.rows, geometry_.tile_width_px,
      geometry_.tile_height_px, wall_.renderers_size(), wall_.compositors_size(),
      (opt_.out_dir / "logs").string());
  std::fflush(stdout);
  loop_.post([this] {
    if (phase_ != Phase::kDone) enterPhase(Phase::kStated);
  });
  loop_.run();
  if (opt_.progress && !opt_.live && run_started_us_ != 0) {
    progressTick(/*final=*/true);
    if (tty_) fmt::print("\n");
  }
  phase_ = Phase::kDone;
  pending_starts_.clear();
  // The notify socket is read while they stop: a daemon that says STOPPING=1 on its way out
  // must not wait on a full socket queue until SIGKILL.
  supervisor_.stopAll(opt_.grace_s, [this] { notify_->drain(); });
  // From here a second signal ends the launcher at once (the default disposition), without the
  // outputs.
  signals_.reset();
  const bool interrupted = signal_ != 0 && result_ == kExitOk;
  if (!failure_.empty()) fmt::print(stderr, "metawall-launch: {}\n", failure_);
  if (interrupted) {
    fmt::print(stderr, "metawall-launch: writing the outputs of the frames made so far\n");
  }
  int code = finish(interrupted);
  if (interrupted && code == kExitOk) code = interruptedExitCode(signal_);
  const std::string summary = runSummary(opt_.out_dir);
  if (interrupted && opt_.live) {
    fmt::print("metawall-launch: live run stopped by {} after {} frames{}{}\n",
               signal_ == SIGINT ? "SIGINT" : "SIGTERM", frames_presented_,
               frames_presented_ > 0 && !summary.empty() ? ": " : "",
               frames_presented_ > 0 ? summary : "");
  } else if (interrupted) {
    // How far it got; the summary of no frames would be a row of zeros.
    const std::string whole =
        opt_.images && frames_presented_ > 0
            ? fmt::format(" ({} presented by every compositor, in wall/)", frames_whole_)
            : "";
    const bool summed = frames_presented_ > 0 && !summary.empty();
    fmt::print("metawall-launch: interrupted by {} after {} of {} frames{}{}{}\n",
               signal_ == SIGINT ? "SIGINT" : "SIGTERM", frames_presented_, opt_.frames, whole,
               summed ? ": " : "", summed ? summary : "");
  } else if (!summary.empty()) {
    fmt::print("metawall-launch: {}\n", summary);
  }
  return code;
}

}  // namespace

int run(const LaunchOptions& options) {
  Launch launch(options);
  return launch.run();
}

}  // namespace metawall::launch

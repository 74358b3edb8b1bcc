#include "metawall/launch/launcher.h"

#include <event2/event.h>
#include <fcntl.h>
#include <spawn.h>
#include <sys/prctl.h>
#include <sys/socket.h>
#include <sys/stat.h>
#include <sys/types.h>
#include <sys/un.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <chrono>
#include <csignal>
#include <cstdio>
#include <cstring>
#include <fstream>
#include <functional>
#include <map>
#include <memory>
#include <optional>
#include <sstream>
#include <thread>
#include <vector>

#include <fmt/format.h>

#include "metawall/core/wall_file.h"
#include "metawall/launch/loopback_wall.h"
#include "metawall/launch/stats_merge.h"
#include "metawall/net/event_loop.h"
#include "metawall/scanout/movie_writer.h"
#include "metawall/scanout/png_io.h"
#include "metawall/scanout/stitched_wall_sink.h"
#include "metawall/state/packet_codec.h"
#include "metawall/state/query_client.h"
#include "metawall/wall/from_wall_file.h"

extern char** environ;

namespace metawall::launch {
namespace {

namespace fs = std::filesystem;
using std::chrono::milliseconds;

constexpr uint64_t kDefaultOrbitFrames = 120;
// An orbit run starts once stated holds this many frame-locked packets (or one per frame of a
// shorter run); the handheld stays far ahead of the frames after that (it sends hundreds a
// second even on a loaded machine, frames come at tens), and stated keeps 4096 per device.
constexpr uint64_t kPacketsAhead = 240;
// Frame-locked packets a second: far above any frame rate here, so that every row is pending at
// stated long before its frame (stated keeps 4096 per device, and allows 10,000/s per source).
constexpr int kHandheldRate = 1000;
// How long the run waits for stated to accept a packet per frame before starting anyway.
constexpr double kPacketWaitS = 30;
// After the master presented the last frame, the other compositors get this long to follow.
constexpr double kFollowerGraceS = 15;

enum class Kind { kStated, kRenderer, kCompositor, kHandheld };

struct Daemon {
  std::string name;  // "renderd-3": its log is logs/<name>.log
  Kind kind = Kind::kStated;
  uint32_t id = 0;
  std::vector<std::string> argv;
  pid_t pid = -1;
  bool ready = false;
  bool finished = false;  // a compositor that presented its last frame and exited 0
  int restarts = 0;
  int starts = 0;
  std::string last_exit;
  std::unique_ptr<net::Timer> restart_timer;
  fs::path log;
};

std::string describeStatus(int status) {
  if (WIFEXITED(status)) return fmt::format("exited with status {}", WEXITSTATUS(status));
  if (WIFSIGNALED(status)) {
    return fmt::format("was killed by signal {} ({})", WTERMSIG(status),
                       strsignal(WTERMSIG(status)));
  }
  return fmt::format("ended with wait status {}", status);
}

// The last `n` lines of a log file, indented, for an error message.
std::string logTail(const fs::path& path, size_t n = 15) {
  std::ifstream in(path);
  std::vector<std::string> lines;
  std::string line;
  while (std::getline(in, line)) lines.push_back(line);
  std::string out;
  const size_t from = lines.size() > n ? lines.size() - n : 0;
  for (size_t i = from; i < lines.size(); ++i) out += "    " + lines[i] + "\n";
  if (out.empty()) out = "    (empty)\n";
  return out;
}

std::vector<std::string> readLines(const fs::path& path) {
  std::vector<std::string> lines;
  std::ifstream in(path);
  std::string line;
  while (std::getline(in, line)) lines.push_back(line);
  return lines;
}

size_t countLines(const fs::path& path) {
  std::ifstream in(path, std::ios::binary);
  size_t n = 0;
  char buf[65536];
  while (in.read(buf, sizeof(buf)) || in.gcount() > 0) {
    n += static_cast<size_t>(std::count(buf, buf + in.gcount(), '\n'));
    if (!in) break;
  }
  return n;
}

// Rows of a gaze script: lines after the header that are not blank or comments.
core::Result<uint64_t> scriptRows(const fs::path& path) {
  std::ifstream in(path);
  if (!in) return core::Error(fmt::format("{}: cannot open the gaze script", path.string()));
  std::string line;
  uint64_t rows = 0;
  bool header = true;
  while (std::getline(in, line)) {
    if (line.find_first_not_of(" \t\r") == std::string::npos || line[0] == '#') continue;
    if (header) {
      header = false;
      if (line.find("gaze_x") == std::string::npos) {
        return core::Error(fmt::format("{}: the first line must be the CSV header (t_s,gaze_x,...)",
                                       path.string()));
      }
      continue;
    }
    ++rows;
  }
  if (rows == 0) return core::Error(fmt::format("{}: the gaze script has no rows", path.string()));
  return rows;
}

fs::path selfDir() {
  std::error_code ec;
  auto exe = fs::read_symlink("/proc/self/exe", ec);
  return ec ? fs::path(".") : exe.parent_path();
}

// Our NOTIFY_SOCKET: an abstract unix datagram socket with SO_PASSCRED, so the kernel stamps
// every notification with the sender's pid (as systemd's own socket does).
class NotifySocket {
 public:
  static core::Result<std::unique_ptr<NotifySocket>> open(
      net::EventLoop& loop, std::function<void(pid_t, const std::string&)> on_message) {
    auto s = std::unique_ptr<NotifySocket>(new NotifySocket(std::move(on_message)));
    s->fd_ = ::socket(AF_UNIX, SOCK_DGRAM | SOCK_CLOEXEC | SOCK_NONBLOCK, 0);
    if (s->fd_ < 0) return core::Error(fmt::format("notify socket: {}", std::strerror(errno)));
    const int one = 1;
    if (::setsockopt(s->fd_, SOL_SOCKET, SO_PASSCRED, &one, sizeof(one)) != 0) {
      return core::Error(fmt::format("notify socket: SO_PASSCRED: {}", std::strerror(errno)));
    }
    static int counter = 0;
    s->name_ = fmt::format("metawall-launch-{}-{}", getpid(), counter++);
    sockaddr_un addr{};
    addr.sun_family = AF_UNIX;
    std::memcpy(addr.sun_path + 1, s->name_.data(), s->name_.size());
    const auto len = static_cast<socklen_t>(offsetof(sockaddr_un, sun_path) + 1 + s->name_.size());
    if (::bind(s->fd_, reinterpret_cast<sockaddr*>(&addr), len) != 0) {
      return core::Error(
          fmt::format("notify socket @{}: bind: {}", s->name_, std::strerror(errno)));
    }
    s->event_ =
        event_new(loop.base(), s->fd_, EV_READ | EV_PERSIST, &NotifySocket::onReadable, s.get());
    if (s->event_ == nullptr || event_add(s->event_, nullptr) != 0) {
      return core::Error("notify socket: cannot watch it on the loop");
    }
    return s;
  }
  ~NotifySocket() {
    if (event_ != nullptr) event_free(event_);
    if (fd_ >= 0) ::close(fd_);
  }
  // The value of NOTIFY_SOCKET ("@" = the abstract namespace, sd_notify(3)).
  std::string address() const { return "@" + name_; }

 private:
  explicit NotifySocket(std::function<void(pid_t, const std::string&)> on_message)
      : on_message_(std::move(on_message)) {}
  static void onReadable(int, short, void* self) {
    auto* s = static_cast<NotifySocket*>(self);
    while (true) {
      char buf[4096];
      alignas(cmsghdr) char control[CMSG_SPACE(sizeof(ucred))];
      iovec iov{buf, sizeof(buf)};
      msghdr msg{};
      msg.msg_iov = &iov;
      msg.msg_iovlen = 1;
      msg.msg_control = control;
      msg.msg_controllen = sizeof(control);
      const ssize_t n = ::recvmsg(s->fd_, &msg, MSG_DONTWAIT);
      if (n < 0) return;  // EAGAIN: drained
      pid_t pid = 0;
      for (cmsghdr* c = CMSG_FIRSTHDR(&msg); c != nullptr; c = CMSG_NXTHDR(&msg, c)) {
        if (c->cmsg_level == SOL_SOCKET && c->cmsg_type == SCM_CREDENTIALS) {
          ucred cred{};
          std::memcpy(&cred, CMSG_DATA(c), sizeof(cred));
          pid = cred.pid;
        }
      }
      s->on_message_(pid, std::string(buf, static_cast<size_t>(n)));
    }
  }

  int fd_ = -1;
  std::string name_;
  event* event_ = nullptr;
  std::function<void(pid_t, const std::string&)> on_message_;
};

class Launch {
 public:
  explicit Launch(const LaunchOptions& o) : opt_(o) {}
  int run();

 private:
  enum class Phase { kStated, kPackets, kWall, kRunning, kDone };

  core::Status setUp();
  void addDaemons();
  core::Status start(Daemon& d);
  void onNotify(pid_t pid, const std::string& message);
  void onChild();
  void onExit(Daemon& d, int status);
  void enterPhase(Phase phase);
  void checkPhase();
  void pollPackets();
  void onTimeout();
  void fail(std::string message);
  void progressTick(bool final = false);
  void stopAll();
  int finish();
  Daemon* byPid(pid_t pid);
  // Reaps every child that has exited, without blocking; each of ours gets pid -1 and is passed
  // to `on_exit` with its wait status.
  void reapExited(const std::function<void(Daemon&, int status)>& on_exit);

  LaunchOptions opt_;
  v1::WallFile wall_;
  wall::WallGeometry geometry_;
  fs::path wall_copy_;
  fs::path gaze_script_;
  std::string handheld_key_;
  uint32_t handheld_device_ = 1;
  uint64_t packets_needed_ = 0;  // frame-locked packets stated must hold before frame 1
  std::string stated_query_;
  std::string stated_udp_;
  std::vector<std::string> child_env_;
  std::map<uint32_t, std::vector<fs::path>> stats_files_;  // compositor -> one per start

  net::EventLoop loop_;
  std::vector<std::unique_ptr<Daemon>> daemons_;
  std::unique_ptr<NotifySocket> notify_;
  std::unique_ptr<net::SignalHandler> signals_;
  std::unique_ptr<net::Timer> phase_timer_;
  std::unique_ptr<net::Timer> packet_timer_;
  std::unique_ptr<net::Timer> progress_timer_;
  std::unique_ptr<net::Timer> follower_timer_;
  Phase phase_ = Phase::kStated;
  int64_t phase_started_us_ = 0;
  int64_t run_started_us_ = 0;
  int result_ = kExitOk;
  std::string failure_;
  bool tty_ = false;
  size_t last_progress_ = 0;
  int last_decile_ = -1;
};

core::Status Launch::setUp() {
  auto loaded = core::loadWallFile(opt_.wall_path.string());
  if (!loaded) return loaded.error();
  if (opt_.mode != "foveated" && opt_.mode != "fullres") {
    return core::Error(fmt::format("--mode {}: must be foveated or fullres", opt_.mode));
  }
  if (!fs::exists(opt_.dataset_dir / "manifest.textproto")) {
    return core::Error(
        fmt::format("--dataset {}: no manifest.textproto (make one with "
                    "metawall-prep --wall {} --out {} --synthetic skeleton "
                    "--triangles 300000)",
                    opt_.dataset_dir.string(), opt_.wall_path.string(), opt_.dataset_dir.string()));
  }
  if (opt_.bin_dir.empty()) opt_.bin_dir = selfDir();
  for (const char* b :
       {"metawall-stated", "metawall-renderd", "metawall-compositord", "metawall-handheld"}) {
    if (::access((opt_.bin_dir / b).c_str(), X_OK) != 0) {
      return core::Error(fmt::format("{} is missing (build it: cmake --build build)",
                                     (opt_.bin_dir / b).string()));
    }
  }
  if (opt_.gaze != "orbit") {
    gaze_script_ = fs::absolute(opt_.gaze);
    auto rows = scriptRows(gaze_script_);
    if (!rows) return rows.error().context("--gaze");
    if (opt_.frames == 0) opt_.frames = *rows;
    packets_needed_ = std::min(*rows, opt_.frames);
  } else {
    if (opt_.frames == 0) opt_.frames = kDefaultOrbitFrames;
    packets_needed_ = std::min(opt_.frames, kPacketsAhead);
  }

  std::error_code ec;
  fs::create_directories(opt_.out_dir, ec);
  if (ec) return core::Error(fmt::format("--out {}: {}", opt_.out_dir.string(), ec.message()));
  // A previous run's frames would mix with this one's.
  for (const char* sub : {"tiles", "wall", "stats", "logs"}) fs::remove_all(opt_.out_dir / sub, ec);
  fs::remove(opt_.out_dir / "stats.json", ec);
  fs::remove(opt_.out_dir / "wall.mp4", ec);
  for (const char* sub : {"stats", "logs"}) {
    fs::create_directories(opt_.out_dir / sub, ec);
    if (ec) return core::Error(fmt::format("{}: {}", (opt_.out_dir / sub).string(), ec.message()));
  }

  auto ports = pickLoopbackPorts(*loaded);
  if (!ports) return ports.error();
  wall_ = loopbackWall(*loaded, *ports, fs::absolute(opt_.wall_path).parent_path());
  wall_copy_ = fs::absolute(opt_.out_dir / "wall.textproto");
  if (auto s = writeWallFile(wall_, wall_copy_); !s) return s;
  // Read back the copy as the daemons will: it must load, and its checks are theirs.
  auto copy = core::loadWallFile(wall_copy_.string());
  if (!copy) return copy.error().context("the wall copy");
  wall_ = std::move(*copy);
  geometry_ = wall::geometryOf(wall_);
  stated_query_ = wall_.stated().query();
  stated_udp_ = wall_.stated().udp();

  if (!wall_.keys_file().empty()) {
    // A signed wall: the handheld signs with the first device of the keys file.
    auto keys = state::loadKeysFile(wall_.keys_file());
    if (!keys) return keys.error().context("keys_file");
    if (keys->empty()) return core::Error(fmt::format("{}: no device keys", wall_.keys_file()));
    handheld_device_ = keys->begin()->first;
    handheld_key_ = wall_.keys_file();
  }

  // The children's environment: ours, with our NOTIFY_SOCKET and without a watchdog of ours.
  for (char** e = environ; *e != nullptr; ++e) {
    const std::string_view v(*e);
    if (v.starts_with("NOTIFY_SOCKET=") || v.starts_with("WATCHDOG_USEC=") ||
        v.starts_with("WATCHDOG_PID=") || v.starts_with("LISTEN_")) {
      continue;
    }
    child_env_.emplace_back(v);
  }
  auto n = NotifySocket::open(loop_, [this](pid_t pid, const std::string& m) { onNotify(pid, m); });
  if (!n) return n.error();
  notify_ = std::move(*n);
  child_env_.push_back("NOTIFY_SOCKET=" + notify_->address());
  addDaemons();
  return {};
}

void Launch::addDaemons() {
  const std::string bin = opt_.bin_dir.string();
  const std::string wall = wall_copy_.string();
  const std::string dataset = fs::absolute(opt_.dataset_dir).string();
  auto add = [&](std::string name, Kind kind, uint32_t id, std::vector<std::string> argv) {
    auto d = std::make_unique<Daemon>();
    d->name = std::move(name);
    d->kind = kind;
    d->id = id;
    d->argv = std::move(argv);
    d->log = opt_.out_dir / "logs" / (d->name + ".log");
    daemons_.push_back(std::move(d));
  };
  add("stated", Kind::kStated, 0, {bin + "/metawall-stated", "--wall", wall});
  for (const auto& r : wall_.renderers()) {
    add(fmt::format("renderd-{}", r.id()), Kind::kRenderer, r.id(),
        {bin + "/metawall-renderd", "--wall", wall, "--id", std::to_string(r.id()), "--dataset",
         dataset, "--mode", opt_.mode});
  }
  for (const auto& c : wall_.compositors()) {
    // --stats is filled in per start (a restart must not truncate the earlier lines).
    add(fmt::format("compositord-{}", c.id()), Kind::kCompositor, c.id(),
        {bin + "/metawall-compositord", "--wall", wall, "--id", std::to_string(c.id()), "--frames",
         std::to_string(opt_.frames), "--mode", opt_.mode, "--start-wait-ms",
         std::to_string(static_cast<int>(opt_.ready_timeout_s * 1000)), "--fps",
         std::to_string(opt_.fps)});
    if (opt_.images) {
      auto& argv = daemons_.back()->argv;
      argv.push_back("--out");
      argv.push_back("png:" + fs::absolute(opt_.out_dir).string());
    }
  }
  std::vector<std::string> hh = {bin + "/metawall-handheld",
                                 "--server",
                                 stated_udp_,
                                 "--device",
                                 std::to_string(handheld_device_),
                                 "--rate",
                                 std::to_string(kHandheldRate),
                                 "--frame-locked",
                                 "--wall",
                                 wall};
  if (!handheld_key_.empty()) {
    hh.push_back("--key");
    hh.push_back(handheld_key_);
  }
  if (gaze_script_.empty()) {
    hh.insert(hh.end(), {"--orbit", "--frames", std::to_string(opt_.frames), "--orbit-stride",
                         std::to_string(opt_.orbit_stride)});
  } else {
    hh.insert(hh.end(), {"--script", gaze_script_.string()});
  }
  for (auto& d : daemons_) {
    if (!opt_.cull && d->kind == Kind::kRenderer) d->argv.push_back("--no-cull");
    if (!opt_.lod.empty() && d->kind == Kind::kRenderer) {
      d->argv.insert(d->argv.end(), {"--lod", opt_.lod});
    }
    if (opt_.target_ms && d->kind == Kind::kCompositor && d->id == 0) {
      d->argv.insert(d->argv.end(), {"--target-ms", fmt::format("{}", *opt_.target_ms)});
    }
  }
  if (opt_.deadline_ms > 0) {
    for (auto& d : daemons_) {
      if (d->kind == Kind::kCompositor) {
        d->argv.insert(d->argv.end(), {"--deadline-ms", std::to_string(opt_.deadline_ms)});
      }
    }
  }
  add("handheld", Kind::kHandheld, 0, std::move(hh));
}

core::Status Launch::start(Daemon& d) {
  std::vector<std::string> argv = d.argv;
  if (d.kind == Kind::kCompositor) {
    const auto path = fs::absolute(
        opt_.out_dir / "stats" /
        (d.starts == 0 ? fmt::format("compositor-{}.jsonl", d.id)
                       : fmt::format("compositor-{}.restart{}.jsonl", d.id, d.starts)));
    stats_files_[d.id].push_back(path);
    argv.push_back("--stats");
    argv.push_back(path.string());
  }
  const int log_fd = ::open(d.log.c_str(), O_WRONLY | O_CREAT | O_APPEND | O_CLOEXEC, 0644);
  if (log_fd < 0) return core::Error(fmt::format("{}: {}", d.log.string(), std::strerror(errno)));
  {
    const std::string banner = fmt::format("==== metawall-launch: start {} of {}: {}\n",
                                           d.starts + 1, d.name, fmt::join(argv, " "));
    [[maybe_unused]] auto w = ::write(log_fd, banner.data(), banner.size());
  }
  const int null_fd = ::open("/dev/null", O_RDONLY | O_CLOEXEC);
  // Everything the child needs is built before fork: after it only async-signal-safe calls.
  std::vector<char*> cargv, cenv;
  for (auto& a : argv) cargv.push_back(a.data());
  cargv.push_back(nullptr);
  for (auto& e : child_env_) cenv.push_back(e.data());
  cenv.push_back(nullptr);
  const pid_t parent = getpid();
  const pid_t pid = ::fork();
  if (pid < 0) {
    ::close(log_fd);
    if (null_fd >= 0) ::close(null_fd);
    return core::Error(fmt::format("fork for {}: {}", d.name, std::strerror(errno)));
  }
  if (pid == 0) {
    ::setpgid(0, 0);
    ::prctl(PR_SET_PDEATHSIG, SIGTERM);
    if (::getppid() != parent) _exit(127);  // the launcher is already gone
    ::signal(SIGPIPE, SIG_DFL);             // ignored dispositions survive exec
    sigset_t none;
    sigemptyset(&none);
    ::sigprocmask(SIG_SETMASK, &none, nullptr);
    if (null_fd >= 0) ::dup2(null_fd, 0);
    ::dup2(log_fd, 1);
    ::dup2(log_fd, 2);
    ::execve(cargv[0], cargv.data(), cenv.data());
    const char msg[] = "metawall-launch: execve failed\n";
    [[maybe_unused]] auto w = ::write(2, msg, sizeof(msg) - 1);
    _exit(127);
  }
  ::close(log_fd);
  if (null_fd >= 0) ::close(null_fd);
  ::setpgid(pid, pid);  // also from here, so that it holds before either side goes on
  d.pid = pid;
  d.ready = false;
  ++d.starts;
  return {};
}

Daemon* Launch::byPid(pid_t pid) {
  for (auto& d : daemons_) {
    if (d->pid == pid) return d.get();
  }
  return nullptr;
}

void Launch::onNotify(pid_t pid, const std::string& message) {
  Daemon* d = byPid(pid);
  if (d == nullptr) return;  // a grandchild, or one already reaped
  std::istringstream lines(message);
  std::string line;
  while (std::getline(lines, line)) {
    if (line == "READY=1" && !d->ready) {
      d->ready = true;
      if (d->starts > 1) fmt::print(stderr, "metawall-launch: {} is back (READY=1)\n", d->name);
    }
  }
  checkPhase();
}

void Launch::reapExited(const std::function<void(Daemon&, int status)>& on_exit) {
  while (true) {
    int status = 0;
    const pid_t pid = ::waitpid(-1, &status, WNOHANG);
    if (pid <= 0) return;
    if (Daemon* d = byPid(pid)) {
      d->pid = -1;
      on_exit(*d, status);
    }
  }
}

void Launch::onChild() {
  reapExited([this](Daemon& d, int status) { onExit(d, status); });
}

void Launch::onExit(Daemon& d, int status) {
  d.last_exit = describeStatus(status);
  if (phase_ == Phase::kDone) return;
  if (d.kind == Kind::kCompositor && WIFEXITED(status) && WEXITSTATUS(status) == 0 &&
      phase_ == Phase::kRunning) {
    d.finished = true;
    if (d.id == 0 && !follower_timer_->active()) {
      follower_timer_->start(milliseconds(static_cast<int64_t>(kFollowerGraceS * 1000)));
    }
    bool all = true;
    for (const auto& x : daemons_) all = all && (x->kind != Kind::kCompositor || x->finished);
    if (all) enterPhase(Phase::kDone);
    return;
  }
  if (d.restarts >= kMaxRestarts) {
    fail(fmt::format("{} failed for good: it {} after {} restart(s); the end of {}:\n{}", d.name,
                     d.last_exit, d.restarts, d.log.string(), logTail(d.log)));
    return;
  }
  const auto delay = milliseconds(500 << d.restarts);
  ++d.restarts;
  fmt::print(stderr, "metawall-launch: {} {}; restart {}/{} in {} ms (log {})\n", d.name,
             d.last_exit, d.restarts, kMaxRestarts, delay.count(), d.log.string());
  if (!d.restart_timer) {
    Daemon* p = &d;
    d.restart_timer = std::make_unique<net::Timer>(loop_, [this, p] {
      if (phase_ == Phase::kDone) return;
      if (auto s = start(*p); !s) fail(s.error().message());
    });
  }
  d.restart_timer->start(delay);
}

void Launch::enterPhase(Phase phase) {
  phase_ = phase;
  phase_started_us_ = net::nowUs();
  auto startKind = [&](Kind k) {
    for (auto& d : daemons_) {
      if (d->kind != k || result_ != kExitOk) continue;
      if (auto s = start(*d); !s) {
        fail(s.error().message());
        return;
      }
    }
  };
  switch (phase) {
    case Phase::kStated:
      startKind(Kind::kStated);
      break;
    case Phase::kPackets:
      startKind(Kind::kHandheld);
      packet_timer_->startPeriodic(milliseconds(100));
      break;
    case Phase::kWall:
      packet_timer_->stop();
      startKind(Kind::kRenderer);
      startKind(Kind::kCompositor);
      break;
    case Phase::kRunning:
      run_started_us_ = net::nowUs();
      if (opt_.progress) progress_timer_->startPeriodic(milliseconds(250));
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
    for (auto& d : daemons_) {
      if (d->kind == Kind::kStated && !d->ready) return;
    }
    enterPhase(Phase::kPackets);
  } else if (phase_ == Phase::kWall) {
    for (auto& d : daemons_) {
      if ((d->kind == Kind::kRenderer || d->kind == Kind::kCompositor) && !d->ready) return;
    }
    phase_timer_->stop();
    fmt::print("metawall-launch: {} renderers and {} compositors are up; {} frames of {} ({})\n",
               wall_.renderers_size(), wall_.compositors_size(), opt_.frames, wall_.name(),
               opt_.mode);
    std::fflush(stdout);
    enterPhase(Phase::kRunning);
  }
}

// Waits until stated has accepted one packet per frame: every frame's row is pending there.
void Launch::pollPackets() {
  if (phase_ != Phase::kPackets) return;
  uint64_t accepted = 0;
  if (auto client = state::QueryClient::connect(stated_query_, 500)) {
    if (auto stats = client->stats()) accepted = stats->packets_accepted();
  }
  const double waited = static_cast<double>(net::nowUs() - phase_started_us_) / 1e6;
  if (accepted >= packets_needed_ || waited > kPacketWaitS) {
    if (accepted < packets_needed_) {
      fmt::print(stderr,
                 "metawall-launch: stated accepted only {} of {} handheld packets in {:.0f} s; "
                 "starting anyway (see {})\n",
                 accepted, packets_needed_, waited, (opt_.out_dir / "logs/handheld.log").string());
    }
    enterPhase(Phase::kWall);
  }
}

void Launch::onTimeout() {
  if (phase_ == Phase::kRunning || phase_ == Phase::kDone || phase_ == Phase::kPackets) return;
  std::string who;
  for (auto& d : daemons_) {
    const bool due = phase_ == Phase::kStated
                         ? d->kind == Kind::kStated
                         : (d->kind == Kind::kRenderer || d->kind == Kind::kCompositor);
    if (due && !d->ready) {
      who += fmt::format("  {} did not say READY=1 ({}); the end of {}:\n{}", d->name,
                         d->pid > 0 ? "still running" : d->last_exit, d->log.string(),
                         logTail(d->log));
    }
  }
  fail(fmt::format("not ready within {:.0f} s:\n{}", opt_.ready_timeout_s, who));
}

void Launch::fail(std::string message) {
  if (result_ != kExitOk) return;
  result_ = kExitFailed;
  failure_ = std::move(message);
  phase_ = Phase::kDone;
  loop_.stop();
}

void Launch::progressTick(bool final) {
  if (phase_ != Phase::kRunning && !final) return;
  if (run_started_us_ == 0) return;  // never got to the frames
  const auto& files = stats_files_[0];
  size_t done = 0;
  for (const auto& f : files) done = std::max(done, countLines(f));
  done = std::min<size_t>(done, opt_.frames);
  const double secs = static_cast<double>(net::nowUs() - run_started_us_) / 1e6;
  const double fps = secs > 0 ? static_cast<double>(done) / secs : 0;
  if (tty_) {
    if (done == last_progress_ && done != 0 && !final) return;
    constexpr int kWidth = 40;
    const int fill = static_cast<int>(kWidth * done / std::max<uint64_t>(opt_.frames, 1));
    fmt::print("\r  frames [{}{}] {}/{}  {:.1f} fps ", std::string(fill, '#'),
               std::string(kWidth - fill, '.'), done, opt_.frames, fps);
    std::fflush(stdout);
  } else {
    const int decile = static_cast<int>(10 * done / std::max<uint64_t>(opt_.frames, 1));
    if (decile != last_decile_) {
      fmt::print("  frames {}/{} ({:.1f} fps)\n", done, opt_.frames, fps);
      std::fflush(stdout);
      last_decile_ = decile;
    }
  }
  last_progress_ = done;
}

void Launch::stopAll() {
  auto alive = [&] {
    size_t n = 0;
    for (auto& d : daemons_) n += d->pid > 0 ? 1 : 0;
    return n;
  };
  for (auto& d : daemons_) {
    if (d->pid > 0) ::kill(d->pid, SIGTERM);
  }
  const auto reap = [&] {
    reapExited([](Daemon& d, int status) { d.last_exit = describeStatus(status); });
  };
  const auto deadline =
      std::chrono::steady_clock::now() + milliseconds(static_cast<int64_t>(opt_.grace_s * 1000));
  while (alive() > 0 && std::chrono::steady_clock::now() < deadline) {
    reap();
    if (alive() > 0) std::this_thread::sleep_for(milliseconds(20));
  }
  for (auto& d : daemons_) {
    if (d->pid > 0) {
      fmt::print(stderr, "metawall-launch: {} did not stop within {:.0f} s of SIGTERM: SIGKILL\n",
                 d->name, opt_.grace_s);
      ::kill(d->pid, SIGKILL);
      // Its whole process group: anything it started.
      ::kill(-d->pid, SIGKILL);
    }
  }
  while (alive() > 0) {
    int status = 0;
    const pid_t pid = ::waitpid(-1, &status, 0);
    if (pid < 0) break;
    if (Daemon* d = byPid(pid)) d->pid = -1;
  }
}

// DIR/frames.png from DIR/stats.json by tools/launch/plot_frames.py: copied next to this program
// by the build, else the source tree's. A picture of the run, not part of its result: without
// python3 or matplotlib the run goes on with a warning (the script's words in
// logs/plot_frames.log).
void plotFrames(const fs::path& out_dir) {
  std::error_code ec;
  fs::path script = selfDir() / "plot_frames.py";
  if (!fs::exists(script, ec)) script = METAWALL_PLOT_FRAMES_SOURCE;
  const fs::path png = out_dir / "frames.png", log = out_dir / "logs" / "plot_frames.log";
  fs::remove(png, ec);  // a previous run's picture would pass for this one's
  std::vector<std::string> args = {"python3", script.string(), "--out", png.string(),
                                   (out_dir / "stats.json").string()};
  std::vector<char*> argv;
  for (auto& a : args) argv.push_back(a.data());
  argv.push_back(nullptr);
  posix_spawn_file_actions_t files;
  posix_spawn_file_actions_init(&files);
  posix_spawn_file_actions_addopen(&files, 0, "/dev/null", O_RDONLY, 0);
  posix_spawn_file_actions_addopen(&files, 1, log.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
  posix_spawn_file_actions_adddup2(&files, 1, 2);
  posix_spawnattr_t attr;
  posix_spawnattr_init(&attr);
  sigset_t none, sigpipe;
  sigemptyset(&none);
  sigemptyset(&sigpipe);
  sigaddset(&sigpipe, SIGPIPE);  // ignored dispositions survive exec
  posix_spawnattr_setsigmask(&attr, &none);
  posix_spawnattr_setsigdefault(&attr, &sigpipe);
  posix_spawnattr_setflags(&attr, POSIX_SPAWN_SETSIGMASK | POSIX_SPAWN_SETSIGDEF);
  pid_t pid = -1;
  const int rc = ::posix_spawnp(&pid, "python3", &files, &attr, argv.data(), environ);
  posix_spawnattr_destroy(&attr);
  posix_spawn_file_actions_destroy(&files);
  std::string why;
  if (rc != 0) {
    why = fmt::format("cannot run python3: {}", std::strerror(rc));
  } else {
    int status = 0;
    while (::waitpid(pid, &status, 0) < 0 && errno == EINTR) {
    }
    if (!WIFEXITED(status) || WEXITSTATUS(status) != 0) {
      auto lines = readLines(log);
      why = fmt::format("{} {} ({})", script.filename().string(), describeStatus(status),
                        lines.empty() ? log.string() : lines.back());
    }
  }
  if (!why.empty()) fmt::print(stderr, "metawall-launch: warning: no frames.png: {}\n", why);
}

int Launch::finish() {
  // stats.json from whatever was presented (also after a failure: it says how far it got).
  StatsMergeOptions mo;
  mo.mode = opt_.mode;
  mo.geometry = geometry_;
  for (uint32_t s : core::levelScales(wall_)) mo.scales.push_back(static_cast<int>(s));
  std::vector<CompositorStats> input;
  for (const auto& c : wall_.compositors()) {
    CompositorStats cs;
    cs.compositor = c.id();
    for (const auto& f : stats_files_[c.id()]) {
      auto lines = readLines(f);
      cs.lines.insert(cs.lines.end(), lines.begin(), lines.end());
    }
    input.push_back(std::move(cs));
  }
  MergedStats merged = mergeStats(mo, input);
  const fs::path stats_path = opt_.out_dir / "stats.json";
  {
    const std::string tmp = stats_path.string() + fmt::format(".tmp-{}", getpid());
    std::ofstream out(tmp, std::ios::trunc);
    out << merged.json.dump(1) << "\n";
    out.close();
    if (!out || std::rename(tmp.c_str(), stats_path.c_str()) != 0) {
      fmt::print(stderr, "metawall-launch: {}: cannot write\n", stats_path.string());
      std::remove(tmp.c_str());
      if (result_ == kExitOk) result_ = kExitFailed;
    } else {
      plotFrames(opt_.out_dir);
    }
  }
  if (result_ != kExitOk) return result_;
  if (!opt_.images) {
    fmt::print("metawall-launch: wrote {}: stats.json, logs/ (no images: --no-images)\n",
               opt_.out_dir.string());
    return result_;
  }

  // Stitched frames and the movie.
  size_t stitched = 0, incomplete = 0;
  std::vector<uint64_t> wall_frames;
  for (uint64_t frame : merged.frames) {
    if (auto s = scanout::StitchedWallSink::stitchFromTileDir(opt_.out_dir, geometry_, frame); !s) {
      if (++incomplete <= 3) {
        fmt::print(stderr, "metawall-launch: frame {} not stitched: {}\n", frame,
                   s.error().message());
      }
      continue;
    }
    ++stitched;
    wall_frames.push_back(frame);
  }
  if (stitched != opt_.frames) {
    fmt::print(stderr, "metawall-launch: {} of {} frames stitched\n", stitched, opt_.frames);
    result_ = kExitFailed;
  }
  std::string movie_note;
  if (opt_.movie && !wall_frames.empty()) {
    const fs::path movie_path = opt_.out_dir / "wall.mp4";
    auto writer =
        scanout::MovieWriter::open(movie_path, geometry_.widthPx(), geometry_.heightPx(), opt_.fps);
    core::Status st;
    if (!writer) {
      st = writer.error();
    } else {
      for (uint64_t frame : wall_frames) {
        auto img = scanout::readPng(scanout::wallFramePath(opt_.out_dir, frame));
        if (!img) {
          st = img.error();
          break;
        }
        if (auto s = (*writer)->pushFrame(img->rgba, static_cast<size_t>(img->width) * 4,
                                          static_cast<int64_t>(frame - wall_frames.front()));
            !s) {
          st = s;
          break;
        }
      }
      if (st) st = (*writer)->finish();
      if (st) {
        movie_note = fmt::format(", wall.mp4 ({}, {} frames at {} fps)", (*writer)->codecName(),
                                 wall_frames.size(), opt_.fps);
      }
    }
    if (!st) {
      fmt::print(stderr, "metawall-launch: wall.mp4: {}\n", st.error().message());
      result_ = kExitFailed;
    }
  }
  fmt::print("metawall-launch: wrote {}: wall/ ({} frames){}, stats.json, tiles/, logs/\n",
             opt_.out_dir.string(), stitched, movie_note);
  return result_;
}

int Launch::run() {
  tty_ = ::isatty(STDOUT_FILENO) == 1;
  phase_timer_ = std::make_unique<net::Timer>(loop_, [this] { onTimeout(); });
  packet_timer_ = std::make_unique<net::Timer>(loop_, [this] { pollPackets(); });
  progress_timer_ = std::make_unique<net::Timer>(loop_, [this] { progressTick(); });
  follower_timer_ = std::make_unique<net::Timer>(loop_, [this] {
    // The master is done; a compositor that missed the last frame (it was away) would wait for
    // it forever: the run is over without it.
    for (auto& d : daemons_) {
      if (d->kind == Kind::kCompositor && !d->finished) {
        fmt::print(stderr,
                   "metawall-launch: {} did not finish {:.0f} s after the master; "
                   "stopping it\n",
                   d->name, kFollowerGraceS);
      }
    }
    enterPhase(Phase::kDone);
  });
  if (auto s = setUp(); !s) {
    fmt::print(stderr, "metawall-launch: {}\n", s.error().message());
    return kExitSetup;
  }
  bool interrupted = false;
  signals_ = std::make_unique<net::SignalHandler>(
      loop_, std::initializer_list<int>{SIGINT, SIGTERM, SIGCHLD}, [&](int signo) {
        if (signo == SIGCHLD) {
          onChild();
          return;
        }
        if (!interrupted) {
          interrupted = true;
          fmt::print(stderr, "\nmetawall-launch: signal {}: stopping every daemon\n", signo);
        }
        phase_ = Phase::kDone;
        loop_.stop();
      });
  fmt::print(
      "metawall-launch: wall {} ({} x {} tiles of {} x {}), {} renderers, {} compositors, "
      "logs in {}\n",
      wall_.name(), geometry_.columns, geometry_.rows, geometry_.tile_width_px,
      geometry_.tile_height_px, wall_.renderers_size(), wall_.compositors_size(),
      (opt_.out_dir / "logs").string());
  std::fflush(stdout);
  loop_.post([this] { enterPhase(Phase::kStated); });
  loop_.run();
  if (opt_.progress && run_started_us_ != 0) {
    progressTick(/*final=*/true);
    if (tty_) fmt::print("\n");
  }
  phase_ = Phase::kDone;
  stopAll();
  signals_.reset();
  if (interrupted && result_ == kExitOk) result_ = kExitInterrupted;
  if (!failure_.empty()) fmt::print(stderr, "metawall-launch: {}\n", failure_);
  const int code = finish();
  auto summary = [&]() -> std::string {
    std::ifstream in(opt_.out_dir / "stats.json");
    auto j = nlohmann::json::parse(in, nullptr, false);
    if (j.is_discarded() || !j.contains("summary")) return {};
    return summaryLine(j["summary"]);
  }();
  if (!summary.empty()) fmt::print("metawall-launch: {}\n", summary);
  return code;
}

}  // namespace

int run(const LaunchOptions& options) {
  Launch launch(options);
  return launch.run();
}

}  // namespace metawall::launch

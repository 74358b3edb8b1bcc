// The launcher's daemons as child processes, supervised the way systemd would (launcher.h
// "Failure"): each started with fork and execve, its stdout and stderr appended to its log, in
// a process group of its own (a terminal's Ctrl-C reaches only the launcher, which stops them in
// order), with SIGTERM if the launcher dies (PR_SET_PDEATHSIG); READY=1 from our NOTIFY_SOCKET
// marks it ready; restarts wait restartDelay(); stopAll() is SIGTERM, then SIGKILL after a grace
// period, reading the notify socket all the while (a daemon's sd_notify("STOPPING=1") blocks
// while the socket's queue is full). What an exit means for the run (a restart, the end, a
// failure) is the launcher's; isSetupFailure() says which exits a restart cannot mend.
//
// Threads: the loop's (the main thread): it reaps children and owns their restart timers.
#pragma once

#include <sys/types.h>

#include <chrono>
#include <cstddef>
#include <filesystem>
#include <functional>
#include <memory>
#include <optional>
#include <string>
#include <utility>
#include <vector>

#include "metawall/core/result.h"
#include "metawall/launch/daemon_argv.h"
#include "metawall/net/event_loop.h"

namespace metawall::launch {

// One daemon and how it fares.
struct SupervisedDaemon {
  DaemonSpec spec;
  std::filesystem::path log;  // stdout and stderr of every start, appended
  pid_t pid = -1;             // -1 while not running
  bool ready = false;         // said READY=1 since its last start
  bool finished = false;      // a compositor that presented its last frame and exited 0
  int restarts = 0;           // restarts scheduled so far
  int starts = 0;
  std::string last_exit;  // describeStatus of its last exit
  std::unique_ptr<net::Timer> restart_timer;
};

class Supervisor {
 public:
  // Runs from the loop when a restart asked with restartLater() is due.
  using Restart = std::function<void(SupervisedDaemon& d)>;
  // `loop` must outlive the supervisor.
  Supervisor(net::EventLoop& loop, Restart restart) : loop_(loop), restart_(std::move(restart)) {}
  Supervisor(const Supervisor&) = delete;
  Supervisor& operator=(const Supervisor&) = delete;

  // The environment every child gets from its next start on ("NAME=value" strings).
  void setEnvironment(std::vector<std::string> env) { env_ = std::move(env); }
  // Adds a daemon, not started. The reference stays valid for the supervisor's lifetime.
  SupervisedDaemon& add(DaemonSpec spec, std::filesystem::path log);
  const std::vector<std::unique_ptr<SupervisedDaemon>>& daemons() const { return daemons_; }

  // Starts `d` with its argv followed by `extra_args`: appends a banner with the command line to
  // its log, then forks and execs. On success d.pid is set, d.ready cleared and d.starts counted.
  // Errors (the log cannot be opened, fork fails) name the daemon or the file; an exec that fails
  // shows as an exit with status 127 and a line in the log.
  core::Status start(SupervisedDaemon& d, const std::vector<std::string>& extra_args = {});

  // Our daemon running as `pid`, or nullptr (a grandchild, or one already reaped).
  SupervisedDaemon* byPid(pid_t pid);
  // A notification from `pid` (NotifySocket): READY=1 marks its daemon ready, and says so on
  // stderr when that daemon came back after a restart. Returns the daemon, or nullptr when the
  // pid is none of ours.
  SupervisedDaemon* notified(pid_t pid, const std::string& message);
  // Reaps every child that has exited, without blocking; each of ours gets pid -1 and is passed
  // to `on_exit` with its wait status.
  void reapExited(const std::function<void(SupervisedDaemon&, int status)>& on_exit);
  // Calls the Restart callback for `d` from the loop after `delay`; a second call before then
  // moves the time (each daemon has one restart timer).
  void restartLater(SupervisedDaemon& d, std::chrono::milliseconds delay);
  // Stops every running daemon: SIGTERM, up to `grace_s` seconds for them to exit (each one's
  // last_exit is recorded), then SIGKILL to those left and their process groups, said on stderr.
  // Blocks until every one is reaped, calling `while_waiting` (when set) every few milliseconds
  // meanwhile: the launcher drains its notify socket there, so that no daemon blocks in
  // sd_notify on its way out and SIGKILL is left to one that really hangs.
  void stopAll(double grace_s, const std::function<void()>& while_waiting = {});
  // Daemons running now.
  size_t alive() const;

 private:
  net::EventLoop& loop_;
  Restart restart_;
  std::vector<std::string> env_;
  std::vector<std::unique_ptr<SupervisedDaemon>> daemons_;
};

// Pure: the delay before restart number `restarts` + 1 of a daemon restarted `restarts` times,
// 0.5 s doubling; nullopt once kMaxRestarts are used up (the run fails).
std::optional<std::chrono::milliseconds> restartDelay(int restarts);

// Pure: true when a daemon exited with core::kExitSetup or core::kExitUsage: it refused its
// configuration (libs/daemon setupFailed: a wall file, data set, key or option it cannot use, a
// port it cannot bind), and a restart with the same configuration fails the same way, so the run
// stops with its message instead.
bool isSetupFailure(int status);

// Pure: a wait status in words: "exited with status 1", "was killed by signal 9 (Killed)".
std::string describeStatus(int status);

// Pure: the children's environment: `env` (a null-terminated array like environ) without
// NOTIFY_SOCKET, a watchdog of ours (WATCHDOG_USEC, WATCHDOG_PID) or socket activation
// (LISTEN_*), with NOTIFY_SOCKET=`notify_socket` added last.
std::vector<std::string> childEnvironment(const char* const* env, const std::string& notify_socket);

// The last `n` lines of a log file, each indented by four spaces and ending in a newline, for an
// error message; "    (empty)\n" when there are none or the file cannot be read.
std::string logTail(const std::filesystem::path& path, size_t n = 15);

// The directory of this program (/proc/self/exe); "." when it cannot be read.
std::filesystem::path selfDir();

}  // namespace metawall::launch

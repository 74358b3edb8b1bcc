#include "metawall/launch/supervisor.h"

#include <fcntl.h>
#include <sys/prctl.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cerrno>
#include <csignal>
#include <cstdio>
#include <cstring>
#include <fstream>
#include <string_view>
#include <thread>
#include <utility>

#include <fmt/format.h>

#include "metawall/core/exit_codes.h"
#include "metawall/launch/notify_socket.h"

namespace metawall::launch {

using std::chrono::milliseconds;

SupervisedDaemon& Supervisor::add(DaemonSpec spec, std::filesystem::path log) {
  auto d = std::make_unique<SupervisedDaemon>();
  d->spec = std::move(spec);
  d->log = std::move(log);
  daemons_.push_back(std::move(d));
  return *daemons_.back();
}

core::Status Supervisor::start(SupervisedDaemon& d, const std::vector<std::string>& extra_args) {
  std::vector<std::string> argv = d.spec.argv;
  argv.insert(argv.end(), extra_args.begin(), extra_args.end());
  const int log_fd = ::open(d.log.c_str(), O_WRONLY | O_CREAT | O_APPEND | O_CLOEXEC, 0644);
  if (log_fd < 0) return core::Error(fmt::format("{}: {}", d.log.string(), std::strerror(errno)));
  {
    const std::string banner = fmt::format("==== metawall-launch: start {} of {}: {}\n",
                                           d.starts + 1, d.spec.name, fmt::join(argv, " "));
    [[maybe_unused]] auto w = ::write(log_fd, banner.data(), banner.size());
  }
  const int null_fd = ::open("/dev/null", O_RDONLY | O_CLOEXEC);
  // Everything the child needs is built before fork: after it only async-signal-safe calls.
  std::vector<char*> cargv, cenv;
  for (auto& a : argv) cargv.push_back(a.data());
  cargv.push_back(nullptr);
  for (auto& e : env_) cenv.push_back(e.data());
  cenv.push_back(nullptr);
  const pid_t parent = getpid();
  const pid_t pid = ::fork();
  if (pid < 0) {
    ::close(log_fd);
    if (null_fd >= 0) ::close(null_fd);
    return core::Error(fmt::format("fork for {}: {}", d.spec.name, std::strerror(errno)));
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

SupervisedDaemon* Supervisor::byPid(pid_t pid) {
  for (auto& d : daemons_) {
    if (d->pid == pid) return d.get();
  }
  return nullptr;
}

SupervisedDaemon* Supervisor::notified(pid_t pid, const std::string& message) {
  SupervisedDaemon* d = byPid(pid);
  if (d == nullptr) return nullptr;
  if (saysReady(message) && !d->ready) {
    d->ready = true;
    if (d->starts > 1) fmt::print(stderr, "metawall-launch: {} is back (READY=1)\n", d->spec.name);
  }
  return d;
}

void Supervisor::reapExited(const std::function<void(SupervisedDaemon&, int status)>& on_exit) {
  while (true) {
    int status = 0;
    const pid_t pid = ::waitpid(-1, &status, WNOHANG);
    if (pid <= 0) return;
    if (SupervisedDaemon* d = byPid(pid)) {
      d->pid = -1;
      on_exit(*d, status);
    }
  }
}

void Supervisor::restartLater(SupervisedDaemon& d, milliseconds delay) {
  if (!d.restart_timer) {
    SupervisedDaemon* p = &d;
    d.restart_timer = std::make_unique<net::Timer>(loop_, [this, p] { restart_(*p); });
  }
  d.restart_timer->start(delay);
}

size_t Supervisor::alive() const {
  size_t n = 0;
  for (const auto& d : daemons_) n += d->pid > 0 ? 1 : 0;
  return n;
}

void Supervisor::stopAll(double grace_s, const std::function<void()>& while_waiting) {
  for (auto& d : daemons_) {
    if (d->pid > 0) ::kill(d->pid, SIGTERM);
  }
  const auto reap = [&] {
    reapExited([](SupervisedDaemon& d, int status) { d.last_exit = describeStatus(status); });
  };
  const auto deadline =
      std::chrono::steady_clock::now() + milliseconds(static_cast<int64_t>(grace_s * 1000));
  while (alive() > 0 && std::chrono::steady_clock::now() < deadline) {
    if (while_waiting) while_waiting();
    reap();
    if (alive() > 0) std::this_thread::sleep_for(milliseconds(5));
  }
  for (auto& d : daemons_) {
    if (d->pid > 0) {
      fmt::print(stderr, "metawall-launch: {} did not stop within {:.1f} s of SIGTERM: SIGKILL\n",
                 d->spec.name, grace_s);
      ::kill(d->pid, SIGKILL);
      // Its whole process group: anything it started.
      ::kill(-d->pid, SIGKILL);
    }
  }
  while (alive() > 0) {
    int status = 0;
    const pid_t pid = ::waitpid(-1, &status, 0);
    if (pid < 0) break;
    if (SupervisedDaemon* d = byPid(pid)) {
      d->pid = -1;
      d->last_exit = describeStatus(status);
    }
  }
}

std::optional<milliseconds> restartDelay(int restarts) {
  if (restarts >= kMaxRestarts) return std::nullopt;
  return milliseconds(500 << restarts);
}

bool isSetupFailure(int status) {
  return WIFEXITED(status) &&
         (WEXITSTATUS(status) == core::kExitSetup || WEXITSTATUS(status) == core::kExitUsage);
}

std::string describeStatus(int status) {
  if (WIFEXITED(status)) return fmt::format("exited with status {}", WEXITSTATUS(status));
  if (WIFSIGNALED(status)) {
    return fmt::format("was killed by signal {} ({})", WTERMSIG(status),
                       strsignal(WTERMSIG(status)));
  }
  return fmt::format("ended with wait status {}", status);
}

std::vector<std::string> childEnvironment(const char* const* env,
                                          const std::string& notify_socket) {
  std::vector<std::string> out;
  for (const char* const* e = env; *e != nullptr; ++e) {
    const std::string_view v(*e);
    if (v.starts_with("NOTIFY_SOCKET=") || v.starts_with("WATCHDOG_USEC=") ||
        v.starts_with("WATCHDOG_PID=") || v.starts_with("LISTEN_")) {
      continue;
    }
    out.emplace_back(v);
  }
  out.push_back("NOTIFY_SOCKET=" + notify_socket);
  return out;
}

std::string logTail(const std::filesystem::path& path, size_t n) {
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

std::filesystem::path selfDir() {
  std::error_code ec;
  auto exe = std::filesystem::read_symlink("/proc/self/exe", ec);
  return ec ? std::filesystem::path(".") : exe.parent_path();
}

}  // namespace metawall::launch

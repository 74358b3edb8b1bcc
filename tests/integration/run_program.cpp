#include "run_program.h"

#include <dirent.h>
#include <fcntl.h>
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <cstdlib>
#include <fstream>
#include <sstream>
#include <thread>

namespace metawall::testing {
namespace {

std::string slurp(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  std::ostringstream s;
  s << in.rdbuf();
  return s.str();
}

}  // namespace

std::string binPath(const std::string& name) {
  return std::string(METAWALL_BIN_DIR) + "/" + name;
}

ProgramResult runProgram(const std::vector<std::string>& argv, double timeout_s) {
  ProgramResult result;
  char out_tmpl[] = "/tmp/mw-out-XXXXXX";
  char err_tmpl[] = "/tmp/mw-err-XXXXXX";
  const int out_fd = mkstemp(out_tmpl);
  const int err_fd = mkstemp(err_tmpl);
  if (out_fd < 0 || err_fd < 0) return result;
  const pid_t pid = fork();
  if (pid == 0) {
    const int null_fd = open("/dev/null", O_RDONLY);
    dup2(null_fd, STDIN_FILENO);
    dup2(out_fd, STDOUT_FILENO);
    dup2(err_fd, STDERR_FILENO);
    std::vector<char*> args;
    for (const auto& a : argv) args.push_back(const_cast<char*>(a.c_str()));
    args.push_back(nullptr);
    execv(args[0], args.data());
    _exit(127);
  }
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::duration<double>(timeout_s);
  int status = 0;
  while (true) {
    const pid_t r = waitpid(pid, &status, WNOHANG);
    if (r == pid) break;
    if (std::chrono::steady_clock::now() > deadline) {
      kill(pid, SIGKILL);
      waitpid(pid, &status, 0);
      result.timed_out = true;
      break;
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(5));
  }
  if (!result.timed_out && WIFEXITED(status)) result.exit_code = WEXITSTATUS(status);
  close(out_fd);
  close(err_fd);
  result.out = slurp(out_tmpl);
  result.err = slurp(err_tmpl);
  unlink(out_tmpl);
  unlink(err_tmpl);
  return result;
}

std::optional<daemon::PortFile> waitForPortFile(const std::filesystem::path& path,
                                                std::initializer_list<std::string_view> keys,
                                                std::chrono::milliseconds timeout) {
  const auto end = std::chrono::steady_clock::now() + timeout;
  while (std::chrono::steady_clock::now() < end) {
    // The daemon renames the file into place whole: a file that parses is the final one.
    if (auto ports = daemon::PortFile::read(path)) {
      bool all = true;
      for (std::string_view key : keys) all = all && ports->get(key).has_value();
      if (all) return *ports;
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  }
  return std::nullopt;
}

pid_t pidWithArgument(const std::string& needle) {
  DIR* proc = opendir("/proc");
  if (proc == nullptr) return -1;
  pid_t found = -1;
  while (dirent* e = readdir(proc)) {
    const std::string name = e->d_name;
    if (name.empty() || name.find_first_not_of("0123456789") != std::string::npos) continue;
    std::ifstream in("/proc/" + name + "/cmdline", std::ios::binary);
    std::stringstream cmdline;
    cmdline << in.rdbuf();
    if (cmdline.str().find(needle) != std::string::npos) {
      found = static_cast<pid_t>(std::stol(name));
      break;
    }
  }
  closedir(proc);
  return found;
}

long vmRssKb(pid_t pid) {
  std::ifstream in("/proc/" + std::to_string(pid) + "/status");
  std::string line;
  while (std::getline(in, line)) {
    if (line.starts_with("VmRSS:")) return std::stol(line.substr(6));
  }
  return -1;
}

PeakRss::PeakRss(pid_t pid) : pid_(pid), peak_kb_(vmRssKb(pid)) {
  thread_ = std::thread([this] {
    while (running_) {
      const long kb = vmRssKb(pid_);
      if (kb > peak_kb_) peak_kb_ = kb;
      std::this_thread::sleep_for(std::chrono::milliseconds(2));
    }
  });
}

long PeakRss::stop() {
  running_ = false;
  if (thread_.joinable()) thread_.join();
  return peak_kb_;
}

}  // namespace metawall::testing

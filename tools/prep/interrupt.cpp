#include "interrupt.h"

#include <pthread.h>
#include <signal.h>
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cstdlib>
#include <exception>
#include <string>
#include <system_error>
#include <thread>
#include <vector>

#include <fmt/format.h>

namespace metawall::prep {
namespace {

namespace fs = std::filesystem;

// Never destroyed: the waiting thread may act while exit() runs the static destructors.
std::recursive_mutex& registryMutex() {
  static auto* m = new std::recursive_mutex;
  return *m;
}

std::vector<fs::path>& registry() {
  static auto* paths = new std::vector<fs::path>;
  return *paths;
}

// Removes every registered path; the caller holds registryMutex(). Other threads of the pipeline
// may still be writing into a directory while it goes, so a removal that finds a new entry (the
// directory not empty) is tried again.
std::string removeRegistered() {
  std::string removed;
  for (const fs::path& p : registry()) {
    std::error_code ec;
    if (!fs::exists(fs::symlink_status(p, ec))) continue;  // renamed into place already
    for (int attempt = 0; attempt < 100; ++attempt) {
      fs::remove_all(p, ec);
      if (!ec || !fs::exists(p, ec)) break;
      std::this_thread::sleep_for(std::chrono::milliseconds(10));
    }
    if (!fs::exists(p, ec)) removed += (removed.empty() ? "" : ", ") + p.string();
  }
  return removed;
}

void say(const std::string& line) {
  const ssize_t n = ::write(STDERR_FILENO, line.data(), line.size());
  (void)n;
}

[[noreturn]] void waitForSignal(sigset_t set) {
  int sig = 0;
  while (sigwait(&set, &sig) != 0) {
  }
  std::lock_guard lock(registryMutex());
  const std::string removed = removeRegistered();
  say(fmt::format("{}metawall-prep: interrupted by {}{}\n", isatty(STDERR_FILENO) == 1 ? "\n" : "",
                  sig == SIGINT ? "SIGINT" : "SIGTERM",
                  removed.empty() ? "" : "; removed " + removed));
  _exit(128 + sig);
}

[[noreturn]] void onTerminate() {
  {
    std::lock_guard lock(registryMutex());
    removeRegistered();
  }
  say("metawall-prep: terminated by an unexpected error\n");
  std::abort();
}

}  // namespace

void installInterruptCleanup() {
  sigset_t set;
  sigemptyset(&set);
  sigaddset(&set, SIGINT);
  sigaddset(&set, SIGTERM);
  pthread_sigmask(SIG_BLOCK, &set, nullptr);
  std::thread(waitForSignal, set).detach();
  std::set_terminate(onTerminate);
}

RemoveOnInterrupt::RemoveOnInterrupt(fs::path path) : path_(std::move(path)) {
  std::lock_guard lock(registryMutex());
  registry().push_back(path_);
}

RemoveOnInterrupt::~RemoveOnInterrupt() {
  std::lock_guard lock(registryMutex());
  auto& r = registry();
  if (auto it = std::find(r.begin(), r.end(), path_); it != r.end()) r.erase(it);
}

CommitGuard::CommitGuard() : lock_(registryMutex()) {}

}  // namespace metawall::prep

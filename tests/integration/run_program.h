// Runs one of our programs as a real process, for tests: waits for it with a timeout (a hung
// program is killed and reported, never hangs the test) and returns its exit code and output.
#pragma once

#include <sys/types.h>
#include <atomic>
#include <chrono>
#include <filesystem>
#include <initializer_list>
#include <optional>
#include <string>
#include <string_view>
#include <thread>
#include <vector>

#include "metawall/daemon/port_file.h"

namespace metawall::testing {

struct ProgramResult {
  int exit_code = -1;  // -1 when killed by a signal or the timeout
  bool timed_out = false;
  std::string out;  // stdout
  std::string err;  // stderr
};

// `argv[0]` is a path. Runs with stdin from /dev/null.
ProgramResult runProgram(const std::vector<std::string>& argv, double timeout_s = 120.0);

// build/bin/<name>; METAWALL_BIN_DIR is set by CMake.
std::string binPath(const std::string& name);

// Waits until a daemon's --port-file exists and names every key in `keys`, and returns it;
// nullopt after `timeout`.
std::optional<daemon::PortFile> waitForPortFile(const std::filesystem::path& path,
                                                std::initializer_list<std::string_view> keys,
                                                std::chrono::milliseconds timeout);

// The pid of the running process whose command line holds `needle` (a path only one test's
// process names, such as its port file), or -1: for a daemon a test did not fork itself.
pid_t pidWithArgument(const std::string& needle);

// VmRSS of process `pid` in kB (/proc/PID/status); -1 when it cannot be read. Tests hold a
// daemon to its memory budget with it while a hostile client runs.
long vmRssKb(pid_t pid);

// The largest VmRSS of a process, in kB, sampled every 2 ms from a thread of its own from
// construction to stop() (a backlog can come and go between two samples of a slower loop).
class PeakRss {
 public:
  explicit PeakRss(pid_t pid);
  ~PeakRss() { stop(); }
  PeakRss(const PeakRss&) = delete;
  PeakRss& operator=(const PeakRss&) = delete;
  // Stops sampling; the peak so far.
  long stop();

 private:
  pid_t pid_;
  std::atomic<long> peak_kb_;
  std::atomic<bool> running_{true};
  std::thread thread_;
};

}  // namespace metawall::testing

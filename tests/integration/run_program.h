// Runs one of our programs as a real process, for tests: waits for it with a timeout (a hung
// program is killed and reported, never hangs the test) and returns its exit code and output.
#pragma once

#include <string>
#include <vector>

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

}  // namespace metawall::testing

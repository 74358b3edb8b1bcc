// What the launcher's integration tests share: whether the stack is built, a file's text, and a
// tiny data set of the demo wall.
#pragma once

#include <fcntl.h>
#include <gtest/gtest.h>
#include <sys/types.h>
#include <unistd.h>

#include <filesystem>
#include <fstream>
#include <iterator>
#include <sstream>
#include <string>
#include <vector>

#include "run_program.h"
#include "temp_dir.h"

namespace metawall::testing {

inline bool haveStack() {
  for (const char* b : {"metawall-stated", "metawall-renderd", "metawall-handheld"}) {
    if (!std::filesystem::exists(binPath(b))) return false;
  }
  return true;
}

#define REQUIRE_STACK()                                                                      \
  if (!::metawall::testing::haveStack())                                                     \
  GTEST_SKIP() << "metawall-stated, metawall-renderd or metawall-handheld is not built yet " \
                  "(build/bin)"

inline std::string fileText(const std::filesystem::path& path) {
  std::ifstream in(path, std::ios::binary);
  return std::string((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
}

// A /proc file's text, read with plain read(2); empty when the process is gone. (A process that
// exits between the open and the read makes read fail with ESRCH, which std::ifstream's
// iterators report by throwing.)
inline std::string procText(const std::filesystem::path& path) {
  std::string text;
  const int fd = ::open(path.c_str(), O_RDONLY | O_CLOEXEC);
  if (fd < 0) return text;
  char buffer[4096];
  ssize_t n;
  while ((n = ::read(fd, buffer, sizeof(buffer))) > 0) text.append(buffer, static_cast<size_t>(n));
  ::close(fd);
  return n < 0 ? std::string() : text;
}

// The state letter of /proc/PID/stat ("R", "S", "Z", ...) and the parent's pid; {"", 0} when the
// process is gone. The name field may hold spaces and parentheses: the last ')' ends it.
inline std::pair<std::string, pid_t> procState(const std::filesystem::path& stat_path) {
  const std::string stat = procText(stat_path);
  const size_t close = stat.rfind(')');
  if (close == std::string::npos) return {"", 0};
  std::istringstream fields(stat.substr(close + 1));
  std::string state;
  pid_t ppid = 0;
  fields >> state >> ppid;
  return {state, ppid};
}

// The running (not zombie) child processes of `parent`: a launcher's daemons.
inline std::vector<pid_t> childrenOf(pid_t parent) {
  std::vector<pid_t> found;
  for (const auto& entry : std::filesystem::directory_iterator("/proc")) {
    const std::string pid = entry.path().filename().string();
    if (pid.find_first_not_of("0123456789") != std::string::npos) continue;
    const auto [state, ppid] = procState(entry.path() / "stat");
    if (ppid == parent && state != "Z" && state != "X") {
      found.push_back(static_cast<pid_t>(std::stol(pid)));
    }
  }
  return found;
}

// True while `pid` runs: it exists and is not a zombie (dead, not yet reaped).
inline bool isRunning(pid_t pid) {
  const std::string state = procState("/proc/" + std::to_string(pid) + "/stat").first;
  return !state.empty() && state != "Z" && state != "X";
}

// The command line of /proc entry `proc_dir`, its arguments joined by spaces; empty when gone.
inline std::string procCommandLine(const std::filesystem::path& proc_dir) {
  std::string cmd = procText(proc_dir / "cmdline");
  for (char& c : cmd) c = c == '\0' ? ' ' : c;
  return cmd;
}

// A tiny data set of the demo wall (20,000 triangles), made once per test suite.
class DemoDataSetTest : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    data_ = new TempDir();
    auto r = runProgram({binPath("metawall-prep"), "--wall",
                         std::string(METAWALL_SOURCE_DIR) + "/deploy/walls/demo-3x3.textproto",
                         "--out", (data_->path() / "data").string(), "--synthetic", "skeleton",
                         "--triangles", "20000", "--quiet"},
                        120);
    prep_ok_ = r.exit_code == 0;
    prep_err_ = r.err;
  }
  static void TearDownTestSuite() {
    delete data_;
    data_ = nullptr;
  }
  void SetUp() override { ASSERT_TRUE(prep_ok_) << prep_err_; }
  static std::filesystem::path dataset() { return data_->path() / "data"; }

 private:
  static inline TempDir* data_ = nullptr;
  static inline bool prep_ok_ = false;
  static inline std::string prep_err_;
};

}  // namespace metawall::testing

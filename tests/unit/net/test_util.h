// Helpers shared by the net tests: run a loop until a condition holds, and temporary
// directories for UNIX sockets.
#pragma once

#include <gtest/gtest.h>
#include <stdlib.h>

#include <chrono>
#include <filesystem>
#include <functional>
#include <string>

#include "metawall/net/event_loop.h"

namespace metawall::net::testing {

using namespace std::chrono_literals;

// Runs `loop` until `done()` holds (checked every millisecond) or `timeout` passes; returns
// done(). Each test stays well under the 5 s budget even when it fails.
inline bool runUntil(EventLoop& loop, const std::function<bool()>& done,
                     std::chrono::milliseconds timeout = 3000ms) {
  if (done()) return true;
  Timer poll(loop, [&] {
    if (done()) loop.stop();
  });
  poll.startPeriodic(1ms);
  loop.runFor(timeout);
  return done();
}

// A fresh directory under /tmp (short paths: sun_path holds 107 bytes), removed at the end.
class TempDir {
 public:
  TempDir() {
    std::string pattern = "/tmp/mw-net-XXXXXX";
    if (mkdtemp(pattern.data()) == nullptr) ADD_FAILURE() << "mkdtemp failed";
    path_ = pattern;
  }
  ~TempDir() {
    std::error_code ec;
    std::filesystem::remove_all(path_, ec);
  }
  std::string file(const std::string& name) const { return path_ + "/" + name; }
  const std::string& path() const { return path_; }

 private:
  std::string path_;
};

}  // namespace metawall::net::testing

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

#include "temp_dir.h"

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

using metawall::testing::TempDir;

}  // namespace metawall::net::testing

// Runs an event loop until a condition holds, for the renderd tests that need real sockets.
#pragma once

#include <chrono>
#include <functional>

#include "metawall/net/event_loop.h"

namespace metawall::renderd::testing {

// Runs `loop` until `done()` holds (checked every millisecond) or `timeout` passes; returns
// done(), so that a failing test ends within the timeout.
inline bool runUntil(net::EventLoop& loop, const std::function<bool()>& done,
                     std::chrono::milliseconds timeout = std::chrono::milliseconds(3000)) {
  if (done()) return true;
  net::Timer poll(loop, [&] {
    if (done()) loop.stop();
  });
  poll.startPeriodic(std::chrono::milliseconds(1));
  loop.runFor(timeout);
  return done();
}

}  // namespace metawall::renderd::testing

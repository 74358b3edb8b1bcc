#include "metawall/net/event_loop.h"

#include <gtest/gtest.h>
#include <signal.h>
#include <unistd.h>

#include <fcntl.h>

#include <atomic>
#include <fstream>
#include <memory>
#include <thread>
#include <vector>

#include "test_util.h"

namespace metawall::net {
namespace {

using namespace std::chrono_literals;
using testing::runUntil;

TEST(EventLoop, TimersFireInOrderOfTheirDeadlines) {
  EventLoop loop;
  std::vector<int> order;
  Timer late(loop, [&] { order.push_back(3); });
  Timer first(loop, [&] { order.push_back(1); });
  Timer middle(loop, [&] { order.push_back(2); });
  late.start(30ms);
  first.start(5ms);
  middle.start(15ms);
  EXPECT_TRUE(first.active());
  EXPECT_TRUE(runUntil(loop, [&] { return order.size() == 3; }));
  EXPECT_EQ(order, (std::vector<int>{1, 2, 3}));
  EXPECT_FALSE(first.active());
}

TEST(EventLoop, PeriodicTimerFiresUntilStoppedFromItsCallback) {
  EventLoop loop;
  int fired = 0;
  const int64_t start = nowUs();
  int64_t fifth_at = 0;
  std::unique_ptr<Timer> periodic;
  periodic = std::make_unique<Timer>(loop, [&] {
    if (++fired == 5) {
      fifth_at = nowUs();
      periodic->stop();
    }
  });
  periodic->startPeriodic(10ms);
  EXPECT_TRUE(runUntil(loop, [&] { return fired == 5; }));
  loop.runFor(40ms);  // nothing more after stop()
  EXPECT_EQ(fired, 5);
  EXPECT_FALSE(periodic->active());
  // Five periods of 10 ms; generous upper bound for a shared machine.
  EXPECT_GE(fifth_at - start, 45'000);
  EXPECT_LT(fifth_at - start, 1'000'000);
}

TEST(EventLoop, StoppedTimerNeverFiresAndRestartReusesItsDelay) {
  EventLoop loop;
  int fired = 0;
  Timer t(loop, [&] { ++fired; });
  t.start(5ms);
  t.stop();
  loop.runFor(30ms);
  EXPECT_EQ(fired, 0);
  t.restart();
  EXPECT_TRUE(t.active());
  EXPECT_TRUE(runUntil(loop, [&] { return fired == 1; }));
}

TEST(EventLoop, TimerMayDestroyItselfFromItsCallback) {
  EventLoop loop;
  bool fired = false;
  std::unique_ptr<Timer> t;
  t = std::make_unique<Timer>(loop, [&] {
    fired = true;
    t.reset();
  });
  t->start(0ms);
  EXPECT_TRUE(runUntil(loop, [&] { return fired; }));
  EXPECT_EQ(t, nullptr);
}

TEST(EventLoop, StopBeforeRunMakesRunReturn) {
  EventLoop loop;
  loop.stop();
  const int64_t start = nowUs();
  loop.run();  // would wait forever if the stop were lost
  EXPECT_LT(nowUs() - start, 1'000'000);
}

TEST(EventLoop, StopFromAnotherThreadWakesASleepingLoop) {
  EventLoop loop;
  std::thread stopper([&] {
    std::this_thread::sleep_for(20ms);
    loop.stopFromAnyThread();
  });
  const int64_t start = nowUs();
  loop.run();
  stopper.join();
  EXPECT_GE(nowUs() - start, 15'000);
  EXPECT_LT(nowUs() - start, 2'000'000);
}

TEST(EventLoop, PostedFunctionsRunOnTheLoopThreadInOrder) {
  EventLoop loop;
  std::vector<int> seen;
  std::thread::id ran_on;
  std::thread poster([&] {
    for (int i = 0; i < 100; ++i) {
      loop.post([&, i] {
        seen.push_back(i);
        ran_on = std::this_thread::get_id();
      });
    }
  });
  poster.join();
  EXPECT_TRUE(runUntil(loop, [&] { return seen.size() == 100; }));
  for (int i = 0; i < 100; ++i) EXPECT_EQ(seen[static_cast<size_t>(i)], i);
  EXPECT_EQ(ran_on, std::this_thread::get_id());
}

TEST(EventLoop, RaisedSignalArrivesAsLoopEvent) {
  EventLoop loop;
  std::vector<int> got;
  SignalHandler signals(loop, {SIGUSR1, SIGHUP}, [&](int signo) { got.push_back(signo); });
  Timer raiser(loop, [] { raise(SIGUSR1); });
  raiser.start(1ms);
  EXPECT_TRUE(runUntil(loop, [&] { return !got.empty(); }));
  EXPECT_EQ(got, std::vector<int>{SIGUSR1});
}

TEST(EventLoop, SigintFromAnotherThreadStopsTheLoopAsAnEvent) {
  EventLoop loop;
  int got = 0;
  std::thread::id handled_on;
  SignalHandler signals(loop, {SIGINT, SIGTERM}, [&](int signo) {
    got = signo;
    handled_on = std::this_thread::get_id();
    loop.stop();
  });
  std::thread killer([] {
    std::this_thread::sleep_for(10ms);
    kill(getpid(), SIGINT);
  });
  Timer guard(loop, [&] { loop.stop(); });
  guard.start(3s);
  loop.run();
  killer.join();
  EXPECT_EQ(got, SIGINT);
  EXPECT_EQ(handled_on, std::this_thread::get_id());
}

// A pipe whose ends close with the test.
struct Pipe {
  Pipe() {
    int fds[2] = {-1, -1};
    EXPECT_EQ(::pipe2(fds, O_NONBLOCK | O_CLOEXEC), 0);
    read_fd = fds[0];
    write_fd = fds[1];
  }
  ~Pipe() {
    ::close(read_fd);
    ::close(write_fd);
  }
  void put(char c) const { EXPECT_EQ(::write(write_fd, &c, 1), 1); }
  int read_fd, write_fd;
};

TEST(FdWatcher, CallsBackWhileReadableUntilDrainedOrStopped) {
  EventLoop loop;
  Pipe pipe;
  std::string got;
  std::vector<FdReady> wakeups;
  FdWatcher watcher(loop, pipe.read_fd, FdReady{.read = true}, [&](FdReady ready) {
    wakeups.push_back(ready);
    char c = 0;
    if (::read(pipe.read_fd, &c, 1) == 1) got += c;
  });
  EXPECT_FALSE(watcher.active());
  ASSERT_TRUE(watcher.start());
  EXPECT_TRUE(watcher.active());
  EXPECT_TRUE(watcher.start());  // started already: nothing changes
  EXPECT_EQ(watcher.fd(), pipe.read_fd);
  loop.runFor(20ms);
  EXPECT_TRUE(wakeups.empty());  // nothing to read yet
  pipe.put('a');
  pipe.put('b');
  // Level-triggered: one byte per wakeup, so two wakeups for two bytes.
  EXPECT_TRUE(runUntil(loop, [&] { return got == "ab"; }));
  ASSERT_GE(wakeups.size(), 2u);
  EXPECT_TRUE(wakeups[0].read);
  EXPECT_FALSE(wakeups[0].write);
  watcher.stop();
  EXPECT_FALSE(watcher.active());
  pipe.put('c');
  loop.runFor(20ms);
  EXPECT_EQ(got, "ab");
  ASSERT_TRUE(watcher.start());
  EXPECT_TRUE(runUntil(loop, [&] { return got == "abc"; }));
}

TEST(FdWatcher, WatchesForWritability) {
  EventLoop loop;
  Pipe pipe;
  int wakeups = 0;
  FdWatcher watcher(loop, pipe.write_fd, FdReady{.write = true}, [&](FdReady ready) {
    EXPECT_TRUE(ready.write);
    EXPECT_FALSE(ready.read);
    if (++wakeups == 3) loop.stop();
  });
  ASSERT_TRUE(watcher.start());
  loop.runFor(3s);
  EXPECT_EQ(wakeups, 3);  // an empty pipe stays writable: a wakeup on every pass
}

TEST(FdWatcher, MayDestroyItselfFromItsCallback) {
  EventLoop loop;
  Pipe pipe;
  int fired = 0;
  std::unique_ptr<FdWatcher> watcher;
  watcher = std::make_unique<FdWatcher>(loop, pipe.read_fd, FdReady{.read = true}, [&](FdReady) {
    ++fired;
    watcher.reset();
  });
  ASSERT_TRUE(watcher->start());
  pipe.put('x');  // never read: a watcher still there would fire on every pass
  EXPECT_TRUE(runUntil(loop, [&] { return watcher == nullptr; }));
  loop.runFor(20ms);
  EXPECT_EQ(fired, 1);
}

TEST(FdWatcher, RefusesWhatTheLoopCannotWatch) {
  // epoll refuses regular files (EPERM); the watcher says so and stays stopped.
  testing::TempDir dir;
  const std::string path = dir.file("plain");
  std::ofstream(path) << "x";
  const int fd = ::open(path.c_str(), O_RDONLY | O_CLOEXEC);
  ASSERT_GE(fd, 0);
  EventLoop loop;
  FdWatcher watcher(loop, fd, FdReady{.read = true}, [](FdReady) {});
  const core::Status s = watcher.start();
  ASSERT_FALSE(s);
  EXPECT_EQ(s.error().message(), "fd " + std::to_string(fd) + ": the event loop cannot watch it");
  EXPECT_FALSE(watcher.active());
  ::close(fd);
}

TEST(EventLoop, ClocksAreMonotonicMicrosecondsAndUnixEpoch) {
  const int64_t a = nowUs();
  std::this_thread::sleep_for(2ms);
  const int64_t b = nowUs();
  EXPECT_GE(b - a, 2000);
  // 2020-01-01 in µs; a wall clock before that is not this machine's.
  EXPECT_GT(wallClockUs(), 1'577'836'800'000'000ull);
}

}  // namespace
}  // namespace metawall::net

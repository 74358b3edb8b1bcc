// The event loop every daemon is a thin shell around (docs/ARCHITECTURE.md "Style": signals are
// loop events, init in order and tear down in reverse). An EventLoop owns one libevent event_base;
// Timer, FdWatcher and SignalHandler are RAII registrations on it.
//
// Threads: an EventLoop, and everything registered on it (timers, signal handlers, sockets,
// streams, the metrics server), belongs to one thread, the one that calls run(). They are
// created, used and destroyed on that thread. Only post() and stopFromAnyThread() may be called
// from other threads. Every object registered on a loop must be destroyed before the loop.
#pragma once

#include <chrono>
#include <csignal>
#include <cstdint>
#include <functional>
#include <initializer_list>
#include <memory>
#include <mutex>
#include <vector>

#include "metawall/core/result.h"

struct event_base;
struct event;

namespace metawall::net {

// Monotonic clock (CLOCK_MONOTONIC) in microseconds: for intervals and deadlines in one process.
int64_t nowUs();
// Wall clock (CLOCK_REALTIME) in microseconds since the Unix epoch: for times on the wire
// (Grant.deadline_us, Snapshot.latched_time_us), which other hosts compare.
uint64_t wallClockUs();

// Event priorities (libevent runs every ready event of a higher priority before any of a lower
// one). Everything is kNormal unless it asks: a stream whose replies someone is timing (stated's
// queries) is kHigh, so that it is not served behind a burst of datagrams.
enum class Priority : int { kHigh = 0, kNormal = 1 };
inline constexpr int kPriorityCount = 2;

class EventLoop {
 public:
  // Creates the event_base. The first EventLoop of the process also turns on libevent's pthread
  // locking (evthread_use_pthreads), so that post()/stopFromAnyThread() may wake the loop from
  // other threads, and ignores SIGPIPE, so that a write to a closed socket is an error return,
  // not the end of the daemon. Aborts the process with a log line if libevent cannot create a
  // base (out of memory or file descriptors), as nothing could run without one.
  EventLoop();
  ~EventLoop();
  EventLoop(const EventLoop&) = delete;
  EventLoop& operator=(const EventLoop&) = delete;

  // Dispatches events until stop() or stopFromAnyThread(); an empty loop keeps waiting. A stop
  // requested before run() makes the next run() return after one pass. Not re-entrant.
  void run();
  // Runs like run() for at most `duration`, or less if stopped. For tests and tools.
  void runFor(std::chrono::microseconds duration);

  // Makes run() return once the callbacks already due in this pass have run. Loop thread only
  // (typically from a signal handler's or a timer's callback).
  void stop();
  // The same from any thread; wakes the loop if it sleeps.
  void stopFromAnyThread();

  // Queues `fn` to run on the loop thread, in FIFO order, during the next pass of run(). Thread-
  // safe. Functions still queued when the loop is destroyed are dropped without running.
  void post(std::function<void()> fn);

  // The underlying base, for libevent calls this library does not wrap. Owned by the loop.
  event_base* base() const { return base_; }

 private:
  static void onStop(int, short, void* self);
  static void onPosted(int, short, void* self);

  event_base* base_ = nullptr;
  event* stop_event_ = nullptr;
  event* post_event_ = nullptr;
  std::mutex post_mutex_;
  std::vector<std::function<void()>> posted_;
};

// A one-shot or periodic timer on a loop. The callback runs on the loop thread. It may call
// start/stop/restart on its own timer, and may destroy the Timer as its last action. Destroying
// a Timer cancels it. Precondition for every method: called on the loop thread.
class Timer {
 public:
  Timer(EventLoop& loop, std::function<void()> callback);
  ~Timer();
  Timer(const Timer&) = delete;
  Timer& operator=(const Timer&) = delete;

  // Fires once, `delay` from now (0 = on the next loop pass). Replaces any earlier schedule.
  void start(std::chrono::microseconds delay);
  // Fires every `period` (> 0) from now on, scheduled from the previous due time, so it does not
  // drift with callback latency. Replaces any earlier schedule.
  void startPeriodic(std::chrono::microseconds period);
  // Cancels a pending firing; the callback does not run again until a start.
  void stop();
  // Starts again with the last delay and mode; a timer never started fires on the next pass.
  void restart();
  // True while a firing is scheduled (always, for a started periodic timer).
  bool active() const;

 private:
  static void onFire(int, short, void* self);

  event* event_ = nullptr;
  std::function<void()> callback_;
  std::chrono::microseconds delay_{0};
  bool periodic_ = false;
};

// What an FdWatcher waits for, and what its callback was woken for.
struct FdReady {
  bool read = false;
  bool write = false;
};

// Watches a file descriptor the caller owns for read and/or write readiness. While started,
// `callback(ready)` runs on the loop thread whenever the fd is ready for what was asked, again on
// every loop pass while it stays ready (level-triggered: drain it, or stop()). The callback may
// call stop() or start() on its own watcher, and may destroy the FdWatcher as its last action.
// Destroying an FdWatcher stops it; the fd is never closed here, and must stay open while the
// watcher is started. Precondition for every method: called on the loop thread.
class FdWatcher {
 public:
  // Registers nothing yet. Aborts the process with a log line if libevent cannot allocate the
  // event (out of memory), like Timer.
  FdWatcher(EventLoop& loop, int fd, FdReady interest, std::function<void(FdReady)> callback);
  ~FdWatcher();
  FdWatcher(const FdWatcher&) = delete;
  FdWatcher& operator=(const FdWatcher&) = delete;

  // Starts watching; a no-op when started. Fails, leaving it stopped, when the loop cannot watch
  // this fd: "fd 7: the event loop cannot watch it" (epoll refuses regular files, for one).
  core::Status start();
  // Stops watching; the callback does not run again until a start().
  void stop();
  bool active() const;
  int fd() const { return fd_; }

 private:
  static void onReady(int fd, short what, void* self);

  event* event_ = nullptr;
  int fd_;
  std::function<void(FdReady)> callback_;
};

// Delivers POSIX signals as loop events (libevent evsignal): the OS-level handler only wakes the
// loop; `callback(signo)` runs on the loop thread, where any work is safe. While it exists, the
// signals' previous dispositions are replaced; they are restored on destruction. libevent allows
// signal events on one event_base of the process at a time. Several signals of one kind that
// arrive before the loop runs may be delivered as one call.
class SignalHandler {
 public:
  SignalHandler(EventLoop& loop, std::initializer_list<int> signals,
                std::function<void(int signo)> callback);
  ~SignalHandler();
  SignalHandler(const SignalHandler&) = delete;
  SignalHandler& operator=(const SignalHandler&) = delete;

 private:
  static void onSignal(int signo, short, void* self);

  std::vector<event*> events_;
  std::function<void(int)> callback_;
};

}  // namespace metawall::net

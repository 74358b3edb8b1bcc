#include "metawall/net/event_loop.h"

#include <event2/event.h>
#include <event2/thread.h>

#include <cassert>
#include <csignal>
#include <cstdlib>
#include <ctime>

#include <fmt/format.h>

#include "metawall/core/log.h"

namespace metawall::net {

namespace {

timeval toTimeval(std::chrono::microseconds us) {
  const int64_t v = us.count() < 0 ? 0 : us.count();
  return timeval{static_cast<time_t>(v / 1000000), static_cast<suseconds_t>(v % 1000000)};
}

void initProcessOnce() {
  static std::once_flag once;
  std::call_once(once, [] {
    // Locking must be on before the first base exists, or that base stays lock-free and other
    // threads could not wake it.
    if (evthread_use_pthreads() != 0) {
      MW_ERROR("libevent: evthread_use_pthreads failed");
      std::abort();
    }
    // A write to a peer that went away must come back as EPIPE to the stream that did it.
    std::signal(SIGPIPE, SIG_IGN);
  });
}

}  // namespace

int64_t nowUs() {
  timespec ts{};
  clock_gettime(CLOCK_MONOTONIC, &ts);
  return static_cast<int64_t>(ts.tv_sec) * 1000000 + ts.tv_nsec / 1000;
}

uint64_t wallClockUs() {
  timespec ts{};
  clock_gettime(CLOCK_REALTIME, &ts);
  return static_cast<uint64_t>(ts.tv_sec) * 1000000 + static_cast<uint64_t>(ts.tv_nsec / 1000);
}

EventLoop::EventLoop() {
  initProcessOnce();
  // Precise timers: by default libevent reads CLOCK_MONOTONIC_COARSE, whose ticks (4 ms with a
  // 250 Hz kernel) put timers up to a tick early or late; a trace played at an eye tracker's
  // 250 Hz, frame deadlines and the watchdog want the real time.
  event_config* config = event_config_new();
  if (config != nullptr) event_config_set_flag(config, EVENT_BASE_FLAG_PRECISE_TIMER);
  base_ = config != nullptr ? event_base_new_with_config(config) : nullptr;
  if (config != nullptr) event_config_free(config);
  // New events take the middle priority, kPriorityCount / 2 = kNormal.
  if (base_ == nullptr || event_base_priority_init(base_, kPriorityCount) != 0) {
    MW_ERROR("libevent: cannot create an event base");
    std::abort();
  }
  stop_event_ = event_new(base_, -1, 0, &EventLoop::onStop, this);
  post_event_ = event_new(base_, -1, 0, &EventLoop::onPosted, this);
  if (stop_event_ == nullptr || post_event_ == nullptr) {
    MW_ERROR("libevent: cannot create the loop's control events");
    std::abort();
  }
}

EventLoop::~EventLoop() {
  event_free(post_event_);
  event_free(stop_event_);
  event_base_free(base_);
}

void EventLoop::run() {
  event_base_loop(base_, EVLOOP_NO_EXIT_ON_EMPTY);
}

void EventLoop::runFor(std::chrono::microseconds duration) {
  // An own event rather than event_base_loopexit(): a stop() that ends this run early must not
  // leave an exit pending that would cut a later run() short.
  event* deadline = event_new(base_, -1, 0, &EventLoop::onStop, this);
  const timeval tv = toTimeval(duration);
  event_add(deadline, &tv);
  event_base_loop(base_, EVLOOP_NO_EXIT_ON_EMPTY);
  event_free(deadline);
}

// Both stops go through an activated event rather than event_base_loopbreak() directly: a
// loopbreak before the loop starts is forgotten (event_base_loop clears the flag), while an
// active event waits in the queue and breaks the loop on its first pass.
void EventLoop::stop() {
  event_active(stop_event_, 0, 0);
}

void EventLoop::stopFromAnyThread() {
  event_active(stop_event_, 0, 0);
}

void EventLoop::onStop(int, short, void* self) {
  event_base_loopbreak(static_cast<EventLoop*>(self)->base_);
}

void EventLoop::post(std::function<void()> fn) {
  {
    std::lock_guard lock(post_mutex_);
    posted_.push_back(std::move(fn));
  }
  event_active(post_event_, 0, 0);
}

void EventLoop::onPosted(int, short, void* self) {
  auto* loop = static_cast<EventLoop*>(self);
  std::vector<std::function<void()>> batch;
  {
    std::lock_guard lock(loop->post_mutex_);
    batch.swap(loop->posted_);
  }
  for (auto& fn : batch) fn();
}

// ---------------------------------------------------------------------------------------------

Timer::Timer(EventLoop& loop, std::function<void()> callback) : callback_(std::move(callback)) {
  event_ = event_new(loop.base(), -1, 0, &Timer::onFire, this);
  if (event_ == nullptr) {
    MW_ERROR("libevent: cannot create a timer");
    std::abort();
  }
}

Timer::~Timer() {
  event_free(event_);
}

void Timer::start(std::chrono::microseconds delay) {
  event_del(event_);
  event_assign(event_, event_get_base(event_), -1, 0, &Timer::onFire, this);
  delay_ = delay;
  periodic_ = false;
  const timeval tv = toTimeval(delay);
  // libevent counts a delay from the time it cached when this loop pass woke, so a timer
  // armed late in a long callback would fire early by the callback's length; count from now.
  event_base_update_cache_time(event_get_base(event_));
  event_add(event_, &tv);
}

void Timer::startPeriodic(std::chrono::microseconds period) {
  assert(period.count() > 0);
  event_del(event_);
  event_assign(event_, event_get_base(event_), -1, EV_PERSIST, &Timer::onFire, this);
  delay_ = period;
  periodic_ = true;
  const timeval tv = toTimeval(period);
  event_base_update_cache_time(event_get_base(event_));
  event_add(event_, &tv);
}

void Timer::stop() {
  event_del(event_);
}

void Timer::restart() {
  if (periodic_) {
    startPeriodic(delay_);
  } else {
    start(delay_);
  }
}

bool Timer::active() const {
  return event_pending(event_, EV_TIMEOUT, nullptr) != 0;
}

void Timer::onFire(int, short, void* self) {
  // Nothing of the Timer is touched after the callback: it may have destroyed the Timer.
  static_cast<Timer*>(self)->callback_();
}

// ---------------------------------------------------------------------------------------------

FdWatcher::FdWatcher(EventLoop& loop, int fd, FdReady interest,
                     std::function<void(FdReady)> callback)
    : fd_(fd), callback_(std::move(callback)) {
  short what = EV_PERSIST;
  if (interest.read) what |= EV_READ;
  if (interest.write) what |= EV_WRITE;
  event_ = event_new(loop.base(), fd, what, &FdWatcher::onReady, this);
  if (event_ == nullptr) {
    MW_ERROR("libevent: cannot create a watcher for fd {}", fd);
    std::abort();
  }
}

FdWatcher::~FdWatcher() {
  event_free(event_);
}

core::Status FdWatcher::start() {
  if (active()) return {};
  if (event_add(event_, nullptr) != 0) {
    return core::Error(fmt::format("fd {}: the event loop cannot watch it", fd_));
  }
  return {};
}

void FdWatcher::stop() {
  event_del(event_);
}

bool FdWatcher::active() const {
  return event_pending(event_, EV_READ | EV_WRITE, nullptr) != 0;
}

void FdWatcher::onReady(int, short what, void* self) {
  // Nothing of the watcher is touched after the callback: it may have destroyed the watcher.
  static_cast<FdWatcher*>(self)->callback_(FdReady{(what & EV_READ) != 0, (what & EV_WRITE) != 0});
}

// ---------------------------------------------------------------------------------------------

SignalHandler::SignalHandler(EventLoop& loop, std::initializer_list<int> signals,
                             std::function<void(int)> callback)
    : callback_(std::move(callback)) {
  for (const int signo : signals) {
    event* ev = evsignal_new(loop.base(), signo, &SignalHandler::onSignal, this);
    if (ev == nullptr || event_add(ev, nullptr) != 0) {
      MW_ERROR("libevent: cannot handle signal {}", signo);
      std::abort();
    }
    events_.push_back(ev);
  }
}

SignalHandler::~SignalHandler() {
  for (auto it = events_.rbegin(); it != events_.rend(); ++it) event_free(*it);
}

void SignalHandler::onSignal(int signo, short, void* self) {
  static_cast<SignalHandler*>(self)->callback_(signo);
}

}  // namespace metawall::net

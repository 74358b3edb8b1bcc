// parallelFor: the one fork-join loop of the libraries and tools (mesh extraction, clustering,
// partitioning, prep). It starts its threads per call and joins them before it returns; a pool
// that lives across calls (the compositor's row bands) is a different thing.
#pragma once

#include <algorithm>
#include <atomic>
#include <cstddef>
#include <exception>
#include <mutex>
#include <system_error>
#include <thread>
#include <type_traits>
#include <vector>

namespace metawall::core {

// std::thread::hardware_concurrency(), or 1 where the system does not say.
inline unsigned hardwareThreads() {
  return std::max(1u, std::thread::hardware_concurrency());
}

// Runs f(i) for every i in [0, n), each exactly once, on up to `threads` threads (0: one per
// hardware thread), the calling thread among them, and returns once every call has finished.
// Never more threads than n; n <= 1 or one thread runs everything on the calling thread, in
// order. Otherwise indices are handed out one at a time in increasing order to whichever thread
// is free, so f must not depend on which thread runs which i. If the system cannot start
// another thread, the threads already running share the work.
//
// f is called as f(i) or, if it takes two arguments, f(i, worker): `worker` in
// [0, min(threads, n)) names the thread (0 is the caller's), for per-thread scratch.
//
// Failure: after the first exception thrown by f, no further index is handed out; calls already
// running finish. Once every thread has joined, that first exception is rethrown on the calling
// thread (later ones are dropped). So f may throw std::bad_alloc like any code on the caller's
// thread.
template <class F>
void parallelFor(size_t n, unsigned threads, F&& f) {
  auto call = [&f](size_t i, unsigned worker) {
    if constexpr (std::is_invocable_v<F&, size_t, unsigned>) {
      f(i, worker);
    } else {
      f(i);
    }
  };
  if (threads == 0) threads = hardwareThreads();
  const size_t workers = std::min<size_t>(threads, n);
  if (workers <= 1) {
    for (size_t i = 0; i < n; ++i) call(i, 0);
    return;
  }
  std::atomic<size_t> next{0};
  std::exception_ptr failure;
  std::mutex failure_mutex;
  auto run = [&](unsigned worker) {
    try {
      for (size_t i = next++; i < n; i = next++) call(i, worker);
    } catch (...) {
      std::lock_guard lock(failure_mutex);
      if (!failure) failure = std::current_exception();
      next = n;  // hand out nothing more
    }
  };
  std::vector<std::thread> pool;
  pool.reserve(workers - 1);  // so that only the thread constructor can throw below
  for (size_t w = 1; w < workers; ++w) {
    try {
      pool.emplace_back(run, static_cast<unsigned>(w));
    } catch (const std::system_error&) {
      break;  // no more threads to be had
    }
  }
  run(0);
  for (std::thread& t : pool) t.join();
  if (failure) std::rethrow_exception(failure);
}

}  // namespace metawall::core

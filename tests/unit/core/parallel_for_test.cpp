#include "metawall/core/parallel_for.h"

#include <gtest/gtest.h>

#include <atomic>
#include <chrono>
#include <cstddef>
#include <mutex>
#include <new>
#include <set>
#include <stdexcept>
#include <thread>
#include <vector>

namespace metawall::core {
namespace {

TEST(ParallelFor, CallsEveryIndexExactlyOnce) {
  for (unsigned threads : {0u, 1u, 2u, 3u, 8u, 64u}) {
    for (size_t n : {size_t{0}, size_t{1}, size_t{2}, size_t{7}, size_t{1000}}) {
      std::vector<std::atomic<int>> calls(n);
      parallelFor(n, threads, [&](size_t i) { ++calls[i]; });
      for (size_t i = 0; i < n; ++i) {
        EXPECT_EQ(calls[i].load(), 1) << "i " << i << " n " << n << " threads " << threads;
      }
    }
  }
}

TEST(ParallelFor, NamesWorkersBelowTheThreadCountAndUsesSeveral) {
  constexpr unsigned kThreads = 4;
  std::mutex mutex;
  std::set<unsigned> workers;
  std::set<std::thread::id> ids;
  parallelFor(64, kThreads, [&](size_t, unsigned worker) {
    // Long enough that every thread gets a turn before the indices run out.
    std::this_thread::sleep_for(std::chrono::milliseconds(2));
    std::lock_guard lock(mutex);
    workers.insert(worker);
    ids.insert(std::this_thread::get_id());
  });
  EXPECT_GT(workers.size(), 1u);
  EXPECT_LE(*workers.rbegin(), kThreads - 1);
  EXPECT_EQ(ids.size(), workers.size());  // one thread per worker index
}

TEST(ParallelFor, NeverStartsMoreThreadsThanIndices) {
  std::mutex mutex;
  std::set<unsigned> workers;
  parallelFor(2, 16, [&](size_t, unsigned worker) {
    std::this_thread::sleep_for(std::chrono::milliseconds(5));
    std::lock_guard lock(mutex);
    workers.insert(worker);
  });
  EXPECT_LE(*workers.rbegin(), 1u);
}

TEST(ParallelFor, OneThreadRunsInOrderOnTheCaller) {
  const auto caller = std::this_thread::get_id();
  std::vector<size_t> order;
  parallelFor(5, 1, [&](size_t i, unsigned worker) {
    EXPECT_EQ(std::this_thread::get_id(), caller);
    EXPECT_EQ(worker, 0u);
    order.push_back(i);
  });
  EXPECT_EQ(order, (std::vector<size_t>{0, 1, 2, 3, 4}));
}

TEST(ParallelFor, RethrowsTheFirstFailureAfterEveryThreadJoined) {
  for (unsigned threads : {1u, 4u}) {
    std::atomic<int> running{0};
    std::atomic<int> started{0};
    std::atomic<int> after_failure_started{0};
    std::atomic<bool> failed{false};
    try {
      parallelFor(1000, threads, [&](size_t i) {
        ++started;
        if (failed) ++after_failure_started;
        ++running;
        std::this_thread::sleep_for(std::chrono::microseconds(200));
        --running;
        if (i == 3) {
          failed = true;
          throw std::runtime_error("index 3");
        }
      });
      ADD_FAILURE() << "no exception with " << threads << " threads";
    } catch (const std::runtime_error& e) {
      EXPECT_STREQ(e.what(), "index 3");
      // Every call had returned when the exception reached the caller.
      EXPECT_EQ(running.load(), 0);
    }
    if (threads == 1) {
      // One thread: nothing after the failing call.
      EXPECT_EQ(after_failure_started.load(), 0);
      EXPECT_EQ(started.load(), 4);
    } else {
      // The loop stops handing out calls once the exception reaches it. Until then (while it
      // unwinds: slow under the sanitizers, 10 calls were seen) the other threads go on, so the
      // bound is on the whole run: far fewer calls than the 1,000 (each sleeps 200 µs).
      EXPECT_LT(started.load(), 500);
    }
  }
}

TEST(ParallelFor, KeepsTheExceptionsType) {
  auto fail_last = [](size_t i) {
    if (i == 9) throw std::bad_alloc();
  };
  EXPECT_THROW(parallelFor(10, 3, fail_last), std::bad_alloc);
}

TEST(ParallelFor, HardwareThreadsIsAtLeastOne) {
  EXPECT_GE(hardwareThreads(), 1u);
}

}  // namespace
}  // namespace metawall::core

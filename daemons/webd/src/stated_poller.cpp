#include "stated_poller.h"

#include <chrono>

#include "metawall/core/log.h"

namespace metawall::webd {

using namespace std::chrono_literals;

StatedPoller::StatedPoller(std::string query_address, std::optional<state::QueryAuth> auth,
                           const std::atomic<int64_t>& active, std::atomic<uint64_t>& failures,
                           std::function<void()> notify)
    : address_(std::move(query_address)),
      auth_(auth),
      active_(active),
      failures_(failures),
      notify_(std::move(notify)),
      thread_([this] { run(); }) {}

StatedPoller::~StatedPoller() {
  stop_ = true;
  thread_.join();
}

std::optional<StatedView> StatedPoller::newerThan(uint64_t generation) {
  std::lock_guard lock(mutex_);
  if (latest_.generation <= generation) return std::nullopt;
  return latest_;
}

void StatedPoller::run() {
  constexpr auto kPeriod = 10ms;  // ~100 Hz: the page shows the gaze within a frame of stated's
  std::optional<state::QueryClient> client;
  bool failing = false;
  auto next = std::chrono::steady_clock::now();
  while (!stop_) {
    if (active_.load() <= 0) {
      client.reset();  // no phone: no query stream held open
      std::this_thread::sleep_for(20ms);
      next = std::chrono::steady_clock::now();
      continue;
    }
    if (!client) {
      auto c = state::QueryClient::connect(address_, 500, auth_);
      if (!c) {
        failures_.fetch_add(1, std::memory_order_relaxed);
        if (!failing) MW_WARN("stated's query endpoint: {} (retrying)", c.error().message());
        failing = true;
        std::this_thread::sleep_for(200ms);
        continue;
      }
      client.emplace(std::move(*c));
    }
    auto snapshot = client->current();
    auto stats = snapshot ? client->stats() : core::Result<v1::StatedStats>(snapshot.error());
    if (!snapshot || !stats) {
      failures_.fetch_add(1, std::memory_order_relaxed);
      if (!failing) {
        MW_WARN("stated's query endpoint: {} (retrying)",
                (!snapshot ? snapshot.error() : stats.error()).message());
      }
      failing = true;
      client.reset();
      std::this_thread::sleep_for(200ms);
      continue;
    }
    if (failing) MW_INFO("stated's query endpoint {} answers again", address_);
    failing = false;
    {
      std::lock_guard lock(mutex_);
      latest_.snapshot = std::move(*snapshot);
      latest_.frame = stats->newest_latched_frame();
      ++latest_.generation;
    }
    notify_();
    next += kPeriod;
    const auto now = std::chrono::steady_clock::now();
    if (next < now) next = now;
    std::this_thread::sleep_until(next);
  }
}

}  // namespace metawall::webd

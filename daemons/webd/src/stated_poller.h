// metawall-webd's view of stated: a thread that asks stated's query endpoint for its current
// state (QueryClient::current, and stats for the newest latched frame) about 100 times a second
// while any phone is paired, and hands each answer to the WebSocket thread through `notify`
// (lws_cancel_service, which wakes lws's loop from any thread). Nothing is asked while no phone
// is paired. A stated that cannot be reached is retried every 200 ms and logged once until it
// answers again.
#pragma once

#include <atomic>
#include <cstdint>
#include <functional>
#include <mutex>
#include <optional>
#include <string>
#include <thread>

#include "metawall/auth/stream_key.h"
#include "metawall/state/query_client.h"
#include "metawall/v1/snapshot.pb.h"

namespace metawall::webd {

struct StatedView {
  v1::Snapshot snapshot;
  uint64_t frame = 0;       // stated's newest latched frame
  uint64_t generation = 0;  // + 1 per answer
};

class StatedPoller {
 public:
  // `active` says whether anyone wants answers (phones paired); `failures` counts failed polls.
  // Starts the thread.
  StatedPoller(std::string query_address, std::optional<state::QueryAuth> auth,
               const std::atomic<int64_t>& active, std::atomic<uint64_t>& failures,
               std::function<void()> notify);
  ~StatedPoller();  // stops and joins
  StatedPoller(const StatedPoller&) = delete;
  StatedPoller& operator=(const StatedPoller&) = delete;

  // The newest answer if it is newer than `generation`; any thread.
  std::optional<StatedView> newerThan(uint64_t generation);

 private:
  void run();

  std::string address_;
  std::optional<state::QueryAuth> auth_;
  const std::atomic<int64_t>& active_;
  std::atomic<uint64_t>& failures_;
  std::function<void()> notify_;
  std::atomic<bool> stop_{false};
  std::mutex mutex_;
  StatedView latest_;
  std::thread thread_;
};

}  // namespace metawall::webd

// The blocking client of metawall-stated's query endpoint (proto/metawall/v1/snapshot.proto), for
// renderers, metawall-ctl and tests: one QueryRequest, one QueryResponse, length-prefixed as
// libs/net framed_stream.h says, over "tcp:HOST:PORT", "HOST:PORT" or "unix:PATH".
#pragma once

#include <cstdint>
#include <string>

#include "metawall/core/result.h"
#include "metawall/net/framed_stream.h"
#include "metawall/v1/snapshot.pb.h"

namespace metawall::state {

// Not thread-safe: one per thread. After a timeout or a broken stream the client is closed (the
// stream may stand in the middle of a frame) and later calls fail; connect again.
class QueryClient {
 public:
  // Connects within `timeout_ms`; each later call must also complete within `timeout_ms`.
  static core::Result<QueryClient> connect(const std::string& address, int timeout_ms);

  // The snapshot latched for `frame` (>= 1): the first request for a frame latches it, every
  // later one gets the same snapshot. Fails when stated refuses (the frame is older than the
  // latched snapshots it keeps) with stated's reason, or on I/O errors.
  core::Result<v1::Snapshot> snapshot(uint64_t frame);
  // The current state, not latched (Snapshot.frame = 0).
  core::Result<v1::Snapshot> current();
  core::Result<v1::StatedStats> stats();
  // Any request; the raw response (for tools that print errors as stated gave them).
  core::Result<v1::QueryResponse> call(const v1::QueryRequest& request);

  const std::string& address() const { return client_.address(); }

 private:
  QueryClient(net::BlockingFramedClient client, int timeout_ms)
      : client_(std::move(client)), timeout_ms_(timeout_ms) {}
  core::Result<v1::Snapshot> snapshotFor(const v1::QueryRequest& request);

  net::BlockingFramedClient client_;
  int timeout_ms_;
  v1::QueryResponse response_;  // reused between calls
};

}  // namespace metawall::state

// The blocking client of metawall-stated's query endpoint (proto/metawall/v1/snapshot.proto), for
// renderers, metawall-ctl and tests: one QueryRequest, one QueryResponse, length-prefixed as
// libs/net framed_stream.h says, over "tcp:HOST:PORT", "HOST:PORT" or "unix:PATH". Where stated
// has the wall's stream key, connect() does the query stream's handshake first (query_gate.h).
#pragma once

#include <cstdint>
#include <optional>
#include <string>

#include "metawall/auth/handshake.h"
#include "metawall/core/result.h"
#include "metawall/net/framed_stream.h"
#include "metawall/v1/snapshot.pb.h"

namespace metawall::state {

// Who the client is, for a stated that requires the wall's stream key: `key` (which must outlive
// connect(); nullptr: no handshake), the client's party (RENDERER with its id, or TOOL), and the
// fingerprint of the wall file (wall::wallFingerprint).
struct QueryAuth {
  const auth::StreamKey* key;
  auth::Party self;
  uint64_t wall_fingerprint;
};

// Not thread-safe: one per thread. After a timeout or a broken stream the client is closed (the
// stream may stand in the middle of a frame) and later calls fail; connect again.
class QueryClient {
 public:
  // Connects within `timeout_ms`; each later call must also complete within `timeout_ms`. With
  // `auth`, the handshake runs within connect (the hello, stated's challenge checked as the
  // party dialled, {STATED, 0}, proving the key, then the proof), each step within
  // `timeout_ms`; connect fails with stated's reason when stated refuses ("stated
  // tcp:127.0.0.1:7000 refused the handshake: authentication failed: ..."), or with the
  // client's own when stated fails its check ("... does not hold the wall's stream key").
  // Without `auth` no handshake is made: a stated that requires the key then answers the first
  // query with an error (kAuthenticateFirst) and closes the stream.
  static core::Result<QueryClient> connect(const std::string& address, int timeout_ms,
                                           std::optional<QueryAuth> auth = std::nullopt);

  // The snapshot latched for `frame` (>= 1): the first request for a frame latches it, every
  // later one gets the same snapshot. Fails when stated refuses (the frame is older than the
  // latched snapshots it keeps) with stated's reason, or on I/O errors.
  core::Result<v1::Snapshot> snapshot(uint64_t frame);
  // The snapshot latched for `frame` (>= 1) if stated has one, else the current state
  // (Snapshot.frame = 0); latches nothing (tools: a peek never changes what renderers see).
  core::Result<v1::Snapshot> peek(uint64_t frame);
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
  core::Status handshake(const QueryAuth& auth);

  net::BlockingFramedClient client_;
  int timeout_ms_;
  v1::QueryResponse response_;  // reused between calls
};

}  // namespace metawall::state

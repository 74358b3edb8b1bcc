#include "metawall/state/query_client.h"

#include <fmt/format.h>

namespace metawall::state {

core::Result<QueryClient> QueryClient::connect(const std::string& address, int timeout_ms,
                                               std::optional<QueryAuth> auth) {
  auto client = net::BlockingFramedClient::connect(address, std::chrono::milliseconds(timeout_ms));
  if (!client) return client.error().context("stated query");
  QueryClient query(std::move(*client), timeout_ms);
  if (auth && auth->key != nullptr) {
    if (auto s = query.handshake(*auth); !s) return s.error();
  }
  return query;
}

core::Status QueryClient::handshake(const QueryAuth& auth) {
  auth::ClientHandshake handshake(*auth.key, auth.self, auth.wall_fingerprint,
                                  auth::Party{v1::Hello::STATED, 0});
  const auto refused = [&](const std::string& why) {
    core::Error error(fmt::format("stated {} refused the handshake: {}", address(), why));
    client_.close();
    return error;
  };
  v1::QueryRequest request;
  // A tool or a renderer asking stated names no frame of its own.
  *request.mutable_hello() = std::move(*handshake.hello(0).mutable_hello());
  if (auto s = client_.call(request, response_, std::chrono::milliseconds(timeout_ms_)); !s) {
    return s.error().context("stated query handshake");
  }
  if (response_.has_error()) return refused(response_.error());
  if (!response_.has_challenge()) return refused("its answer to the hello holds no challenge");
  request.Clear();
  if (auto refusal = handshake.onChallenge(response_.challenge(), *request.mutable_proof())) {
    core::Error error(fmt::format("stated {}: {}", address(), refusal->message));
    client_.close();
    return error;
  }
  if (auto s = client_.call(request, response_, std::chrono::milliseconds(timeout_ms_)); !s) {
    return s.error().context("stated query handshake");
  }
  if (response_.has_error()) return refused(response_.error());
  if (!response_.authenticated()) return refused("its answer to the proof is not authenticated");
  return {};
}

core::Result<v1::QueryResponse> QueryClient::call(const v1::QueryRequest& request) {
  v1::QueryResponse response;
  if (auto s = client_.call(request, response, std::chrono::milliseconds(timeout_ms_)); !s) {
    return s.error().context("stated query");
  }
  return response;
}

core::Result<v1::Snapshot> QueryClient::snapshotFor(const v1::QueryRequest& request) {
  if (auto s = client_.call(request, response_, std::chrono::milliseconds(timeout_ms_)); !s) {
    return s.error().context("stated query");
  }
  if (response_.has_error()) {
    return core::Error(fmt::format("stated {}: {}", client_.address(), response_.error()));
  }
  if (!response_.has_snapshot()) {
    return core::Error(fmt::format("stated {}: response holds no snapshot", client_.address()));
  }
  v1::Snapshot snapshot;
  snapshot.Swap(response_.mutable_snapshot());
  return snapshot;
}

core::Result<v1::Snapshot> QueryClient::snapshot(uint64_t frame) {
  if (frame == 0) return core::Error("stated query: snapshot frames start at 1");
  v1::QueryRequest request;
  request.set_snapshot_frame(frame);
  return snapshotFor(request);
}

core::Result<v1::Snapshot> QueryClient::peek(uint64_t frame) {
  if (frame == 0) return core::Error("stated query: snapshot frames start at 1");
  v1::QueryRequest request;
  request.set_peek_frame(frame);
  return snapshotFor(request);
}

core::Result<v1::Snapshot> QueryClient::current() {
  v1::QueryRequest request;
  request.set_current(true);
  return snapshotFor(request);
}

core::Result<v1::StatedStats> QueryClient::stats() {
  v1::QueryRequest request;
  request.set_stats(true);
  if (auto s = client_.call(request, response_, std::chrono::milliseconds(timeout_ms_)); !s) {
    return s.error().context("stated query");
  }
  if (response_.has_error()) {
    return core::Error(fmt::format("stated {}: {}", client_.address(), response_.error()));
  }
  if (!response_.has_stats()) {
    return core::Error(fmt::format("stated {}: response holds no stats", client_.address()));
  }
  return response_.stats();
}

}  // namespace metawall::state

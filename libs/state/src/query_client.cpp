#include "metawall/state/query_client.h"

#include <fmt/format.h>

namespace metawall::state {

core::Result<QueryClient> QueryClient::connect(const std::string& address, int timeout_ms) {
  auto client = net::BlockingFramedClient::connect(address, std::chrono::milliseconds(timeout_ms));
  if (!client) return client.error().context("stated query");
  return QueryClient(std::move(*client), timeout_ms);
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

#include "metawall/state/query_gate.h"

#include <algorithm>

#include <fmt/format.h>

#include "metawall/state/snapshot_latch.h"

namespace metawall::state {

QueryGate::Decision QueryGate::refuse(std::string label, std::string message,
                                      v1::QueryResponse& reply) {
  reply.Clear();
  reply.set_error(message);
  return {Action::kReplyAndClose, auth::Refusal{std::move(label), std::move(message)}};
}

QueryGate::Decision QueryGate::onRequest(const v1::QueryRequest& request,
                                         v1::QueryResponse& reply) {
  const auto query = request.query_case();
  if (query != v1::QueryRequest::kHello && query != v1::QueryRequest::kProof) {
    // The hot path: a renderer's snapshot request on an open or authenticated stream.
    if (access_.key == nullptr || !access_.require_key || authenticated()) return {};
    return refuse("unauthenticated", kAuthenticateFirst, reply);
  }
  if (access_.key == nullptr) return refuse("no_key", kNoStreamKey, reply);
  if (query == v1::QueryRequest::kHello) {
    if (handshake_) return refuse("protocol", "a second hello on one query stream", reply);
    // The query stream's hello names no frame of stated's; last_frame is bounded as everywhere.
    handshake_.emplace(*access_.key, auth::Party{v1::Hello::STATED, 0}, access_.wall_fingerprint,
                       kMaxFrameNumber);
    reply.Clear();
    if (auto refusal = handshake_->onHello(request.hello(), *reply.mutable_challenge())) {
      return refuse(std::move(refusal->label), std::move(refusal->message), reply);
    }
    client_ = auth::Party{request.hello().role(), request.hello().id()};
    const bool renderer = client_.role == v1::Hello::RENDERER &&
                          std::find(access_.renderer_ids.begin(), access_.renderer_ids.end(),
                                    client_.id) != access_.renderer_ids.end();
    if (!renderer && client_.role != v1::Hello::TOOL) {
      return refuse("role",
                    fmt::format("{} may not query stated: the wall's renderers and tools may",
                                auth::partyName(client_)),
                    reply);
    }
    return {Action::kReply, std::nullopt};
  }
  if (!handshake_) return refuse("protocol", "a proof before the hello", reply);
  if (auto refusal = handshake_->onProof(request.proof())) {
    return refuse(std::move(refusal->label), std::move(refusal->message), reply);
  }
  reply.Clear();
  reply.set_authenticated(true);
  return {Action::kReply, std::nullopt};
}

}  // namespace metawall::state

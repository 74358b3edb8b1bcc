// QueryGate: who may query stated, decided per query stream (proto/metawall/v1/snapshot.proto;
// docs/SECURITY.md). Where stated has the wall's stream key, a stream opens with the streams'
// handshake (libs/auth handshake.h) carried in QueryRequest / QueryResponse:
//
//   client                                      stated
//   QueryRequest{hello}  (role, id, nonce)  ->
//                                           <-  QueryResponse{challenge} (STATED 0, its proof)
//   QueryRequest{proof}                     ->
//                                           <-  QueryResponse{authenticated: true}
//
// and only then may it query. Whom stated accepts: the wall's renderers (role RENDERER with one
// of the wall's renderer ids) and tools (role TOOL, any id: metawall-ctl, metawall-launch).
//
// What the gate answers:
//   - a stated without a key (QueryAccess::key nullptr) serves every query; a hello or proof is
//     answered with an error ("this stated has no stream key") and the stream closed;
//   - with a key, a failed handshake (the refusals of handshake.h, or "role") and any query
//     before the handshake ended ("unauthenticated") are answered with an error and the stream
//     closed; the Decision says why, for the counter metawall_auth_failures_total{reason};
//   - with a key and require_key false (stated --open-queries) queries are served without a
//     handshake, and a client that shakes hands all the same is answered as above.
// What follows the handshake is not authenticated per message (handshake.h says why that is
// enough). Pure: no sockets, no clock. Threads: one gate per stream, on stated's loop thread.
#pragma once

#include <cstdint>
#include <optional>
#include <vector>

#include "metawall/auth/handshake.h"
#include "metawall/v1/snapshot.pb.h"

namespace metawall::state {

// What stated accepts on its query streams; outlives every gate that refers to it.
struct QueryAccess {
  const auth::StreamKey* key = nullptr;  // stated's stream key; nullptr: none (queries are open)
  bool require_key = true;               // false: queries need no handshake (--open-queries)
  uint64_t wall_fingerprint = 0;         // wall::wallFingerprint of stated's wall
  std::vector<uint32_t> renderer_ids;    // the wall's renderers
};

// The error stated answers a query with before the handshake.
inline constexpr const char* kAuthenticateFirst =
    "authenticate first: this stated requires the wall's stream key";
// The error a stated without a key answers a hello or proof with.
inline constexpr const char* kNoStreamKey = "this stated has no stream key";

class QueryGate {
 public:
  // `access` must outlive the gate.
  explicit QueryGate(const QueryAccess& access) : access_(access) {}

  enum class Action {
    kServe,          // a query the stream may make: StateService answers it
    kReply,          // a step of the handshake: send `reply`
    kReplyAndClose,  // send `reply` (an error), then close the stream
  };
  struct Decision {
    Action action = Action::kServe;
    // With kReplyAndClose: why, for the counter (refusal.label) and the log (refusal.message).
    std::optional<auth::Refusal> refusal;
  };
  // Judges one request of this stream; for kReply and kReplyAndClose fills `reply` (cleared
  // first), otherwise leaves it alone. Allocates nothing when it serves.
  Decision onRequest(const v1::QueryRequest& request, v1::QueryResponse& reply);

  // The handshake ended with the client's proof.
  bool authenticated() const { return handshake_ && handshake_->proven(); }
  // Whom the client said it is (valid once a hello was accepted).
  auth::Party client() const { return client_; }

 private:
  Decision refuse(std::string label, std::string message, v1::QueryResponse& reply);

  const QueryAccess& access_;
  std::optional<auth::ServerHandshake> handshake_;
  auth::Party client_;
};

}  // namespace metawall::state

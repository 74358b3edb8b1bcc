// One compositor stream as a renderer sees it: the handshake that opens it (proto/metawall/v1/
// stream.proto; libs/auth handshake.h) and what each message from the compositor means after it
// (docs/ARCHITECTURE.md data flow step 2: the master's Grants).
//
// The renderer is the connecting side: it says Hello (when HelloGate says so), the compositor
// answers Challenge, and the renderer checks that the answer comes from the compositor it
// dialled and proves the wall's stream key before it answers Proof. From then on the stream is
// up: fragments go on it, and the master's Grants are taken. Before that nothing but the
// Challenge is accepted: a Grant before the proof is a protocol error, so a fake master (one
// without the key) can neither start a frame nor move what the renderer reports as its newest
// frame. After the proof, a Grant from a compositor that is not the master is dropped.
//
// Pure: no sockets, no clock, no counters; the caller sends, counts, logs and closes as the
// Outcome says. Threads: one owner.
#pragma once

#include <cstdint>
#include <string>

#include "metawall/auth/handshake.h"
#include "metawall/auth/stream_key.h"
#include "metawall/v1/stream.pb.h"

namespace metawall::renderd {

class CompositorSession {
 public:
  // Renderer `renderer_id` of the wall with `wall_fingerprint`, dialling compositor
  // `compositor_id` (0: the master). `key` must outlive the session.
  CompositorSession(const auth::StreamKey& key, uint32_t renderer_id, uint32_t compositor_id,
                    uint64_t wall_fingerprint);

  // The stream (re)connected, or was closed: nothing said on it yet, nothing proven.
  void reset();
  // The Hello to send now, announcing `last_frame` (the newest frame granted or drawn); a fresh
  // nonce each time.
  v1::StreamMessage hello(uint64_t last_frame);

  // What the caller does about one message from the compositor.
  struct Outcome {
    enum class Action {
      // Send `reply` (our Proof): the compositor proved itself and the stream is up from now on.
      kSendProof,
      // `grant` is the master's, on a proven stream: hand it to the GrantQueue.
      kGrant,
      // Drop the message and count `label` (metawall_renderer_input_dropped_total); the stream
      // stays up.
      kDrop,
      // A protocol error: count `label` as for kDrop, log `detail`, close the stream (it
      // reconnects with its backoff).
      kClose,
      // The handshake failed on our side: send `reply` (Refused, saying `detail`), count `label`
      // (metawall_auth_failures_total{reason}), log `detail`, close the stream.
      kRefuse,
      // The compositor refused us (`detail` is its reason): count `label` ("refused") as for
      // kRefuse, log "<compositor> refused us: <detail>", close the stream.
      kRefused,
    };
    Action action = Action::kDrop;
    std::string label;
    std::string detail;
    v1::StreamMessage reply;           // kSendProof, kRefuse
    const v1::Grant* grant = nullptr;  // kGrant: points into the message given to onMessage
  };
  // Judges one parsed message. Precondition: the stream is open and reset() was called when it
  // (re)connected.
  Outcome onMessage(const v1::StreamMessage& message);

  // True once the compositor proved itself and our Proof is sent: only then may fragments go on
  // the stream and Grants come from it.
  bool up() const { return up_; }
  // "compositor 0", for logs.
  const std::string& name() const { return name_; }

 private:
  auth::ClientHandshake handshake_;
  uint32_t compositor_id_;
  std::string name_;
  bool said_hello_ = false;
  bool up_ = false;
};

}  // namespace metawall::renderd

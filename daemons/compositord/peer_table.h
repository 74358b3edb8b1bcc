// PeerTable: the streams a compositor accepts (proto/metawall/v1/stream.proto; docs/ARCHITECTURE.md
// data flow steps 2, 6 and 8). Renderers open one to every compositor and send Fragments; the
// other compositors open one to the master and send SwapReadys. The table takes each accepted
// stream from its first message on:
//
//   Handshake (libs/auth handshake.h, docs/SECURITY.md). The first message must be a Hello that
//   auth::ServerHandshake accepts (version, wall, last frame, nonce) and that names a peer this
//   compositor takes (checkPeer: a renderer or a compositor, and its id); the table answers
//   Challenge. The next must be the Proof of the wall's stream key. Only then is the peer joined:
//   on_joined runs, and it gets what is sent to all. Anything else before the Proof closes the
//   stream, and a stream that has not proved itself 5 s after its accept is closed
//   (reapUnproven). A refused handshake is answered with Refused (its reason in words), counted
//   in auth_failures_total and streams_closed_total under its label, and logged rate-limited.
//   The labels: auth::Refusal's (version, wall, last_frame, nonce, bad_proof), "protocol" for
//   a message out of turn, "unexpected_peer" for a peer this compositor does not take
//   (checkPeer), "refused" when the client refused our Challenge (nothing is answered), and
//   "no_hello" / "timeout" for a stream reapUnproven closes.
//   Strangers held at once. At most `max_unproven` streams that have not proved themselves
//   (waiting for Hello or Proof, or closing after a refusal) are held at once; a stream accepted
//   beyond them is closed at once, before it is read, counted in connections_refused_total as
//   "unproven_cap" and logged rate-limited. A joined peer never counts against it: a flood of
//   strangers cannot touch the streams of peers that joined, though a peer that connects anew
//   meanwhile is one more stranger, refused until its Reconnector's next try finds room.
//   Output. Every stream is accepted with the daemon's output budget
//   (net::FramedOptions::max_pending_bytes): a peer that stops reading its grants is closed as
//   "slow_reader" (streams_closed_total) and leaves like any closed peer.
//   Replacement. A restarted peer may come back before its old stream timed out: a second stream
//   for an id already joined replaces the old one (closed, with no leave in between) only once
//   it has proved itself, and the log says so. An unproven stream displaces nothing.
//   After the handshake a renderer sends only Fragments of its own id that pass
//   pixels::validateFragment, a compositor only its own SwapReadys.
//   Bad input (an unparseable message, a message out of protocol, a bad fragment) closes that
//   stream only: counted in streams_closed_total by reason, logged rate-limited
//   (docs/ARCHITECTURE.md "Style").
//
// What the peers say reaches the daemon as Events. A closed stream's object is erased from a
// loop timer, never from inside its own callback.
//
// Threads: the loop's thread; every event runs there, from inside a stream's callback or a call
// of this class.
#pragma once

#include <cstdint>
#include <functional>
#include <map>
#include <memory>
#include <optional>
#include <span>
#include <string>
#include <string_view>
#include <vector>

#include "compositor_metrics.h"
#include "metawall/auth/handshake.h"
#include "metawall/auth/stream_key.h"
#include "metawall/core/log.h"
#include "metawall/core/result.h"
#include "metawall/net/event_loop.h"
#include "metawall/net/framed_stream.h"
#include "metawall/pixels/fragment_codec.h"
#include "metawall/v1/stream.pb.h"

namespace metawall::compositord {

enum class PeerRole { kRenderer, kCompositor };

struct PeerId {
  PeerRole role = PeerRole::kRenderer;
  uint32_t id = 0;
  bool operator==(const PeerId&) const = default;
};

// Whom a compositor takes streams from. The handshake checks the rest of a Hello (the version,
// the wall, the last frame, the nonce: auth::ServerHandshake::onHello).
struct HelloPolicy {
  uint64_t wall_fingerprint = 0;    // Hello.wall_fingerprint must equal it (wall::wallFingerprint)
  std::vector<uint32_t> renderers;  // the renderer ids accepted, sorted
  // The wall's number of compositors: compositors 1 .. compositors - 1 are accepted, and only
  // when accepts_compositors (the master).
  uint32_t compositors = 0;
  bool accepts_compositors = false;
};

// "renderer 3 (127.0.0.1:50123)" or "compositor 2 (...)", for logs.
std::string peerName(PeerId peer, const net::FramedConnection& stream);

// The peer a Hello names if `policy` takes it, else why not, in words for the log and the
// Refused message ("renderer 7 is not expected here"). Looks at the role and the id only. Pure.
core::Result<PeerId> checkPeer(const v1::Hello& hello, const HelloPolicy& policy);

class PeerTable {
 public:
  struct Events {
    // `peer` proved itself on `stream` (again, after a replacement), which stays valid during
    // the call (for what the peer must get at once), having seen frames up to `last_frame`.
    std::function<void(PeerId peer, uint64_t last_frame, net::FramedConnection& stream)> on_joined;
    // A peer that had joined left: its stream ended or was closed for bad input. Not called for
    // a stream that a newer one of the same peer replaced.
    std::function<void(PeerId peer)> on_left;
    // A fragment from a renderer's own stream, validated against the table's limits; the
    // handler may move from it. `bytes`: its serialized size.
    std::function<void(v1::Fragment& fragment, size_t bytes)> on_fragment;
    // Compositor `id` composited `frame`.
    std::function<void(uint32_t id, uint64_t frame)> on_swap_ready;
  };

  // `key`: the wall's stream key every peer must prove; `self_id`: this compositor's id, which
  // its Challenges name. `limits`: what a fragment may carry (validateFragment). A stream that
  // ends by itself is counted in streams_closed_total under net::closeReasonName of its reason.
  // `loop`, `key` and `metrics` must outlive the table. `max_unproven` (>= 1): the streams held
  // at once that have not proved themselves (see above).
  PeerTable(net::EventLoop& loop, const auth::StreamKey& key, uint32_t self_id, HelloPolicy policy,
            pixels::FragmentLimits limits, CompositorMetrics& metrics, Events events,
            size_t max_unproven = kDefaultMaxUnproven);
  static constexpr size_t kDefaultMaxUnproven = 64;
  PeerTable(const PeerTable&) = delete;
  PeerTable& operator=(const PeerTable&) = delete;

  // A stream the listener accepted at monotonic time `now_us` (net::nowUs()); closed at once
  // when `max_unproven` unproven streams are held already.
  void accept(std::unique_ptr<net::FramedConnection> stream, int64_t now_us);
  // Refuses every stream that has not finished the handshake within 5 s of its accept, at
  // `now_us`: counted as "no_hello" when it said nothing, "timeout" when it gave no Proof.
  void reapUnproven(int64_t now_us);

  // Sends `message` to every joined peer's stream (a grant), or to the compositors' only (a swap
  // release). A stream whose send fails is left to its own close.
  void sendToAll(const v1::StreamMessage& message);
  void sendToCompositors(const v1::StreamMessage& message);
  // Closes joined `peer`'s stream for input the daemon found out of protocol (a SwapReady of a
  // frame never granted): counted in streams_closed_total under `label`, logged rate-limited
  // with `reason`; on_left follows. May be called from inside an event of that stream. Does
  // nothing for a peer that is not joined.
  void closePeer(PeerId peer, std::string_view label, std::string_view reason);

  // Peers that joined (proved themselves) and have not left.
  size_t renderers() const { return renderer_keys_.size(); }
  size_t compositors() const { return compositor_keys_.size(); }
  // Bytes queued on every open stream, not yet written.
  size_t pendingBytes() const;
  // Open streams that have not proved themselves (waiting for Hello or Proof, or closing).
  size_t unproven() const;

 private:
  enum class Stage {
    kHello,    // accepted; its first message must be Hello
    kProof,    // challenged; its next message must be Proof
    kJoined,   // proved itself and joined, not replaced
    kClosing,  // refused: its Refused is leaving, then it is closed; input is ignored
    kGone,     // closed or replaced, waiting to be erased
  };
  struct Peer {
    std::unique_ptr<net::FramedConnection> stream;
    Stage stage = Stage::kHello;
    PeerId id;  // from the Hello on (kProof)
    std::optional<auth::ServerHandshake> handshake;
    int64_t accepted_us = 0;
    int64_t closing_since_us = 0;    // kClosing
    uint32_t max_message_bytes = 0;  // the stream's own limit, restored once it joined
  };

  void onMessage(uint64_t key, std::span<const std::byte> data);
  void onClosed(uint64_t key, const net::StreamClosed& closed);
  void onHello(Peer& peer, const v1::Hello& hello);
  void onProof(uint64_t key, Peer& peer, const v1::Proof& proof);
  void join(uint64_t key, Peer& peer);
  void onFragment(uint64_t key, Peer& peer, v1::Fragment& fragment, size_t bytes);
  // Closes `peer`'s stream for bad input, counted under `label`.
  void drop(uint64_t key, Peer& peer, std::string_view label, std::string_view reason);
  // Refuses `peer`'s handshake: sends Refused with the refusal's message, counts its label in
  // auth_failures_total and streams_closed_total, logs it, and closes the stream once the
  // Refused has left (closeLater).
  void refuse(Peer& peer, const auth::Refusal& refusal);
  // Stops taking `peer`'s input and closes its stream once what is queued on it has been
  // written, or after 0.5 s at the latest.
  void closeLater(Peer& peer);
  // Closes the streams of refused peers whose Refused has been written (flush_timer_).
  void closeRefused();
  // Takes a closed (or replaced) stream out of the table: on_left if it had joined, and erasure
  // from the loop.
  void forget(uint64_t key, Peer& peer);
  void eraseLater(uint64_t key);
  void eraseDead();
  std::map<uint32_t, uint64_t>& keysOf(PeerRole role);
  std::string nameOf(const Peer& peer) const;

  const auth::StreamKey& key_;
  auth::Party self_;
  HelloPolicy policy_;
  pixels::FragmentLimits limits_;
  CompositorMetrics& metrics_;
  Events events_;
  std::map<uint64_t, Peer> peers_;
  uint64_t next_key_ = 1;
  std::map<uint32_t, uint64_t> renderer_keys_;    // renderer id → key of its stream
  std::map<uint32_t, uint64_t> compositor_keys_;  // compositor id → key of its stream
  std::vector<uint64_t> dead_;                    // closed, erased from the loop
  v1::StreamMessage scratch_;                     // parsed input, reused
  core::RateLimitedLog bad_input_log_{5.0, 20.0};
  size_t max_unproven_;
  core::RateLimitedLog refused_log_{1.0, 5.0};
  size_t closing_ = 0;      // peers in Stage::kClosing
  net::Timer flush_timer_;  // runs while closing_ > 0
  net::Timer erase_timer_;  // last, so it goes first on destruction
};

}  // namespace metawall::compositord

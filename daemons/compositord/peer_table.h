// PeerTable: the streams a compositor accepts (proto/metawall/v1/stream.proto; docs/ARCHITECTURE.md
// data flow steps 2, 6 and 8). Renderers open one to every compositor and send Fragments; the
// other compositors open one to the master and send SwapReadys. The table takes each accepted
// stream from its first message on:
//
//   Hello. The first message must be a Hello that checkHello accepts; it names the peer (a
//   renderer or a compositor, and its id). A stream that says no Hello within 5 s is closed
//   (reapSilent).
//   Replacement. A restarted peer may say Hello before its old stream timed out: the new stream
//   wins and the old one is closed, with no leave in between.
//   After Hello a renderer sends only Fragments of its own id that pass pixels::validateFragment,
//   a compositor only its own SwapReadys.
//   Bad input (an unparseable message, a bad Hello, a message out of protocol, a bad fragment)
//   closes that stream only: counted in streams_closed_total by reason, logged rate-limited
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
#include <span>
#include <string>
#include <string_view>
#include <vector>

#include "compositor_metrics.h"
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

// Whom a compositor takes Hellos from.
// Beyond the checks of every Hello (daemon::checkHello: version, wall, last frame):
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

// The peer a Hello announces, or why its stream is closed (a reason for the log line, e.g.
// "renderer 7 is not expected here"). Checks the version, the wall fingerprint, that last_frame
// is at most pacing::kMaxFrameNumber, then the role and id.
core::Result<PeerId> checkHello(const v1::Hello& hello, const HelloPolicy& policy);

class PeerTable {
 public:
  struct Events {
    // `peer` said an acceptable Hello (again, after a replacement) on `stream`, which stays
    // valid during the call (for what the peer must get at once), having seen frames up to
    // `last_frame`.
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

  // `limits`: what a fragment may carry (validateFragment). A stream that ends by itself is
  // counted in streams_closed_total under net::closeReasonName of its reason. `loop` and
  // `metrics` must outlive the table.
  PeerTable(net::EventLoop& loop, HelloPolicy policy, pixels::FragmentLimits limits,
            CompositorMetrics& metrics, Events events);
  PeerTable(const PeerTable&) = delete;
  PeerTable& operator=(const PeerTable&) = delete;

  // A stream the listener accepted at monotonic time `now_us` (net::nowUs()).
  void accept(std::unique_ptr<net::FramedConnection> stream, int64_t now_us);
  // Closes every stream that has said no Hello within 5 s of its accept, at `now_us`.
  void reapSilent(int64_t now_us);

  // Sends `message` to every open stream that said Hello (a grant), or to the compositors' only
  // (a swap release). A stream whose send fails is left to its own close.
  void sendToAll(const v1::StreamMessage& message);
  void sendToCompositors(const v1::StreamMessage& message);

  // Peers that said Hello and have not left.
  size_t renderers() const { return renderer_keys_.size(); }
  size_t compositors() const { return compositor_keys_.size(); }
  // Bytes queued on every open stream, not yet written.
  size_t pendingBytes() const;

 private:
  struct Peer {
    std::unique_ptr<net::FramedConnection> stream;
    bool joined = false;  // said Hello, not replaced, not closed
    PeerId id;
    int64_t accepted_us = 0;
  };

  void onMessage(uint64_t key, std::span<const std::byte> data);
  void onClosed(uint64_t key, const net::StreamClosed& closed);
  void onHello(uint64_t key, Peer& peer, const v1::Hello& hello);
  void onFragment(uint64_t key, Peer& peer, v1::Fragment& fragment, size_t bytes);
  // Closes `peer`'s stream for bad input, counted under `label`.
  void drop(uint64_t key, Peer& peer, std::string_view label, std::string_view reason);
  // Takes a closed (or replaced) stream out of the table: on_left if it had joined, and erasure
  // from the loop.
  void forget(uint64_t key, Peer& peer);
  void eraseLater(uint64_t key);
  void eraseDead();
  std::map<uint32_t, uint64_t>& keysOf(PeerRole role);
  std::string nameOf(const Peer& peer) const;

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
  net::Timer erase_timer_;  // last, so it goes first on destruction
};

}  // namespace metawall::compositord

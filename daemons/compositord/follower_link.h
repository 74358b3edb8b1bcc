// FollowerLink: a follower compositor's stream to the master (docs/ARCHITECTURE.md data flow
// steps 2 and 8). It keeps one framed stream up with net::Reconnector (backoff after every loss),
// opens each new stream with the handshake on the wall's stream key (libs/auth handshake.h,
// docs/SECURITY.md), reads the master's Grants and SwapReleases off it, and carries this
// compositor's SwapReadys the other way. What to do with a grant is FollowerPacing's
// (follower_pacing.h); what to resend on a new stream is the daemon's.
//
// The handshake. At connect the link says Hello (as compositor `self_id`, with the newest frame
// the daemon saw); the master must answer a Challenge that proves it is compositor 0 and holds
// the key (auth::ClientHandshake::onChallenge); the link answers Proof and only then is the
// stream established: on_established runs, isConnected() turns true and send() sends. A Grant or
// SwapRelease before that is a protocol error. A master that fails its proof, or a protocol
// error, is counted in auth_failures_total under its label ("bad_server", "protocol"), logged
// rate-limited and answered with Refused; a Refused from the master is logged with its reason
// and counted as "refused". Either way the stream is dropped and the link connects again after the
// Reconnector's backoff (net::Reconnector::reconnect), which doubles with each failure in a row.
//
// Bad input from the master once established (an unparseable or unexpected message) is dropped,
// counted in input_dropped_total ("master_unparseable", "master_protocol") and logged
// rate-limited; a lost stream is counted in streams_closed_total as "master_" + its close label.
//
// Threads: the loop's thread; the callbacks run there.
#pragma once

#include <chrono>
#include <cstdint>
#include <functional>
#include <memory>
#include <span>
#include <string>

#include "compositor_metrics.h"
#include "metawall/auth/handshake.h"
#include "metawall/auth/stream_key.h"
#include "metawall/core/log.h"
#include "metawall/core/result.h"
#include "metawall/net/event_loop.h"
#include "metawall/net/framed_stream.h"
#include "metawall/v1/stream.pb.h"

namespace metawall::compositord {

class FollowerLink {
 public:
  struct Callbacks {
    // Asked at each new stream, for its Hello: the newest frame this compositor composited,
    // presented or was granted (Hello.last_frame), so that a restarted master numbers after it.
    std::function<uint64_t()> last_frame;
    // The master proved itself on a new stream and the link is established: resend what the
    // master may lack.
    std::function<void()> on_established;
    // The master granted `frame` with compositing deadline `deadline_us` (its wall clock).
    std::function<void(uint64_t frame, uint64_t deadline_us)> on_grant;
    // The master released `frame` at its `release_time_us`; `receipt_us` is this compositor's
    // wall clock when the release was read.
    std::function<void(uint64_t frame, uint64_t release_time_us, uint64_t receipt_us)> on_release;
  };

  struct Identity {
    const auth::StreamKey* key = nullptr;  // the wall's stream key; must outlive the link
    uint32_t self_id = 0;                  // this compositor's id (not 0)
    uint64_t wall_fingerprint = 0;         // wall::wallFingerprint of the wall
  };

  // Starts connecting to `master_address` (the first attempt is made from the loop). Fails only
  // when the address does not parse. `loop` and `metrics` must outlive the link. `framed`: the
  // stream's options (the daemon's output budget: a master that stops reading SwapReadys is
  // dropped as "master_slow_reader" and dialled again).
  static core::Result<std::unique_ptr<FollowerLink>> connect(
      net::EventLoop& loop, std::string master_address, Identity identity,
      CompositorMetrics& metrics, Callbacks callbacks, net::FramedOptions framed = {});
  FollowerLink(const FollowerLink&) = delete;
  FollowerLink& operator=(const FollowerLink&) = delete;

  // True while a stream is established (the master proved itself and was sent our Proof).
  bool isConnected() const;
  // Sends on the established stream; false (nothing queued) while there is none.
  bool send(const v1::StreamMessage& message);
  // Bytes queued for the master, not yet written (0 without a stream).
  size_t pendingBytes();
  const std::string& masterAddress() const { return master_address_; }

 private:
  enum class Stage {
    kConnecting,   // no stream yet, or it was lost or dropped: the Reconnector is at work
    kChallenge,    // said Hello; the master's Challenge is next
    kEstablished,  // the handshake is done
    kFailed,       // refused: the stream is dropped when drop_timer_ fires (its Refused leaves)
  };

  FollowerLink(net::EventLoop& loop, std::string master_address, Identity identity,
               CompositorMetrics& metrics, Callbacks callbacks);
  void onConnected();
  void onMessage(std::span<const std::byte> data);
  void onClosed(const net::StreamClosed& closed);
  // Counts `label`, logs `message`, answers Refused unless the master refused us, and drops the
  // stream a little later (drop); the Reconnector dials again after its backoff.
  void fail(std::string_view label, std::string_view message, bool answer);
  void drop();

  std::string master_address_;
  CompositorMetrics& metrics_;
  Callbacks callbacks_;
  auth::ClientHandshake handshake_;
  Stage stage_ = Stage::kConnecting;
  v1::StreamMessage scratch_;  // parsed input, reused
  core::RateLimitedLog bad_input_log_{5.0, 20.0};
  std::string drop_reason_;  // the label of the failure that drop() acts on
  std::unique_ptr<net::Reconnector> reconnector_;
  net::Timer drop_timer_;  // last, so it goes first on destruction
};

}  // namespace metawall::compositord

// A renderer's client of stated's query endpoint (docs/ARCHITECTURE.md data flow step 3): asks
// for the snapshot of each granted frame (the first request for frame N latches it, so every
// renderer draws the same gaze and view) and keeps the newest snapshot that arrived, the state a
// frame without its own snapshot is drawn with (the default view before any).
//
// One framed stream (QueryRequest out, QueryResponse in) that reconnects with backoff (20 ms
// doubling to 250 ms: frames drawn meanwhile lack their state), so the renderer survives restarts
// of stated. stated answers a stream's requests in order, so each
// answer is for the oldest frame asked and not yet answered; when the stream is lost, every
// request still open gets "stated_unreachable" at once.
//
// Each stream opens with the streams' handshake on the wall's stream key (snapshot.proto; libs/auth
// handshake.h): our Hello as renderer <id>, stated's Challenge, checked to come from stated and
// to prove the key, our Proof, stated's "authenticated". Nothing is asked before that: the stream
// counts as up only then. A stated that fails its proof, or refuses us (a stated without a key
// refuses every Hello), is counted in metawall_auth_failures_total{reason} (the refusal's label,
// or "refused"), logged at a limited rate, and dialled again after the backoff.
//
// Bad input never stops the daemon: a response nobody asked for is dropped, counted
// ("stated_unexpected") and logged at a limited rate; one that does not parse is counted
// ("stated_unparseable") and answers its frame with no snapshot.
//
// Threads: the loop's; the callback runs there.
#pragma once

#include <cstddef>
#include <cstdint>
#include <deque>
#include <functional>
#include <memory>
#include <span>
#include <string>
#include <string_view>

#include "metawall/auth/handshake.h"
#include "metawall/auth/stream_key.h"
#include "metawall/core/log.h"
#include "metawall/core/result.h"
#include "metawall/net/event_loop.h"
#include "metawall/net/framed_stream.h"
#include "metawall/net/metrics.h"
#include "metawall/v1/snapshot.pb.h"

namespace metawall::renderd {

class SnapshotFetcher {
 public:
  // stated's answer about one frame asked with request().
  struct Answer {
    uint64_t frame = 0;
    // The frame's snapshot, valid during the callback only; nullptr when none comes.
    const v1::Snapshot* snapshot = nullptr;
    // Why none comes: "stated_refused", "stated_unparseable" or "stated_unreachable".
    std::string_view problem;
    std::string detail;  // for "stated_refused": stated's error text
  };
  // Runs once per request() that returned true. It must not destroy the fetcher.
  using OnAnswer = std::function<void(const Answer& answer)>;

  // Whom the fetcher says it is on the query stream: renderer `renderer_id` of the wall with
  // `wall_fingerprint`, proving `key` (which must outlive the fetcher).
  struct Identity {
    const auth::StreamKey* key = nullptr;
    uint32_t renderer_id = 0;
    uint64_t wall_fingerprint = 0;
  };
  // The counters the fetcher adds to; they must outlive it.
  struct Counters {
    net::CounterFamily& input_dropped;  // metawall_renderer_input_dropped_total{reason}
    net::CounterFamily& auth_failures;  // metawall_auth_failures_total{reason}
    // metawall_streams_closed_total{reason}: the stream's ends, as "stated_<reason>".
    net::CounterFamily& streams_closed;
  };

  // Starts connecting to `address` ("tcp:HOST:PORT" or "unix:PATH"). Input problems are counted
  // in `counters` and logged through `problem_log`; both must outlive the fetcher, as must
  // `loop`. Precondition: identity.key is not null. Fails only when the address does not parse.
  static core::Result<std::unique_ptr<SnapshotFetcher>> create(net::EventLoop& loop,
                                                               const std::string& address,
                                                               Identity identity, Counters counters,
                                                               core::RateLimitedLog& problem_log,
                                                               OnAnswer on_answer);
  SnapshotFetcher(const SnapshotFetcher&) = delete;
  SnapshotFetcher& operator=(const SnapshotFetcher&) = delete;

  // Runs each time a stream to stated is up (its handshake done), after it logged so; it must
  // not destroy the fetcher.
  void onUp(std::function<void()> on_up) { on_up_ = std::move(on_up); }

  // Asks stated for frame `frame`'s snapshot; the answer comes through the callback, later.
  // False, asking nothing, when stated's stream is not up (not connected, or its handshake not
  // done) or will not take the request: then no answer comes, and the frame has no snapshot
  // ("stated_unreachable").
  bool request(uint64_t frame);

  // The stream is connected and its handshake done.
  bool isConnected() const { return stage_ == Stage::kUp && stream_ && stream_->isConnected(); }
  // The newest snapshot that arrived (by frame number), also one that came too late for its own
  // frame; the default (frame 0, the default view) before any.
  const v1::Snapshot& lastSnapshot() const { return last_snapshot_; }
  // Requests not answered yet.
  size_t unanswered() const { return inflight_.size(); }

 private:
  // Where the stream's handshake stands.
  enum class Stage { kDown, kHelloSent, kProofSent, kUp };

  SnapshotFetcher(Identity identity, Counters counters, core::RateLimitedLog& problem_log,
                  OnAnswer on_answer);
  void onConnected();
  void onMessage(std::span<const std::byte> data);
  void onHandshakeMessage();
  void failHandshake(std::string_view label, const std::string& why);
  void onClosed(const net::StreamClosed& closed);

  auth::ClientHandshake handshake_;
  Stage stage_ = Stage::kDown;
  std::string address_;
  net::CounterFamily& input_dropped_;
  net::CounterFamily& auth_failures_;
  net::CounterFamily& streams_closed_;
  core::RateLimitedLog& problem_log_;
  OnAnswer on_answer_;
  std::function<void()> on_up_;
  v1::Snapshot last_snapshot_;
  std::deque<uint64_t> inflight_;  // frames asked, in order
  v1::QueryResponse response_;     // parsed input, reused
  // Last, so that it goes first on destruction: its callbacks use the members above.
  std::unique_ptr<net::Reconnector> stream_;
};

}  // namespace metawall::renderd

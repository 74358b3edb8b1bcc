// A frame-locked handheld's view of the wall (metawall-handheld --follow): asks stated's query
// endpoint for its stats every `interval` on one framed stream, and hands on each answer's
// newest latched frame and instance (StatedStats fields 6 and 7) so that the handheld keeps its
// packets within a window of the wall (frame_window.h).
//
// The stream reconnects with backoff, so the handheld follows a restarted stated. Where the
// handheld has the wall's stream key, each stream opens with the query stream's handshake
// (snapshot.proto; libs/state query_gate.h), the handheld saying it is {TOOL, device id}: our
// Hello, stated's Challenge checked to come from stated and to prove the key, our Proof,
// stated's "authenticated". Without a key no handshake is made, for a stated that has none (or
// serves open queries). on_up runs each time a stream is ready to ask, on_down each time one is
// lost: what was sent to stated meanwhile may be gone.
//
// Bad input never stops the handheld: a response that does not parse, one out of turn or an
// error is counted, logged at a limited rate, and the stream dialled again after the backoff.
//
// Threads: the loop's; the callbacks run there.
#pragma once

#include <chrono>
#include <cstdint>
#include <functional>
#include <memory>
#include <optional>
#include <span>
#include <string>
#include <string_view>

#include "metawall/auth/handshake.h"
#include "metawall/auth/stream_key.h"
#include "metawall/core/log.h"
#include "metawall/core/result.h"
#include "metawall/net/event_loop.h"
#include "metawall/net/framed_stream.h"
#include "metawall/v1/snapshot.pb.h"

namespace metawall::handheld {

class StatedFollower {
 public:
  struct Options {
    std::string address;  // stated's query endpoint: "tcp:HOST:PORT", "HOST:PORT" or "unix:PATH"
    // The wall's stream key, which must outlive the follower; nullptr: no handshake.
    const auth::StreamKey* key = nullptr;
    uint32_t tool_id = 0;           // the id of our Hello (role TOOL): the device id
    uint64_t wall_fingerprint = 0;  // wall::wallFingerprint of the wall file (with a key)
    std::chrono::milliseconds interval{25};
  };
  struct Callbacks {
    std::function<void(const v1::StatedStats& stats)> on_stats;
    std::function<void()> on_up;
    std::function<void()> on_down;
  };
  struct Counters {
    uint64_t streams = 0;   // streams that became ready to ask
    uint64_t answers = 0;   // stats received
    uint64_t problems = 0;  // refusals, failed handshakes, bad or unexpected responses
  };

  // Starts connecting; the first attempt is made from the loop. Fails only when the address does
  // not parse. `loop` must outlive the follower.
  static core::Result<std::unique_ptr<StatedFollower>> create(net::EventLoop& loop, Options options,
                                                              Callbacks callbacks);
  StatedFollower(const StatedFollower&) = delete;
  StatedFollower& operator=(const StatedFollower&) = delete;

  bool isUp() const { return stage_ == Stage::kUp && stream_ && stream_->isConnected(); }
  const Counters& counters() const { return counters_; }

 private:
  enum class Stage { kDown, kHelloSent, kProofSent, kUp };

  StatedFollower(net::EventLoop& loop, Options options, Callbacks callbacks);
  void onConnected();
  void onMessage(std::span<const std::byte> data);
  void onHandshakeMessage();
  void becomeUp();
  void ask();
  void fail(std::string_view label, const std::string& why);
  void onClosed(const net::StreamClosed& closed);

  Options options_;
  Callbacks callbacks_;
  std::optional<auth::ClientHandshake> handshake_;
  Stage stage_ = Stage::kDown;
  bool asked_ = false;  // a stats request is out and not answered yet
  Counters counters_;
  core::RateLimitedLog problem_log_{0.2, 3.0};
  v1::QueryResponse response_;  // parsed input, reused
  net::Timer poll_timer_;
  // Last, so that it goes first on destruction: its callbacks use the members above.
  std::unique_ptr<net::Reconnector> stream_;
};

}  // namespace metawall::handheld

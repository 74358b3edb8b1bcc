// The handheld's sender: states -> numbered packets (PacketSequencer) -> state::sealPacket
// (HMAC-SHA256 under the device's key, or unsigned) -> one UDP datagram each to stated, at a
// steady rate from a libevent timer. A handheld re-sends its state at that rate even when nothing
// changes, so stated keeps the device fresh (stale after 2 s by default) and a lost datagram
// costs one period.
//
// Threads: the client and its callbacks belong to the loop's thread.
#pragma once

#include <chrono>
#include <cstdint>
#include <functional>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "metawall/auth/hmac_sha256.h"
#include "metawall/core/log.h"
#include "metawall/core/result.h"
#include "metawall/handheld/handheld_state.h"
#include "metawall/handheld/packet_sequencer.h"
#include "metawall/handheld/path.h"
#include "metawall/net/address.h"
#include "metawall/net/event_loop.h"
#include "metawall/net/udp_socket.h"

namespace metawall::handheld {

struct HandheldClientOptions {
  std::string server;  // stated's UDP ingest, "HOST:PORT" (IPv6 as "[::1]:PORT")
  uint32_t device_id = 0;
  // HMAC key of the device; empty: packets go unsigned (a wall without keys).
  std::vector<uint8_t> key;
  double rate_hz = 60.0;  // packets per second, > 0 and <= 10000
  uint64_t boot_id = 0;   // 0: randomBootId()
};

class HandheldClient {
 public:
  // Called once per tick, `tick` = 0, 1, 2, ..., `elapsed_s` since the first tick; returns what to
  // send. The tick's packet goes out right after it returns.
  using Source = std::function<PathStep(uint64_t tick, double elapsed_s)>;
  // Instead of a Source: fills `out` (cleared by the caller) with what the tick sends, in order:
  // one packet or a few (a frame-locked handheld that follows the wall, frame_window.h).
  using BatchSource =
      std::function<void(uint64_t tick, double elapsed_s, std::vector<PathStep>& out)>;
  // Called after each packet of a tick was handed to the kernel (or failed to be).
  using SentCallback = std::function<void(const PathStep& step, uint64_t sequence)>;

  // Resolves the server and binds a UDP socket on an ephemeral port of its family. Errors name the
  // option: "server 'x:y': ...", "rate 0 Hz: must be in (0, 10000]".
  static core::Result<std::unique_ptr<HandheldClient>> create(net::EventLoop& loop,
                                                              HandheldClientOptions options);
  ~HandheldClient();

  // Starts the send timer: the first tick fires on the next loop pass, then every 1 / rate_hz
  // seconds (periodic from the due time, so the rate does not drift with latency).
  void start(Source source, SentCallback on_sent = {});
  // As start(), each tick sending every step `source` gives it (none: nothing that tick).
  void startBatch(BatchSource source, SentCallback on_sent = {});
  // The seconds after the start at which tick `tick` is due; nullopt once no tick has a time of
  // its own.
  using Schedule = std::function<std::optional<double>(uint64_t tick)>;
  // As start(), but each tick at its own time (a recorded trace played at its own sample rate):
  // tick i fires `schedule(i)` seconds after the start, measured from it so that the timing does
  // not drift; once `schedule` says nullopt, ticks go on every 1 / rate_hz. The start is this call,
  // or the wall-clock instant `start_wall_us` (microseconds since the Unix epoch, e.g. one a
  // launcher chose so that the trace's time 0 is known to it) when that is not 0.
  void startScheduled(Schedule schedule, Source source, SentCallback on_sent = {},
                      uint64_t start_wall_us = 0);
  void stop();

  // Sends `state` now, outside the timer (the UI sends as you touch); the timer keeps its rhythm.
  // A send the kernel refuses is counted and logged (rate-limited), not returned: UDP is lossy and
  // the next period sends again.
  void sendNow(const HandheldState& state, uint64_t frame = 0);

  struct Counters {
    uint64_t sent = 0;         // datagrams the kernel took
    uint64_t send_errors = 0;  // datagrams it refused
  };
  const Counters& counters() const { return counters_; }
  const PacketSequencer& sequencer() const { return sequencer_; }
  const net::SocketAddress& serverAddress() const { return server_; }

 private:
  HandheldClient(net::EventLoop& loop, HandheldClientOptions options, net::SocketAddress server,
                 std::unique_ptr<net::UdpSocket> socket);
  void onTick();
  void scheduleNext();
  std::chrono::microseconds period() const;
  void send(const HandheldState& state, uint64_t frame);

  HandheldClientOptions options_;
  net::SocketAddress server_;
  std::unique_ptr<net::UdpSocket> socket_;
  std::unique_ptr<auth::HmacSha256> hmac_;  // null: unsigned
  PacketSequencer sequencer_;
  net::Timer timer_;
  Source source_;
  BatchSource batch_source_;  // set instead of source_ by startBatch
  Schedule schedule_;         // set by startScheduled until it runs out
  std::vector<PathStep> batch_;
  SentCallback on_sent_;
  uint64_t tick_ = 0;
  int64_t first_tick_us_ = 0;
  Counters counters_;
  core::RateLimitedLog send_log_{1.0, 5.0};
  v1::HandheldPacket packet_;  // reused
  std::string datagram_;       // reused
};

}  // namespace metawall::handheld

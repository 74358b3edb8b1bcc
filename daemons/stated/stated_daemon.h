// StatedDaemon: the loop of metawall-stated (docs/ARCHITECTURE.md data flow steps 1 and 3), a thin
// shell around libs/state's StateService, which holds every rule. This class wires it to sockets
// and timers: UDP ingest (batched recvmmsg, net::UdpSocket), the query endpoints (framed protobuf
// on TCP and/or UNIX sockets; each stream judged by a state::QueryGate, which holds the
// handshake's rules, docs/SECURITY.md), /metrics, USB pointers (libs/usb PointerService, only when
// the wall file lists some), systemd READY=1 / STATUS= / watchdog, and SIGINT/SIGTERM.
//
// A query stream that the gate refuses (a failed handshake, a query before it) gets its error,
// is counted in metawall_auth_failures_total{reason}, logged at a limited rate, and closed once
// the error is written; nothing else is affected. Where the key is required, a stream that has
// not proved it within 5 s is closed too (counted as reason "timeout").
//
// What a query client can make stated hold is bounded, proven or not (each close counted in
// metawall_streams_closed_total{reason}, the name the compositors count theirs under, logged at a
// limited rate):
//   - a request is at most 4 KiB (a handshake message): a larger length prefix closes the
//     stream before its body is buffered ("framing", as net names a prefix it cannot frame);
//   - a stream whose unsent answers exceed its output budget (4 of the largest snapshots, at
//     least 32 MiB) is closed, and so is the stream with the most unsent when all streams
//     together exceed 8 budgets ("slow_reader"): a client that asks and never reads;
//   - at most max_query_connections streams are open: a new one then takes the place of the
//     stream silent the longest if that one has said nothing for a second ("evicted_idle"), else
//     it is closed at once (counted in
//     metawall_connections_refused_total{reason="connection_cap"});
//   - a stream that sends nothing for query_idle_timeout_ms is closed ("idle"; a renderer asks
//     every frame, and dials again when its stream is closed).
// When a stream that held a large backlog is closed, the heap is trimmed (at most once a
// second), so that stated's memory returns to what it was.
//
// Threads: everything runs on the loop's thread.
#pragma once

#include <cstdint>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "metawall/core/result.h"
#include "metawall/net/event_loop.h"
#include "metawall/state/state_service.h"

namespace metawall::stated {

struct StatedDaemonOptions {
  std::string wall_path;  // the wall file (required)
  // Overrides of the wall file's stated {} block; empty / nullopt: the wall file's.
  std::string udp;                   // "HOST:PORT"; port 0 lets the kernel pick
  std::vector<std::string> queries;  // "tcp:HOST:PORT" or "unix:PATH", one listener each
  std::string http;                  // "HOST:PORT" for /metrics; "" with the file's "" = off
  std::string keys_path;             // keys file; relative wall keys_file is read beside the wall
  std::optional<uint32_t> stale_ms;  // stale timeout
  // The wall's stream key file; "" : the systemd credential (auth::resolveStreamKeyPath), else
  // none, and the query endpoints are open (logged once at start).
  std::string stream_key_path;
  // With a key: serve queries without the handshake (a client may still make it).
  bool open_queries = false;
  // Signed packets must be stamped within this of stated's clock (device_table.h time rules);
  // 0: unchecked.
  uint32_t max_clock_skew_ms = 30'000;
  // Devices tracked at most (device_table.h); a snapshot of this many must fit a query answer
  // (create() refuses a larger number, saying how many fit).
  size_t max_devices = state::kDefaultMaxDevices;
  // Frame-locked packets pending at most, all devices together.
  size_t max_pending = state::kDefaultMaxPendingTotal;
  // Query streams open at once, over all listeners.
  size_t max_query_connections = 512;
  // A query stream that sends nothing for this long is closed; 0: never.
  uint32_t query_idle_timeout_ms = 60'000;
  // Written once every socket is bound, atomically (temp name + rename): lines
  // "udp=127.0.0.1:PORT", "query=tcp:127.0.0.1:PORT" (one per listener), "http=127.0.0.1:PORT".
  std::string port_file;
  state::RateLimit rate_limit;
  size_t udp_batch = 16;  // datagrams per recvmmsg call
  // Run for at most this long, then exit as if signalled (tests); 0 = until signalled.
  uint32_t run_ms = 0;
};

class StatedDaemon {
 public:
  // Loads the wall file, the device keys and the stream key, binds UDP, the query listeners and
  // /metrics, starts the USB pointers when the wall lists any, writes the port file and notifies
  // READY=1. Errors name what failed ("keys.txt:3: ...", "run/stream.key: mode 0644 lets others
  // read it; chmod 600 it", "udp 127.0.0.1:9: bind: Address already in use"). `loop` must outlive
  // the daemon.
  static core::Result<std::unique_ptr<StatedDaemon>> create(net::EventLoop& loop,
                                                            StatedDaemonOptions options);
  ~StatedDaemon();
  StatedDaemon(const StatedDaemon&) = delete;
  StatedDaemon& operator=(const StatedDaemon&) = delete;

  // Runs the loop until SIGINT/SIGTERM (or run_ms), then tears down in reverse order.
  core::Status run();

  const state::StateService& service() const;
  uint16_t udpPort() const;
  std::vector<std::string> queryAddresses() const;
  uint16_t httpPort() const;

  class Impl;

 private:
  explicit StatedDaemon(std::unique_ptr<Impl> impl);
  std::unique_ptr<Impl> impl_;
};

}  // namespace metawall::stated

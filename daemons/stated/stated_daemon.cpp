#include "stated_daemon.h"

#include <malloc.h>

#include <fmt/format.h>

#include <algorithm>
#include <array>
#include <filesystem>
#include <map>

#include "metawall/auth/stream_key.h"
#include "metawall/core/log.h"
#include "metawall/daemon/daemon_shell.h"
#include "metawall/net/framed_stream.h"
#include "metawall/net/metrics.h"
#include "metawall/net/udp_socket.h"
#include "metawall/state/query_gate.h"
#include "metawall/usb/pointer_service.h"
#include "metawall/wall/from_wall_file.h"
#include "metawall/wall/wall_file.h"

namespace metawall::stated {

namespace {

// Query requests are a few bytes, a handshake message the largest of them: every query stream,
// proven or not, reads at most that, so a client cannot make stated buffer a large message (150
// streams announcing 16 MiB each held 2.35 GB when proven streams took 16 MiB). Answers may be
// as large as the service's limit (a snapshot of every device).
constexpr uint32_t kMaxRequestBytes = auth::kMaxHandshakeMessageBytes;

// The output budget of one query stream: a renderer reads each answer before it needs the next
// (at most frames_in_flight requests open), so 4 of the largest snapshots are plenty, and a
// client that pipelines requests and never reads is closed instead of having its answers queued
// without end (300,000 unread answers held 6.4 GB). All streams together get 8 such budgets.
constexpr size_t kMinOutputBudgetBytes = 32u << 20;
constexpr size_t kOutputBudgetsInAll = 8;

// At the connection cap, a stream that has said nothing for this long gives its place to a new
// one: a renderer asks every frame, so the stream silent the longest is an idle one.
constexpr int64_t kEvictIdleAfterUs = 1'000'000;

// A closed stream that held at least this much unsent output has the heap trimmed (see
// prefaultHeap): freed memory is otherwise kept, up to the trim threshold.
constexpr size_t kTrimAfterReleaseBytes = 1u << 20;
// The same for pending frame-locked packets freed within a second (status report to report).
constexpr size_t kTrimAfterPendingFreedBytes = 4u << 20;
constexpr int64_t kMinTrimIntervalUs = 1'000'000;
constexpr auto kTrimDelay = std::chrono::milliseconds(200);

// Query handling times, seconds (2 µs .. 50 ms): a query is answered within a few microseconds
// when the loop is idle, so the buckets start far below net's frame-time buckets.
std::vector<double> queryLatencyBucketsSeconds() {
  return {0.000002, 0.000005, 0.00001, 0.00002, 0.00005, 0.0001, 0.0002,
          0.0005,   0.001,    0.002,   0.005,   0.01,    0.05};
}

// Snapshot latching allocates each response (about 72 bytes per device) and keeps the last 64:
// heap pages touched for the first time fault in on the query path, 10 us or more per 4 KiB page
// on a virtual machine, so the first 64 latches of 1,000 devices took 250 us each instead of 10.
// Keep freed memory in the heap (no trimming; no mmap below the largest threshold glibc allows)
// and fault in kPrefaultHeapBytes of it at start, so latches reuse resident pages.
constexpr size_t kPrefaultHeapBytes = 16u << 20;

void touchHeap() {
  if (auto* p = static_cast<volatile char*>(std::malloc(kPrefaultHeapBytes))) {
    // Volatile stores, one per page: a memset of a fresh block could become a calloc that
    // touches nothing.
    for (size_t i = 0; i < kPrefaultHeapBytes; i += 4096) p[i] = 1;
    std::free(const_cast<char*>(p));
  }
}

void prefaultHeap() {
  mallopt(M_TRIM_THRESHOLD, static_cast<int>(4 * kPrefaultHeapBytes));
  mallopt(M_MMAP_THRESHOLD, static_cast<int>(2 * kPrefaultHeapBytes));  // glibc's maximum
  touchHeap();
}

// After a hostile client's backlog was freed: the kept heap goes back to the system (free pages
// anywhere in it, the top beyond kPrefaultHeapBytes), then kPrefaultHeapBytes are faulted in
// again for the latches, as at start.
void trimHeap() {
  malloc_trim(kPrefaultHeapBytes);
  touchHeap();
}

// Queries served, at most, before pending datagrams get their turn (net::PriorityBudget): a
// frame's worth of renderers asking at once fits many times over.
constexpr size_t kQueriesBetweenDatagrams = 64;

// A refused stream's error is written before the stream is closed; one whose peer does not read
// it is closed anyway after this long.
constexpr int64_t kRefusedLingerUs = 1'000'000;
constexpr auto kRefusedSweep = std::chrono::milliseconds(20);

// A query stream that has not finished the handshake within this is closed (docs/SECURITY.md:
// nothing before the proof), so that idle strangers cannot hold connections open.
constexpr int64_t kHandshakeTimeoutUs = 5'000'000;
constexpr auto kHandshakeSweep = std::chrono::milliseconds(500);

std::string hostOf(std::string_view host_port) {
  auto parsed = core::parseHostPort(host_port);
  return parsed ? parsed->host : std::string("127.0.0.1");
}

}  // namespace

class StatedDaemon::Impl {
 public:
  Impl(net::EventLoop& loop, StatedDaemonOptions options, const state::StateServiceOptions& so,
       std::optional<auth::StreamKey> stream_key, state::QueryAccess access)
      : loop_(loop),
        options_(std::move(options)),
        service_(so),
        stream_key_(std::move(stream_key)),
        access_(std::move(access)) {
    access_.key = stream_key_ ? &*stream_key_ : nullptr;
  }

  core::Status start(const v1::WallFile& wall);
  core::Status run();

  net::EventLoop& loop_;
  StatedDaemonOptions options_;
  state::StateService service_;
  net::MetricsRegistry registry_;
  net::Counter* received_ = nullptr;
  net::Counter* accepted_ = nullptr;
  std::array<net::Counter*, state::kDropReasonCount> dropped_{};
  net::Counter* queries_ = nullptr;
  net::Counter* query_errors_ = nullptr;
  net::Histogram* query_latency_ = nullptr;
  net::CounterFamily* auth_failures_ = nullptr;
  net::Counter* refused_too_old_ = nullptr;
  net::Counter* refused_ahead_ = nullptr;
  net::Counter* refused_too_large_ = nullptr;
  net::Counter* devices_evicted_ = nullptr;
  std::array<net::Counter*, state::kPendingDropCount> pending_dropped_{};
  net::CounterFamily* streams_closed_ = nullptr;
  net::Counter* refused_connection_cap_ = nullptr;
  // What the counters above last took from the device table (it counts on its own).
  uint64_t synced_evicted_ = 0;
  std::array<uint64_t, state::kPendingDropCount> synced_pending_dropped_{};
  uint64_t synced_pointers_dropped_ = 0;
  core::RateLimitedLog drop_log_{1, 5};
  core::RateLimitedLog auth_log_{1, 5};
  core::RateLimitedLog stream_log_{1, 5};

  // The wall's stream key (nullopt: none) and whom the query streams accept; access_.key points
  // into stream_key_.
  std::optional<auth::StreamKey> stream_key_;
  state::QueryAccess access_;

  // One query stream: its connection and its gate.
  struct QueryStream {
    std::unique_ptr<net::FramedConnection> connection;
    state::QueryGate gate;
    int64_t close_after_us = 0;   // refused: closed once its error is written or after this
    int64_t handshake_by_us = 0;  // where the key is required: closed unless proven by then
    int64_t last_request_us = 0;  // its newest message (the accept before any): idle since
    size_t counted_unsent = 0;    // its unsent bytes as unsent_estimate_ holds them
  };
  std::unique_ptr<net::UdpSocket> udp_;
  std::vector<std::unique_ptr<net::FramedListener>> listeners_;
  std::map<uint64_t, QueryStream> connections_;
  uint64_t next_connection_ = 0;
  size_t output_budget_ = kMinOutputBudgetBytes;  // per stream, set at start
  // The streams' unsent bytes as last seen at a send: at least what they hold now (a backlog only
  // shrinks between sends), so the exact sum is taken only when this exceeds the total budget.
  size_t unsent_estimate_ = 0;
  int64_t last_trim_us_ = 0;
  std::unique_ptr<net::Timer> trim_timer_;  // trims the heap after a large backlog was freed
  std::unique_ptr<net::Timer> idle_timer_;  // closes query streams idle too long
  // Queries run at high priority; a flood of them must not hold UDP ingest back.
  net::PriorityBudget query_budget_{loop_, kQueriesBetweenDatagrams, [this](uint64_t id) {
                                      const auto it = connections_.find(id);
                                      return it == connections_.end() ||
                                                     it->second.close_after_us != 0
                                                 ? nullptr
                                                 : it->second.connection.get();
                                    }};
  v1::QueryRequest request_;  // reused per query
  v1::QueryResponse reply_;   // the gate's answers
  std::string reply_bytes_;
  std::unique_ptr<net::Timer> refused_timer_;    // closes refused streams (see kRefusedLingerUs)
  std::unique_ptr<net::Timer> handshake_timer_;  // closes streams slow to prove the key
  daemon::DaemonShell shell_{loop_};
  std::unique_ptr<usb::PointerService> pointers_;
  std::unique_ptr<net::Timer> status_timer_;
  std::unique_ptr<net::Timer> run_timer_;
  uint64_t status_accepted_ = 0;
  size_t status_pending_bytes_ = 0;  // pending packets' bytes at the last status report

  using StreamIt = std::map<uint64_t, QueryStream>::iterator;
  void onDatagram(const net::Datagram& d);
  void onAccept(std::unique_ptr<net::FramedConnection> connection);
  void onQuery(uint64_t id, std::span<const std::byte> message);
  // Sends the gate's reply on stream `it`; with `close`, closes the stream once it is written.
  void sendReply(StreamIt it, bool close);
  // Sends `message` on stream `it` (`owner` keeps its bytes alive until written, as
  // FramedConnection::sendShared). False when the stream was closed for its backlog: `it` is
  // gone then.
  bool sendAnswer(StreamIt it, std::span<const std::byte> message,
                  std::shared_ptr<const void> owner);
  // The output budgets after a send on `it`; false when `it` was closed.
  bool checkBacklog(StreamIt it);
  // Closes streams, most unsent first, until all together are within their budget; false when
  // stream `id` was among them.
  bool enforceTotalBudget(uint64_t id);
  void closeSlowReader(StreamIt it, size_t unsent);
  // Closes the stream that has said nothing the longest if that is over kEvictIdleAfterUs;
  // false when every stream spoke more recently.
  bool evictIdle();
  // Forgets stream `it` (closing it), and has the heap trimmed when it held a large backlog.
  StreamIt eraseStream(StreamIt it);
  void scheduleTrim();
  void closeRefused();
  void closeUnproven();
  void closeIdle();
  // Brings the counters the device table keeps on its own (evictions, pending drops) to /metrics.
  void syncTableCounters();
  void registerMetrics();
  void reportStatus();
};

void StatedDaemon::Impl::registerMetrics() {
  received_ = &registry_.counter("metawall_stated_packets_received_total",
                                 "UDP datagrams received on the ingest socket");
  accepted_ = &registry_.counter("metawall_stated_packets_accepted_total",
                                 "Handheld packets accepted (applied or pending)");
  auto& dropped = registry_.counterFamily("metawall_stated_packets_dropped_total",
                                          "Datagrams dropped, by reason", "reason");
  for (size_t i = 1; i < state::kDropReasonCount; ++i) {
    dropped_[i] = &dropped.with(state::dropReasonName(static_cast<state::DropReason>(i)));
  }
  registry_.gaugeFunction("metawall_stated_devices_active", "Devices seen within the stale timeout",
                          [this] { return service_.devices().counts(net::nowUs()).active; });
  registry_.gaugeFunction("metawall_stated_devices_stale", "Devices not seen within the timeout",
                          [this] { return service_.devices().counts(net::nowUs()).stale; });
  registry_.gaugeFunction("metawall_stated_pending_packets", "Frame-locked packets waiting",
                          [this] { return service_.devices().counts(net::nowUs()).pending; });
  // Counts the service keeps on its own, read at each scrape: counters, so that rate() is right.
  registry_.counterFunction("metawall_stated_snapshots_latched_total", "Snapshots latched",
                            [this] { return static_cast<double>(service_.latches()); });
  queries_ = &registry_.counter("metawall_stated_queries_total", "Query requests answered");
  query_errors_ = &registry_.counter("metawall_stated_query_errors_total",
                                     "Query streams closed for a request that did not parse");
  query_latency_ = &registry_.histogram("metawall_stated_query_latency_seconds",
                                        "Time to answer one query, up to its write, seconds",
                                        queryLatencyBucketsSeconds());
  registry_.counterFunction("metawall_stated_frame_runs_restarted_total",
                            "Frames far below the newest latched one taken as a new run of frames "
                            "(master and renderers restarted)",
                            [this] { return static_cast<double>(service_.newRuns()); });
  // The query streams' handshakes, under the name every daemon counts them by.
  auth_failures_ = &net::shared_metrics::authFailures(registry_);
  auto& refused = registry_.counterFamily("metawall_stated_snapshots_refused_total",
                                          "Snapshot requests refused, by reason", "reason");
  refused_too_old_ = &refused.with("too_old");
  refused_ahead_ = &refused.with("too_far_ahead");
  refused_too_large_ = &refused.with("too_large");
  devices_evicted_ = &registry_.counter(
      "metawall_stated_devices_evicted_total",
      "Stale devices evicted to make room for new ones (the device table was full)");
  auto& pending_dropped = registry_.counterFamily(
      "metawall_stated_pending_dropped_total",
      "Frame-locked packets dropped before their frames came, by reason", "reason");
  for (size_t i = 0; i < state::kPendingDropCount; ++i) {
    pending_dropped_[i] =
        &pending_dropped.with(state::pendingDropName(static_cast<state::PendingDrop>(i)));
  }
  registry_.gaugeFunction(
      "metawall_stated_pending_bytes", "Frame-locked packets waiting, bytes",
      [this] { return static_cast<double>(service_.devices().pendingBytes()); });
  registry_.gaugeFunction("metawall_stated_devices", "Devices in the table (at most --max-devices)",
                          [this] { return static_cast<double>(service_.devices().size()); });
  // The query streams' ends and the query listeners' connections, under the names the
  // compositors use for theirs: a request over kMaxRequestBytes is "framing" (the stream cannot
  // be framed past it), a stream over its output budget "slow_reader", as net names them;
  // evicted_idle and idle are stated's own limits.
  streams_closed_ = &net::shared_metrics::streamsClosed(registry_);
  for (const char* reason : {"framing", "slow_reader", "evicted_idle", "idle"}) {
    streams_closed_->with(reason);
  }
  // connection_cap: --max-query-connections were open, none of them idle.
  refused_connection_cap_ =
      &net::shared_metrics::connectionsRefused(registry_).with("connection_cap");
  net::shared_metrics::connectionsAccepted(registry_, [this] {
    double n = 0;
    for (const auto& l : listeners_) n += static_cast<double>(l->accepted());
    return n;
  });
  net::shared_metrics::connectionsOpen(registry_, [this] {
    double n = 0;
    for (const auto& l : listeners_) n += static_cast<double>(l->openConnections());
    return n;
  });
  registry_.counterFunction("metawall_stated_query_pauses_total",
                            "Query streams paused so that waiting datagrams went first",
                            [this] { return static_cast<double>(query_budget_.pauses()); });
  registry_.counterFunction(
      "metawall_stated_usb_reports_total", "USB pointer reports received",
      [this] { return pointers_ ? static_cast<double>(pointers_->counters().reports) : 0.0; });
  registry_.counterFunction(
      "metawall_stated_usb_transfer_errors_total", "USB transfer errors", [this] {
        return pointers_ ? static_cast<double>(pointers_->counters().transfer_errors) : 0.0;
      });
}

void StatedDaemon::Impl::onDatagram(const net::Datagram& d) {
  query_budget_.normalWorkRan();
  received_->inc();
  const uint64_t source = state::SourceRateLimiter::keyOf(d.source.get(), d.source.length());
  const state::DropReason reason =
      service_.ingest(d.data, d.truncated ? d.original_size : d.data.size(), source, net::nowUs(),
                      net::wallClockUs());
  syncTableCounters();
  if (reason == state::DropReason::kNone) {
    accepted_->inc();
    return;
  }
  dropped_[static_cast<size_t>(reason)]->inc();
  if (core::logLevel() <= core::LogLevel::kWarn) {
    drop_log_.log(core::LogLevel::kWarn,
                  fmt::format("dropped a {}-byte datagram from {}: {}", d.original_size,
                              d.source.toString(), state::dropReasonName(reason)));
  }
}

void StatedDaemon::Impl::onAccept(std::unique_ptr<net::FramedConnection> connection) {
  if (connections_.size() >= options_.max_query_connections && !evictIdle()) {
    refused_connection_cap_->inc();
    stream_log_.log(core::LogLevel::kWarn,
                    fmt::format("query connection from {} refused: {} query streams are open, "
                                "the most --max-query-connections allows, none of them idle",
                                connection->peer(), connections_.size()));
    return;  // dropped: closed
  }
  const uint64_t id = next_connection_++;
  net::FramedConnection* raw = connection.get();
  const bool required = access_.key != nullptr && access_.require_key;
  const int64_t now = net::nowUs();
  connections_.emplace(id, QueryStream{std::move(connection), state::QueryGate(access_), 0,
                                       required ? now + kHandshakeTimeoutUs : 0, now, 0});
  raw->setCallbacks(net::FramedCallbacks{
      .on_message = [this, id](std::span<const std::byte> m) { onQuery(id, m); },
      .on_closed =
          [this, id](const net::StreamClosed& closed) {
            const auto it = connections_.find(id);
            if (it == connections_.end()) return;
            streams_closed_->with(net::closeReasonName(closed.reason)).inc();
            if (closed.reason == net::CloseReason::kFraming) {
              stream_log_.log(
                  core::LogLevel::kWarn,
                  fmt::format("query stream from {} closed: {} (requests are at most "
                              "{} bytes)",
                              it->second.connection->peer(), closed.detail, kMaxRequestBytes));
            } else {
              MW_DEBUG("query connection closed: {}", closed.detail);
            }
            eraseStream(it);
          },
      .on_connected = {},
      .on_drained = {},
  });
}

bool StatedDaemon::Impl::evictIdle() {
  const int64_t now = net::nowUs();
  auto oldest = connections_.end();
  for (auto it = connections_.begin(); it != connections_.end(); ++it) {
    if (oldest == connections_.end() ||
        it->second.last_request_us < oldest->second.last_request_us) {
      oldest = it;
    }
  }
  if (oldest == connections_.end() || now - oldest->second.last_request_us < kEvictIdleAfterUs) {
    return false;
  }
  streams_closed_->with("evicted_idle").inc();
  stream_log_.log(core::LogLevel::kInfo,
                  fmt::format("query stream from {} closed after {} ms without a request, to make "
                              "room for a new one (--max-query-connections)",
                              oldest->second.connection->peer(),
                              (now - oldest->second.last_request_us) / 1000));
  eraseStream(oldest);
  return true;
}

StatedDaemon::Impl::StreamIt StatedDaemon::Impl::eraseStream(StreamIt it) {
  QueryStream& stream = it->second;
  const size_t unsent = stream.connection ? stream.connection->pendingBytes() : 0;
  unsent_estimate_ -= std::min(unsent_estimate_, stream.counted_unsent);
  auto next = connections_.erase(it);
  if (unsent >= kTrimAfterReleaseBytes) scheduleTrim();
  return next;
}

void StatedDaemon::Impl::scheduleTrim() {
  if (!trim_timer_) {
    trim_timer_ = std::make_unique<net::Timer>(loop_, [this] {
      trimHeap();
      last_trim_us_ = net::nowUs();
    });
  }
  if (trim_timer_->active()) return;
  // A burst of closes is trimmed once; trims stay a second apart (each faults the prefaulted
  // pages in again).
  const int64_t due = std::max(net::nowUs() + std::chrono::microseconds(kTrimDelay).count(),
                               last_trim_us_ + kMinTrimIntervalUs);
  trim_timer_->start(std::chrono::microseconds(due - net::nowUs()));
}

bool StatedDaemon::Impl::sendAnswer(StreamIt it, std::span<const std::byte> message,
                                    std::shared_ptr<const void> owner) {
  it->second.connection->sendShared(message, std::move(owner));
  return checkBacklog(it);
}

bool StatedDaemon::Impl::checkBacklog(StreamIt it) {
  QueryStream& stream = it->second;
  const size_t unsent = stream.connection->pendingBytes();
  unsent_estimate_ += unsent;
  unsent_estimate_ -= std::min(unsent_estimate_, stream.counted_unsent);
  stream.counted_unsent = unsent;
  if (unsent > output_budget_) {
    closeSlowReader(it, unsent);
    return false;
  }
  if (unsent_estimate_ > kOutputBudgetsInAll * output_budget_) return enforceTotalBudget(it->first);
  return true;
}

bool StatedDaemon::Impl::enforceTotalBudget(uint64_t id) {
  size_t total = 0;
  for (auto& [stream_id, stream] : connections_) {
    stream.counted_unsent = stream.connection->pendingBytes();
    total += stream.counted_unsent;
  }
  unsent_estimate_ = total;
  while (unsent_estimate_ > kOutputBudgetsInAll * output_budget_) {
    auto most = connections_.begin();
    for (auto it = connections_.begin(); it != connections_.end(); ++it) {
      if (it->second.counted_unsent > most->second.counted_unsent) most = it;
    }
    closeSlowReader(most, most->second.counted_unsent);
  }
  return connections_.count(id) > 0;
}

void StatedDaemon::Impl::closeSlowReader(StreamIt it, size_t unsent) {
  streams_closed_->with("slow_reader").inc();
  stream_log_.log(core::LogLevel::kWarn,
                  fmt::format("query stream from {} closed: {} bytes of answers unread (a stream "
                              "may hold {}, all together {})",
                              it->second.connection->peer(), unsent, output_budget_,
                              kOutputBudgetsInAll * output_budget_));
  eraseStream(it);
}

void StatedDaemon::Impl::syncTableCounters() {
  const state::DeviceTable& devices = service_.devices();
  if (devices.evicted() != synced_evicted_) {
    devices_evicted_->inc(devices.evicted() - synced_evicted_);
    synced_evicted_ = devices.evicted();
  }
  for (size_t i = 0; i < state::kPendingDropCount; ++i) {
    const uint64_t n = devices.pendingDropped(static_cast<state::PendingDrop>(i));
    if (n != synced_pending_dropped_[i]) {
      pending_dropped_[i]->inc(n - synced_pending_dropped_[i]);
      synced_pending_dropped_[i] = n;
    }
  }
  if (service_.pointersDropped() != synced_pointers_dropped_) {
    dropped_[static_cast<size_t>(state::DropReason::kTooManyDevices)]->inc(
        service_.pointersDropped() - synced_pointers_dropped_);
    synced_pointers_dropped_ = service_.pointersDropped();
  }
}

void StatedDaemon::Impl::onQuery(uint64_t id, std::span<const std::byte> message) {
  const int64_t start_us = net::nowUs();
  const auto it = connections_.find(id);
  if (it == connections_.end() || it->second.close_after_us != 0) return;
  it->second.last_request_us = start_us;
  net::FramedConnection& connection = *it->second.connection;
  if (!request_.ParseFromArray(message.data(), static_cast<int>(message.size()))) {
    query_errors_->inc();
    drop_log_.log(core::LogLevel::kWarn,
                  fmt::format("query from {} is not a QueryRequest; closing", connection.peer()));
    eraseStream(it);
    return;
  }
  const state::QueryGate::Decision decision = it->second.gate.onRequest(request_, reply_);
  if (decision.action != state::QueryGate::Action::kServe) {
    queries_->inc();
    if (decision.refusal) {
      auth_failures_->with(decision.refusal->label).inc();
      auth_log_.log(core::LogLevel::kWarn,
                    fmt::format("query stream from {} refused ({}): {}", connection.peer(),
                                decision.refusal->label, decision.refusal->message));
    } else if (it->second.gate.authenticated()) {
      MW_DEBUG("query stream from {}: {} authenticated", connection.peer(),
               auth::partyName(it->second.gate.client()));
    }
    sendReply(it, decision.action == state::QueryGate::Action::kReplyAndClose);
    return;
  }
  const uint64_t refused_too_old = service_.refusedTooOld();
  const uint64_t refused_ahead = service_.refusedAhead();
  const uint64_t refused_too_large = service_.refusedTooLarge();
  const state::StateService::Answer answer =
      service_.answer(request_, start_us, net::wallClockUs());
  // stated's own time, up to the answer's write: the write is the kernel's, and where the client
  // shares the core it can include the client's own time reading the answer.
  queries_->inc();
  query_latency_->observe(static_cast<double>(net::nowUs() - start_us) / 1e6);
  // Kept for the logs below only when they will need it: the send may close the stream.
  const bool ahead = service_.refusedAhead() != refused_ahead;
  const bool too_large = service_.refusedTooLarge() != refused_too_large;
  const std::string peer = ahead || too_large ? connection.peer() : std::string();
  // A latched snapshot (72 KB for 1,000 devices) goes out without a copy: written to the socket
  // here (write_at_once), what it did not take held until written.
  // (Closed if that took its backlog over the budget: `connection` is gone then.)
  sendAnswer(it, std::as_bytes(std::span(answer.bytes.data(), answer.bytes.size())),
             answer.latched);
  // The copy into the latch's own memory runs after the queries waiting now (posted functions
  // run at normal priority).
  if (answer.latched_now) loop_.post([this] { service_.retireLatch(); });
  syncTableCounters();
  if (too_large) {
    refused_too_large_->inc();
    drop_log_.log(core::LogLevel::kWarn,
                  fmt::format("query from {}: the snapshot is over the answer limit of {} bytes; "
                              "answered with an error",
                              peer, service_.maxAnswerBytes()));
  }
  if (answer.new_run) {
    MW_INFO(
        "frame {}, asked for after a pause, lies far below the newest latched frame: a new "
        "run of frames (the master and the renderers restarted); older latches forgotten",
        request_.snapshot_frame());
  }
  if (ahead) {
    refused_ahead_->inc();
    drop_log_.log(core::LogLevel::kWarn,
                  fmt::format("query from {}: snapshot {} refused: too far ahead of the newest "
                              "latched frame {}",
                              peer, request_.snapshot_frame(), service_.latched().newest()));
  } else if (service_.refusedTooOld() != refused_too_old) {
    refused_too_old_->inc();
  }
  query_budget_.served(id);  // a stream gone meanwhile spends the budget all the same
}

void StatedDaemon::Impl::sendReply(StreamIt it, bool close) {
  reply_.SerializeToString(&reply_bytes_);
  if (!sendAnswer(it, std::as_bytes(std::span(reply_bytes_.data(), reply_bytes_.size())),
                  nullptr)) {
    return;
  }
  if (!close) return;
  net::FramedConnection& connection = *it->second.connection;
  // Written at once (write_at_once) unless the peer's window is full: then read nothing more
  // and close once it is written, or after kRefusedLingerUs.
  if (connection.pendingBytes() == 0) {
    eraseStream(it);
    return;
  }
  connection.pauseReading();
  it->second.close_after_us = net::nowUs() + kRefusedLingerUs;
  if (!refused_timer_) {
    refused_timer_ = std::make_unique<net::Timer>(loop_, [this] { closeRefused(); });
  }
  refused_timer_->startPeriodic(kRefusedSweep);
}

void StatedDaemon::Impl::closeRefused() {
  const int64_t now = net::nowUs();
  bool waiting = false;
  for (auto it = connections_.begin(); it != connections_.end();) {
    QueryStream& stream = it->second;
    if (stream.close_after_us != 0 &&
        (stream.connection->pendingBytes() == 0 || now >= stream.close_after_us)) {
      it = eraseStream(it);
      continue;
    }
    waiting = waiting || stream.close_after_us != 0;
    ++it;
  }
  if (!waiting) refused_timer_->stop();
}

void StatedDaemon::Impl::closeUnproven() {
  const int64_t now = net::nowUs();
  for (auto it = connections_.begin(); it != connections_.end();) {
    QueryStream& stream = it->second;
    if (stream.handshake_by_us != 0 && now >= stream.handshake_by_us &&
        stream.close_after_us == 0 && !stream.gate.authenticated()) {
      auth_failures_->with("timeout").inc();
      auth_log_.log(core::LogLevel::kWarn,
                    fmt::format("query stream from {} closed: no handshake within {} s",
                                stream.connection->peer(), kHandshakeTimeoutUs / 1'000'000));
      it = eraseStream(it);
      continue;
    }
    ++it;
  }
}

void StatedDaemon::Impl::closeIdle() {
  const int64_t now = net::nowUs();
  const int64_t idle_us = int64_t{options_.query_idle_timeout_ms} * 1000;
  for (auto it = connections_.begin(); it != connections_.end();) {
    QueryStream& stream = it->second;
    if (stream.close_after_us == 0 && now - stream.last_request_us >= idle_us) {
      streams_closed_->with("idle").inc();
      MW_DEBUG("query stream from {} closed: no request for {} ms", stream.connection->peer(),
               options_.query_idle_timeout_ms);
      it = eraseStream(it);
      continue;
    }
    // The backlogs drain between sends: the estimate follows them here too.
    unsent_estimate_ -= std::min(unsent_estimate_, stream.counted_unsent);
    stream.counted_unsent = stream.connection->pendingBytes();
    unsent_estimate_ += stream.counted_unsent;
    ++it;
  }
}

void StatedDaemon::Impl::reportStatus() {
  // Pending packets freed in bulk (a flood's devices evicted, its frames far ahead forgotten at a
  // latch) are thousands of small blocks the heap would keep: trimmed as a closed backlog is.
  const size_t pending_bytes = service_.devices().pendingBytes();
  if (pending_bytes + kTrimAfterPendingFreedBytes <= status_pending_bytes_) scheduleTrim();
  status_pending_bytes_ = pending_bytes;
  const auto counts = service_.devices().counts(net::nowUs());
  const uint64_t accepted = service_.accepted();
  net::notifyStatus(fmt::format("{} devices active, {} stale; {} packets/s accepted", counts.active,
                                counts.stale, accepted - status_accepted_));
  status_accepted_ = accepted;
}

core::Status StatedDaemon::Impl::start(const v1::WallFile& wall) {
  prefaultHeap();
  registerMetrics();
  const auto& block = wall.stated();
  const std::string udp_address = options_.udp.empty() ? block.udp() : options_.udp;
  if (udp_address.empty()) {
    return core::Error("no UDP address: give --udp HOST:PORT or stated.udp in the wall file");
  }
  std::vector<std::string> queries = options_.queries;
  if (queries.empty() && !block.query().empty()) queries.push_back(block.query());
  if (queries.empty()) {
    return core::Error(
        "no query address: give --query tcp:HOST:PORT|unix:PATH or stated.query in the wall file");
  }
  const std::string http = options_.http.empty() ? block.http() : options_.http;

  net::UdpOptions udp_options;
  udp_options.batch_size = std::max<size_t>(1, options_.udp_batch);
  udp_options.max_datagram_bytes = state::kMaxDatagramBytes + 1;
  // One readiness event handles at most two batches before the loop looks at queries again.
  udp_options.max_batches_per_wakeup = 2;
  auto udp = net::UdpSocket::bind(
      loop_, udp_address, [this](const net::Datagram& d) { onDatagram(d); }, udp_options);
  if (!udp) return udp.error().context("udp");
  udp_ = std::move(*udp);

  output_budget_ = std::max(kMinOutputBudgetBytes,
                            4 * state::maxSnapshotBytes(service_.devices().options().max_devices));
  net::FramedOptions framed;
  // Requests are handshake-sized; answers as large as a snapshot of every device may be.
  framed.max_incoming_bytes = kMaxRequestBytes;
  framed.max_message_bytes = static_cast<uint32_t>(service_.maxAnswerBytes());
  // A renderer waits on its query: answered before any datagram that is waiting too.
  framed.priority = net::Priority::kHigh;
  // The answer goes out from the query's callback, not a loop pass later.
  framed.write_at_once = true;
  // The cap is stated's own (onAccept, which may evict an idle stream first); the listener only
  // counts accepts that failed, as the compositors' listeners do.
  net::ListenerOptions limits;
  limits.on_failure = [this](net::AcceptFailure failure) {
    net::shared_metrics::connectionsRefused(registry_).with(net::acceptFailureName(failure)).inc();
  };
  for (const auto& address : queries) {
    auto listener = net::FramedListener::listen(
        loop_, address,
        [this](std::unique_ptr<net::FramedConnection> c) { onAccept(std::move(c)); }, framed,
        limits);
    if (!listener) return listener.error().context("query " + address);
    listeners_.push_back(std::move(*listener));
  }
  daemon::registerBuildInfo(registry_);
  if (auto st = shell_.serveMetrics(registry_, http); !st) return st;

  if (wall.usb_pointers_size() > 0) {
    usb::PointerCallbacks callbacks;
    callbacks.on_update = [this](const usb::PointerUpdate& u) {
      service_.pointerUpdate(u.device_id, u.gaze_x, u.gaze_y, u.buttons, u.time_us, net::nowUs(),
                             net::wallClockUs());
      syncTableCounters();
    };
    callbacks.on_presence = [](uint32_t device_id, bool present) {
      MW_INFO("USB pointer of device {} {}", device_id, present ? "plugged in" : "unplugged");
    };
    const std::vector<v1::UsbPointer> configured(wall.usb_pointers().begin(),
                                                 wall.usb_pointers().end());
    auto pointers =
        usb::PointerService::start(loop_, configured, wall::geometryOf(wall), std::move(callbacks));
    if (pointers) {
      pointers_ = std::move(*pointers);
    } else {
      // Handheld ingest does not depend on USB; say why the pointers are missing and go on.
      MW_WARN("USB pointers are off: {}", pointers.error().message());
    }
  }

  shell_.stopOnSignals({});
  // stated has no frames; a loop that turns is progress.
  shell_.startWatchdog([] { return true; });
  status_timer_ = std::make_unique<net::Timer>(loop_, [this] { reportStatus(); });
  status_timer_->startPeriodic(std::chrono::seconds(1));
  if (options_.run_ms > 0) {
    run_timer_ = std::make_unique<net::Timer>(loop_, [this] { loop_.stop(); });
    run_timer_->start(std::chrono::milliseconds(options_.run_ms));
  }

  daemon::PortFile ports;
  ports.add("udp", fmt::format("{}:{}", hostOf(udp_address), udp_->localPort()));
  for (const auto& l : listeners_) ports.add("query", l->localAddress());
  if (shell_.metricsPort() != 0) {
    ports.add("metrics", fmt::format("{}:{}", hostOf(http), shell_.metricsPort()));
  }
  if (auto st = shell_.writePortFile(options_.port_file, ports); !st) return st;
  for (const auto& [key, value] : ports.entries()) MW_INFO("listening: {} {}", key, value);
  MW_INFO("{}", service_.requiresSignatures() ? "packets must be signed (HMAC-SHA256)"
                                              : "no keys: unsigned packets are accepted");
  if (!stream_key_) {
    MW_WARN(
        "no stream key (--stream-key, or the systemd credential stream-key): the query "
        "endpoint is open to whoever can reach it");
  } else if (!access_.require_key) {
    MW_WARN("--open-queries: queries need no handshake, though stated has the wall's stream key");
  } else {
    MW_INFO("query streams must prove the wall's stream key");
    handshake_timer_ = std::make_unique<net::Timer>(loop_, [this] { closeUnproven(); });
    handshake_timer_->startPeriodic(kHandshakeSweep);
  }
  if (options_.query_idle_timeout_ms > 0) {
    idle_timer_ = std::make_unique<net::Timer>(loop_, [this] { closeIdle(); });
    idle_timer_->startPeriodic(std::chrono::milliseconds(
        std::clamp<uint32_t>(options_.query_idle_timeout_ms / 4, 10, 1000)));
  }
  MW_INFO(
      "limits: {} devices, {} pending frame-locked packets, {} query streams ({}), {} bytes "
      "of unsent answers per stream",
      service_.devices().options().max_devices, service_.devices().options().max_pending_total,
      options_.max_query_connections,
      options_.query_idle_timeout_ms > 0
          ? fmt::format("closed after {} ms without a request", options_.query_idle_timeout_ms)
          : std::string("never closed for idling"),
      output_budget_);
  shell_.ready();
  reportStatus();
  return {};
}

core::Status StatedDaemon::Impl::run() {
  loop_.run();
  // Tear down in reverse order of start.
  run_timer_.reset();
  refused_timer_.reset();
  handshake_timer_.reset();
  idle_timer_.reset();
  trim_timer_.reset();
  status_timer_.reset();
  pointers_.reset();
  connections_.clear();
  listeners_.clear();
  udp_.reset();
  MW_INFO("stopped: {} packets received, {} accepted", service_.received(), service_.accepted());
  return {};
}

core::Result<std::unique_ptr<StatedDaemon>> StatedDaemon::create(net::EventLoop& loop,
                                                                 StatedDaemonOptions options) {
  auto wall = wall::loadWallFile(options.wall_path);
  if (!wall) return wall.error();
  state::StateServiceOptions so;
  std::string keys_path = options.keys_path;
  if (keys_path.empty() && !wall->keys_file().empty()) {
    const std::filesystem::path file(wall->keys_file());
    keys_path = file.is_absolute()
                    ? file.string()
                    : (std::filesystem::path(options.wall_path).parent_path() / file).string();
  }
  if (!keys_path.empty()) {
    auto keys = state::loadKeysFile(keys_path);
    if (!keys) return keys.error();
    if (keys->empty()) {
      return core::Error(fmt::format("{}: keys file lists no device", keys_path));
    }
    so.keys = std::move(*keys);
  }
  const uint32_t stale_ms = options.stale_ms.value_or(wall->stated().stale_after_ms());
  so.devices.stale_after_us =
      static_cast<int64_t>(stale_ms == 0 ? wall::kDefaultStaleAfterMs : stale_ms) * 1000;
  so.rate_limit = options.rate_limit;
  so.devices.max_clock_skew_us = static_cast<int64_t>(options.max_clock_skew_ms) * 1000;
  so.devices.max_devices = options.max_devices;
  so.devices.max_pending_total = options.max_pending;
  if (auto fits = state::checkSnapshotFits(options.max_devices, so.max_answer_bytes); !fits) {
    return fits.error().context(fmt::format("--max-devices {}", options.max_devices));
  }
  // The wall file's gaze prediction, with the wall's geometry for its angles.
  if (wall->gaze_prediction().enabled()) {
    so.prediction.enabled = true;
    so.prediction.geometry = wall::geometryOf(*wall);
    so.prediction.lead_ms = wall->gaze_prediction().lead_ms();
    so.prediction.frames_in_flight = wall->frames_in_flight();
    MW_INFO("gaze prediction on: {}",
            so.prediction.lead_ms > 0
                ? fmt::format("{} ms past each latch", so.prediction.lead_ms)
                : std::string("measured lead (frames in flight x frame time)"));
  }

  std::optional<auth::StreamKey> stream_key;
  if (const auto path = auth::resolveStreamKeyPath(options.stream_key_path)) {
    auto key = auth::loadStreamKey(*path);
    if (!key) return key.error().context("stream key");
    stream_key.emplace(std::move(*key));
  }
  state::QueryAccess access;
  access.require_key = !options.open_queries;
  access.wall_fingerprint = wall::wallFingerprint(*wall);
  for (const auto& renderer : wall->renderers()) access.renderer_ids.push_back(renderer.id());
  auto impl = std::make_unique<Impl>(loop, std::move(options), so, std::move(stream_key),
                                     std::move(access));
  if (auto s = impl->start(*wall); !s) return s.error();
  return std::unique_ptr<StatedDaemon>(new StatedDaemon(std::move(impl)));
}

StatedDaemon::StatedDaemon(std::unique_ptr<Impl> impl) : impl_(std::move(impl)) {}
StatedDaemon::~StatedDaemon() = default;
core::Status StatedDaemon::run() {
  return impl_->run();
}
const state::StateService& StatedDaemon::service() const {
  return impl_->service_;
}
uint16_t StatedDaemon::udpPort() const {
  return impl_->udp_->localPort();
}
uint16_t StatedDaemon::httpPort() const {
  return impl_->shell_.metricsPort();
}
std::vector<std::string> StatedDaemon::queryAddresses() const {
  std::vector<std::string> out;
  for (const auto& l : impl_->listeners_) out.push_back(l->localAddress());
  return out;
}

}  // namespace metawall::stated

#include "compositor_daemon.h"

#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <chrono>
#include <csignal>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <map>
#include <set>
#include <span>
#include <utility>

#include <fmt/format.h>

#include "frame_stats_log.h"
#include "metawall/core/log.h"
#include "metawall/core/wall_file.h"
#include "metawall/net/framed_stream.h"
#include "metawall/net/metrics.h"
#include "metawall/net/systemd.h"
#include "metawall/pixels/compositor.h"
#include "metawall/pixels/fragment_codec.h"
#include "metawall/pixels/frame_pacing.h"
#include "metawall/scanout/make_sink.h"
#include "metawall/scanout/window_sink.h"
#include "metawall/v1/stream.pb.h"
#include "metawall/wall/from_wall_file.h"
#include "metawall/wall/lod_governor.h"

namespace metawall::compositord {
namespace {

using std::chrono::microseconds;
using std::chrono::milliseconds;

// The stream protocol this build speaks (stream.proto, Hello.version).
constexpr uint32_t kProtocolVersion = 1;
// A stream that has not said Hello by then is closed.
constexpr int64_t kHelloTimeoutUs = 5'000'000;
// At the end of a run the master waits this long at most for its last releases to leave.
constexpr int64_t kFlushTimeoutUs = 2'000'000;

// Swap skew on one host is tens of microseconds; across hosts, NTP's milliseconds.
std::vector<double> skewBucketsUs() {
  return {5, 10, 25, 50, 100, 250, 500, 1000, 2500, 5000, 10000, 25000, 50000, 100000};
}

// A metric label for FramedCallbacks::on_closed's reason (framed_stream.cpp's wording).
std::string_view closeLabel(std::string_view reason) {
  if (reason.starts_with("length prefix")) return "framing";
  if (reason.starts_with("peer closed the stream in the middle")) return "truncated";
  if (reason.starts_with("peer closed")) return "peer_closed";
  if (reason.starts_with("timed out")) return "timeout";
  return "error";
}

std::string_view addResultLabel(pixels::AddResult r) {
  switch (r) {
    case pixels::AddResult::kAccepted:
      return "accepted";
    case pixels::AddResult::kLate:
      return "late";
    case pixels::AddResult::kDuplicate:
      return "duplicate";
    case pixels::AddResult::kUnknownRenderer:
      return "unexpected_renderer";
    case pixels::AddResult::kTooFarAhead:
      return "too_far_ahead";
  }
  return "unknown";
}

core::Status writePortFile(const std::string& path, uint16_t listen_port, uint16_t metrics_port) {
  const std::string tmp = fmt::format("{}.tmp-{}", path, getpid());
  std::FILE* f = std::fopen(tmp.c_str(), "w");
  if (f == nullptr) return core::Error(fmt::format("{}: cannot create: {}", tmp, strerror(errno)));
  const std::string text = fmt::format("listen {}\nmetrics {}\n", listen_port, metrics_port);
  const bool ok = std::fwrite(text.data(), 1, text.size(), f) == text.size();
  if (std::fclose(f) != 0 || !ok || std::rename(tmp.c_str(), path.c_str()) != 0) {
    std::remove(tmp.c_str());
    return core::Error(fmt::format("{}: cannot write: {}", path, strerror(errno)));
  }
  return {};
}

}  // namespace

struct CompositorDaemon::Impl {
  enum class Role { kUnknown, kRenderer, kCompositor };
  struct Peer {
    std::unique_ptr<net::FramedConnection> conn;
    Role role = Role::kUnknown;
    uint32_t id = 0;
    int64_t accepted_us = 0;
  };
  // One frame's tiles from composite to present. The ring holds frames_in_flight + 1 of them,
  // allocated once: D frames in flight plus one composited frame waiting for its release.
  struct Slot {
    uint64_t frame = 0;  // 0: free
    std::vector<pixels::TileBuffer> tiles;
    FrameStats stats;
    v1::StreamMessage swap_ready;
  };

  Impl(net::EventLoop& event_loop, CompositorDaemonOptions options)
      : loop(event_loop),
        opt(std::move(options)),
        deadline_timer(loop, [this] { advance(); }),
        cleanup_timer(loop, [this] { reapPeers(); }),
        housekeeping_timer(loop, [this] { housekeeping(); }),
        start_timer(loop, [this] { startGranting(/*forced=*/true); }),
        flush_timer(loop, [this] { flushTick(); }),
        window_timer(loop, [this] {
          for (auto* w : windows) w->pumpEvents();
        }) {}

  core::Status init();
  core::Status initSinks();
  core::Status initNetwork();

  // Streams.
  void onAccept(std::unique_ptr<net::FramedConnection> conn);
  void onPeerMessage(uint64_t key, std::span<const std::byte> data);
  void onPeerClosed(uint64_t key, const std::string& reason);
  void dropPeer(uint64_t key, Peer& peer, std::string_view label, std::string_view reason);
  void forgetPeer(uint64_t key, Peer& peer);
  void handleHello(uint64_t key, Peer& peer, const v1::Hello& hello);
  void handleFragment(uint64_t key, Peer& peer, v1::Fragment& fragment, size_t bytes);
  void reapPeers();
  std::string peerName(const Peer& peer) const;

  // Master link (non-master).
  void onMasterConnected();
  void onMasterMessage(std::span<const std::byte> data);
  void onGrant(uint64_t frame, uint64_t deadline_us);

  // Pacing.
  void updateExpected();
  void advance();
  bool grantMore();
  bool compositeReady();
  void compositeFrame(pixels::ReadyFrame& ready);
  bool releaseReady();
  void onRelease(uint64_t frame, uint64_t release_time_us, uint64_t receipt_us);
  void present(Slot& slot, uint64_t release_time_us, uint64_t receipt_us);
  void fastForward(uint64_t through);
  void noteGrant(uint64_t frame);
  void rearmDeadline();
  void sendOutstandingGrants(net::FramedConnection& conn);
  void startGranting(bool forced);
  void feedGovernor(uint64_t frame, uint64_t release_time_us);
  void noteLastFrame(const Peer& peer, uint64_t last_frame);

  // Life cycle.
  void requestStop(std::string_view why);
  void flushTick();
  void housekeeping();
  bool watchdogProgress();
  core::Status finish();

  net::EventLoop& loop;
  CompositorDaemonOptions opt;

  // The wall and what this compositor owns.
  v1::WallFile wall;
  wall::WallGeometry geometry;
  uint64_t fingerprint = 0;
  bool is_master = false;
  std::vector<scanout::TileCoord> tile_coords;
  std::vector<wall::Rect> tile_rects;
  std::vector<uint32_t> configured_renderers;  // sorted
  std::set<uint32_t> absent_renderers;         // had a stream that closed, not back yet
  uint32_t frames_in_flight = 2;
  uint32_t deadline_ms = 500;
  uint32_t background_rgba = 0;
  pixels::FragmentLimits limits;
  std::string listen_address;
  std::string master_address;

  // Metrics (the registry owns them; pointers are looked up once).
  net::MetricsRegistry metrics;
  net::Counter* m_composited = nullptr;
  net::Counter* m_degraded = nullptr;
  net::Counter* m_presented = nullptr;
  net::Counter* m_skipped = nullptr;
  net::Counter* m_unpresented = nullptr;
  net::Counter* m_bytes_in = nullptr;
  net::Counter* m_fragments = nullptr;
  net::Counter* m_sink_errors = nullptr;
  net::CounterFamily* m_dropped = nullptr;
  net::CounterFamily* m_closed = nullptr;
  net::Histogram* m_composite_us = nullptr;
  net::Histogram* m_skew_us = nullptr;
  net::Histogram* m_present_us = nullptr;

  // Pacing state machines and the frame ring.
  std::unique_ptr<pixels::FrameAssembler> assembler;
  std::optional<pixels::GrantWindow> grant_window;  // master
  std::optional<pixels::SwapBarrier> barrier;       // master
  struct Outstanding {
    uint64_t deadline_us = 0;
    uint32_t quality_step = 0;
  };
  std::map<uint64_t, Outstanding> outstanding;  // master: granted, not swapped
  // Master: the frame-time governor, fed the time between consecutive releases.
  std::optional<wall::LodGovernor> governor;
  uint64_t governor_last_release_us = 0, governor_last_frame = 0;
  net::Gauge* m_quality_step = nullptr;
  net::Gauge* m_governor_ms = nullptr;
  net::Counter* m_quality_changes = nullptr;
  std::map<uint64_t, uint64_t> grant_times;  // frame → wall clock when granted (stats)
  std::unique_ptr<pixels::Compositor> compositor;
  std::vector<Slot> ring;
  std::vector<const v1::Fragment*> fragment_ptrs;
  std::vector<pixels::CompositeTarget> targets;
  std::vector<scanout::TileView> views;
  v1::StreamMessage scratch;  // parsed input, reused

  // Outputs.
  std::vector<std::unique_ptr<scanout::Sink>> sinks;
  std::vector<scanout::WindowSink*> windows;
  std::optional<FrameStatsLog> stats_log;

  // Streams.
  std::unique_ptr<net::FramedListener> listener;
  std::map<uint64_t, Peer> peers;
  uint64_t next_peer_key = 1;
  std::map<uint32_t, uint64_t> renderer_peers;    // renderer id → peer key
  std::map<uint32_t, uint64_t> compositor_peers;  // master: compositor id → peer key
  std::vector<uint64_t> dead_peers;               // closed; erased from the loop, not a callback
  std::unique_ptr<net::Reconnector> master_link;  // non-master
  bool fresh_master_connection = false;

  // Progress.
  uint64_t last_grant_seen = 0;   // non-master
  uint64_t released_through = 0;  // newest release seen
  uint64_t last_presented = 0;
  uint64_t frames_composited = 0;
  uint64_t frames_degraded = 0;
  uint64_t watchdog_seen = 0;
  bool started = false;           // master: granting
  uint64_t peers_last_frame = 0;  // master: largest Hello.last_frame seen
  bool stopping = false;
  bool advancing = false;
  bool advance_again = false;
  int64_t flush_started_us = 0;
  core::RateLimitedLog bad_input_log{5.0, 20.0};

  // Loop registrations last, so they go first on destruction.
  net::Timer deadline_timer;
  net::Timer cleanup_timer;
  net::Timer housekeeping_timer;
  net::Timer start_timer;
  net::Timer flush_timer;
  net::Timer window_timer;
  std::unique_ptr<net::SignalHandler> signals;
  std::unique_ptr<net::MetricsServer> metrics_server;
  std::unique_ptr<net::WatchdogPinger> watchdog;
};

// ---------------------------------------------------------------------------------------------
// Set-up

core::Status CompositorDaemon::Impl::init() {
  auto loaded = core::loadWallFile(opt.wall_path);
  if (!loaded) return loaded.error();
  wall = std::move(*loaded);
  geometry = wall::geometryOf(wall);
  fingerprint = core::wallFingerprint(wall);
  is_master = opt.id == 0;
  if (opt.threads < 1) return core::Error(fmt::format("--threads {} must be >= 1", opt.threads));

  const v1::Compositor* me = nullptr;
  const v1::Compositor* master = nullptr;
  for (const auto& c : wall.compositors()) {
    if (c.id() == opt.id) me = &c;
    if (c.id() == 0) master = &c;
  }
  if (me == nullptr) {
    return core::Error(fmt::format("{}: no compositor {} (the wall has {})", opt.wall_path, opt.id,
                                   wall.compositors_size()));
  }
  // A bare `--out kms` takes the connector and mode from this compositor's wall-file entry.
  for (auto& spec : opt.outs) {
    if (spec == "kms" && !me->kms_connector().empty()) {
      spec = "kms:" + me->kms_connector();
      if (!me->kms_mode().empty()) spec += "@" + me->kms_mode();
    }
  }
  for (const auto& t : me->tiles()) {
    const int col = static_cast<int>(t.column()), row = static_cast<int>(t.row());
    tile_coords.push_back({col, row});
    tile_rects.push_back(geometry.tileRect(col, row));
  }

  if (opt.renderers) {
    for (uint32_t r : *opt.renderers) {
      if (r >= static_cast<uint32_t>(wall.renderers_size())) {
        return core::Error(fmt::format("--renderers: renderer {} is not in the wall file (0..{})",
                                       r, wall.renderers_size() - 1));
      }
      configured_renderers.push_back(r);
    }
  } else {
    for (const auto& r : wall.renderers()) configured_renderers.push_back(r.id());
  }
  std::sort(configured_renderers.begin(), configured_renderers.end());
  configured_renderers.erase(std::unique(configured_renderers.begin(), configured_renderers.end()),
                             configured_renderers.end());

  frames_in_flight = std::max<uint32_t>(1, wall.frames_in_flight());
  deadline_ms = opt.deadline_ms > 0 ? opt.deadline_ms : wall.frame_deadline_ms();
  background_rgba = scanout::opaqueFromRgb(wall.background_rgb());
  if (opt.mode == CompositorDaemonOptions::Mode::kFullres) {
    // The baseline: one viewport = the whole wall at s = 1 (see CompositorDaemonOptions::mode).
    limits.viewport_width = geometry.widthPx();
    limits.viewport_height = geometry.heightPx();
    limits.max_scale = 1;
    if (limits.viewport_width > pixels::kMaxViewportSize ||
        limits.viewport_height > pixels::kMaxViewportSize) {
      return core::Error(
          fmt::format("--mode fullres: the wall's {}x{} pixels exceed the largest "
                      "viewport a fragment may carry ({} per side)",
                      limits.viewport_width, limits.viewport_height, pixels::kMaxViewportSize));
    }
  } else {
    limits.viewport_width = geometry.tile_width_px;
    limits.viewport_height = geometry.tile_height_px;
    limits.max_scale = pixels::kMaxScale;
  }
  listen_address = opt.listen.empty() ? me->listen() : opt.listen;
  master_address = opt.master.empty() ? master->listen() : opt.master;

  // Metrics.
  m_composited = &metrics.counter("metawall_compositor_frames_composited_total",
                                  "Frames composited into this compositor's tiles");
  m_degraded = &metrics.counter("metawall_compositor_frames_degraded_total",
                                "Frames composited with some renderer's fragment missing");
  m_presented = &metrics.counter("metawall_compositor_frames_presented_total",
                                 "Frames handed to the sinks after their swap release");
  m_skipped = &metrics.counter("metawall_compositor_frames_skipped_total",
                               "Frames never granted to this compositor (it was away), skipped");
  m_unpresented = &metrics.counter("metawall_compositor_frames_unpresented_total",
                                   "Composited frames released without this compositor");
  m_bytes_in = &metrics.counter("metawall_compositor_bytes_in_total",
                                "Stream bytes received, length prefixes included");
  m_fragments =
      &metrics.counter("metawall_compositor_fragments_total", "Fragments accepted into a frame");
  m_sink_errors =
      &metrics.counter("metawall_compositor_sink_errors_total", "Failed present() calls of a sink");
  m_dropped = &metrics.counterFamily("metawall_compositor_fragments_dropped_total",
                                     "Fragments dropped, by reason", "reason");
  m_closed = &metrics.counterFamily("metawall_compositor_streams_closed_total",
                                    "Streams closed, by reason", "reason");
  m_composite_us = &metrics.histogram("metawall_compositor_composite_us",
                                      "Time to composite one frame's tiles, microseconds",
                                      net::Histogram::latencyBucketsUs());
  m_skew_us = &metrics.histogram(
      "metawall_compositor_swap_skew_us",
      "SwapRelease receipt time minus the master's release time, microseconds", skewBucketsUs());
  m_present_us = &metrics.histogram("metawall_compositor_present_us",
                                    "Time the sinks took for one frame, microseconds",
                                    net::Histogram::latencyBucketsUs());
  metrics.gaugeFunction("metawall_compositor_connected_renderers",
                        "Renderer streams that said Hello",
                        [this] { return static_cast<double>(renderer_peers.size()); });
  metrics.gaugeFunction("metawall_compositor_connected_compositors",
                        "Master: compositor streams that said Hello; others: 1 while connected "
                        "to the master",
                        [this] {
                          if (is_master) return static_cast<double>(compositor_peers.size());
                          return master_link && master_link->isConnected() ? 1.0 : 0.0;
                        });
  metrics.gaugeFunction("metawall_compositor_last_presented_frame", "Newest frame presented",
                        [this] { return static_cast<double>(last_presented); });

  // Pacing: the assembler's window is D, enough for every granted frame (see onGrant).
  std::vector<uint32_t> expected = configured_renderers;
  assembler = std::make_unique<pixels::FrameAssembler>(expected, frames_in_flight);
  if (is_master) {
    grant_window.emplace(frames_in_flight, opt.frames);
    barrier.emplace(std::set<uint32_t>{0});
    wall::GovernorConfig gc;
    gc.target_ms = opt.target_ms.value_or(wall.target_frame_ms());
    gc.levels = opt.mode == CompositorDaemonOptions::Mode::kFullres
                    ? 1
                    : static_cast<int>(wall::levelSpecsOf(wall).size());
    gc.quality_floor = wall.quality_floor();
    gc.frames_in_flight = static_cast<int>(frames_in_flight);
    governor.emplace(gc);
    if (gc.target_ms > 0) {
      MW_INFO("governor: target {:.1f} ms per frame, quality floor {}, up to step {}", gc.target_ms,
              gc.quality_floor, wall::maxQualityStep(gc.levels, gc.quality_floor));
    }
    m_quality_step = &metrics.gauge("metawall_compositor_quality_step",
                                    "Master: the governor's quality step of the newest grant "
                                    "(0 = full quality)");
    m_governor_ms = &metrics.gauge("metawall_compositor_governor_frame_ms",
                                   "Master: the governor's smoothed frame time, milliseconds");
    m_quality_changes = &metrics.counter("metawall_compositor_quality_changes_total",
                                         "Master: changes of the governor's quality step");
  }
  compositor = std::make_unique<pixels::Compositor>(pixels::CompositorOptions{opt.threads, 0});
  ring.resize(frames_in_flight + 1);
  for (auto& slot : ring) {
    slot.tiles.reserve(tile_rects.size());
    for (size_t i = 0; i < tile_rects.size(); ++i) {
      slot.tiles.emplace_back(geometry.tile_width_px, geometry.tile_height_px);
    }
  }
  fragment_ptrs.reserve(configured_renderers.size());
  targets.reserve(tile_rects.size());
  views.reserve(tile_rects.size());

  if (auto s = initSinks(); !s) return s;
  if (!opt.stats_path.empty()) {
    auto log = FrameStatsLog::open(opt.stats_path);
    if (!log) return log.error().context("--stats");
    stats_log.emplace(std::move(*log));
  }
  return initNetwork();
}

core::Status CompositorDaemon::Impl::initSinks() {
  scanout::SinkContext ctx;
  ctx.geometry = geometry;
  const bool owns_all = tile_coords.size() == static_cast<size_t>(geometry.columns) * geometry.rows;
  if (!owns_all) ctx.tiles = tile_coords;
  ctx.fps = opt.fps;
  ctx.window_title = fmt::format("metawall compositor {}", opt.id);
  ctx.on_window_close = [this] { requestStop("window closed"); };
  for (const auto& spec : opt.outs) {
    const bool stitched =
        spec.starts_with("wall:") || spec.starts_with("movie:") || spec.starts_with("window:wall");
    if (stitched && !owns_all) {
      // A stitched output needs every tile; separate processes each write png: tiles and the
      // launcher stitches them (scanout::StitchedWallSink::stitchFromTileDir).
      MW_WARN(
          "--out {}: compositor {} owns {} of the wall's {} tiles, so the stitched output "
          "shows only those (stitch png: tiles instead)",
          spec, opt.id, tile_coords.size(), geometry.columns * geometry.rows);
    }
    auto sink = scanout::makeSink(spec, ctx);
    if (!sink) return sink.error();  // the message already names the spec
    if (auto* w = dynamic_cast<scanout::WindowSink*>(sink->get())) windows.push_back(w);
    MW_INFO("output {}", (*sink)->name());
    sinks.push_back(std::move(*sink));
  }
  return {};
}

core::Status CompositorDaemon::Impl::initNetwork() {
  auto l = net::FramedListener::listen(
      loop, listen_address,
      [this](std::unique_ptr<net::FramedConnection> c) { onAccept(std::move(c)); });
  if (!l) return l.error().context("listen " + listen_address);
  listener = std::move(*l);

  std::string metrics_address = opt.metrics;
  if (metrics_address.empty()) {
    for (const auto& c : wall.compositors()) {
      if (c.id() == opt.id && c.metrics_port() != 0) {
        auto hp = core::parseHostPort(listen_address);
        if (hp) {
          metrics_address = hp->host.find(':') != std::string::npos
                                ? fmt::format("[{}]:{}", hp->host, c.metrics_port())
                                : fmt::format("{}:{}", hp->host, c.metrics_port());
        }
      }
    }
  }
  if (!metrics_address.empty()) {
    auto m = net::MetricsServer::start(loop, metrics, metrics_address);
    if (!m) return m.error().context("--metrics " + metrics_address);
    metrics_server = std::move(*m);
  }
  if (!opt.port_file.empty()) {
    if (auto s = writePortFile(opt.port_file, listener->localPort(),
                               metrics_server ? metrics_server->localPort() : 0);
        !s) {
      return s.error().context("--port-file");
    }
  }

  if (!is_master) {
    net::FramedCallbacks cb;
    cb.on_connected = [this] { onMasterConnected(); };
    cb.on_message = [this](std::span<const std::byte> d) { onMasterMessage(d); };
    cb.on_closed = [this](const std::string& reason) {
      MW_WARN("lost the master {}: {}; reconnecting", master_address, reason);
      m_closed->with(std::string("master_") + std::string(closeLabel(reason))).inc();
    };
    auto r = net::Reconnector::create(loop, master_address, std::move(cb));
    if (!r) return r.error().context("--master " + master_address);
    master_link = std::move(*r);
  } else {
    if (opt.start_wait_ms > 0) start_timer.start(milliseconds(opt.start_wait_ms));
    startGranting(/*forced=*/opt.start_wait_ms == 0);
  }

  signals = std::make_unique<net::SignalHandler>(loop, std::initializer_list<int>{SIGINT, SIGTERM},
                                                 [this](int signo) {
                                                   MW_INFO("signal {}: stopping", signo);
                                                   stopping = true;
                                                   net::notifyStopping();
                                                   loop.stop();
                                                 });
  housekeeping_timer.startPeriodic(std::chrono::seconds(1));
  if (!windows.empty()) window_timer.startPeriodic(milliseconds(50));
  watchdog = std::make_unique<net::WatchdogPinger>(loop, [this] { return watchdogProgress(); });

  MW_INFO(
      "compositor {}{} of wall '{}' listening on {}{}; tiles {}; renderers [{}]; D={}, "
      "deadline {} ms, {} thread(s), {} mode",
      opt.id, is_master ? " (master)" : "", wall.name(), listener->localAddress(),
      metrics_server ? fmt::format(", /metrics on port {}", metrics_server->localPort()) : "",
      tile_coords.size(), fmt::join(configured_renderers, ","), frames_in_flight, deadline_ms,
      opt.threads, opt.mode == CompositorDaemonOptions::Mode::kFullres ? "fullres" : "foveated");
  if (!is_master) MW_INFO("connecting to the master at {}", master_address);
  net::notifyReady();
  return {};
}

// ---------------------------------------------------------------------------------------------
// Streams

std::string CompositorDaemon::Impl::peerName(const Peer& peer) const {
  switch (peer.role) {
    case Role::kRenderer:
      return fmt::format("renderer {} ({})", peer.id, peer.conn->peer());
    case Role::kCompositor:
      return fmt::format("compositor {} ({})", peer.id, peer.conn->peer());
    case Role::kUnknown:
      break;
  }
  return fmt::format("stream {}", peer.conn->peer());
}

void CompositorDaemon::Impl::onAccept(std::unique_ptr<net::FramedConnection> conn) {
  const uint64_t key = next_peer_key++;
  Peer& peer = peers[key];
  peer.conn = std::move(conn);
  peer.accepted_us = net::nowUs();
  net::FramedCallbacks cb;
  cb.on_message = [this, key](std::span<const std::byte> d) { onPeerMessage(key, d); };
  cb.on_closed = [this, key](const std::string& reason) { onPeerClosed(key, reason); };
  peer.conn->setCallbacks(std::move(cb));
}

void CompositorDaemon::Impl::onPeerMessage(uint64_t key, std::span<const std::byte> data) {
  m_bytes_in->inc(data.size() + net::kFrameHeaderBytes);
  auto it = peers.find(key);
  if (it == peers.end() || !it->second.conn->isOpen()) return;
  Peer& peer = it->second;
  if (!scratch.ParseFromArray(data.data(), static_cast<int>(data.size()))) {
    dropPeer(key, peer, "unparseable", fmt::format("unparseable message of {} bytes", data.size()));
    return;
  }
  switch (peer.role) {
    case Role::kUnknown:
      if (!scratch.has_hello()) {
        dropPeer(key, peer, "no_hello", "the first message is not Hello");
        return;
      }
      handleHello(key, peer, scratch.hello());
      return;
    case Role::kRenderer:
      if (!scratch.has_fragment()) {
        dropPeer(key, peer, "protocol", "a renderer sends only Fragments after Hello");
        return;
      }
      handleFragment(key, peer, *scratch.mutable_fragment(), data.size());
      return;
    case Role::kCompositor:
      if (!scratch.has_swap_ready() || scratch.swap_ready().compositor_id() != peer.id) {
        dropPeer(key, peer, "protocol", "a compositor sends only its own SwapReady after Hello");
        return;
      }
      barrier->ready(scratch.swap_ready().frame(), peer.id);
      advance();
      return;
  }
}

void CompositorDaemon::Impl::dropPeer(uint64_t key, Peer& peer, std::string_view label,
                                      std::string_view reason) {
  m_closed->with(label).inc();
  bad_input_log.log(core::LogLevel::kWarn,
                    fmt::format("{}: closing the stream: {}", peerName(peer), reason));
  peer.conn->close(reason);
  forgetPeer(key, peer);
}

void CompositorDaemon::Impl::onPeerClosed(uint64_t key, const std::string& reason) {
  auto it = peers.find(key);
  if (it == peers.end()) return;
  const std::string_view label = closeLabel(reason);
  m_closed->with(label).inc();
  if (label == "peer_closed") {
    MW_INFO("{}: stream closed", peerName(it->second));
  } else {
    bad_input_log.log(core::LogLevel::kWarn, fmt::format("{}: {}", peerName(it->second), reason));
  }
  forgetPeer(key, it->second);
}

// Takes a closed (or replaced) stream out of the pacing state and schedules its erasure; the
// connection object may be inside its own callback now, so it is destroyed from a timer.
void CompositorDaemon::Impl::forgetPeer(uint64_t key, Peer& peer) {
  const Role role = peer.role;
  peer.role = Role::kUnknown;
  dead_peers.push_back(key);
  cleanup_timer.start(microseconds(0));
  if (role == Role::kRenderer) {
    auto it = renderer_peers.find(peer.id);
    if (it != renderer_peers.end() && it->second == key) {
      renderer_peers.erase(it);
      absent_renderers.insert(peer.id);
      MW_INFO("renderer {} left: frames stop waiting for it", peer.id);
      updateExpected();
      advance();
    }
  } else if (role == Role::kCompositor) {
    auto it = compositor_peers.find(peer.id);
    if (it != compositor_peers.end() && it->second == key) {
      compositor_peers.erase(it);
      barrier->remove(peer.id);
      MW_WARN("compositor {} left: the swap barrier goes on without it", peer.id);
      advance();
    }
  }
}

void CompositorDaemon::Impl::reapPeers() {
  for (uint64_t key : dead_peers) peers.erase(key);
  dead_peers.clear();
}

void CompositorDaemon::Impl::handleHello(uint64_t key, Peer& peer, const v1::Hello& hello) {
  if (hello.version() != kProtocolVersion) {
    dropPeer(key, peer, "bad_hello",
             fmt::format("protocol version {}, this build speaks {}", hello.version(),
                         kProtocolVersion));
    return;
  }
  if (hello.wall_fingerprint() != fingerprint) {
    dropPeer(key, peer, "bad_hello",
             fmt::format("wall fingerprint {:016x} is not this wall's {:016x}",
                         hello.wall_fingerprint(), fingerprint));
    return;
  }
  if (hello.last_frame() > pixels::kMaxFrameNumber) {
    dropPeer(key, peer, "bad_hello",
             fmt::format("last frame {} is above the largest frame number {}", hello.last_frame(),
                         pixels::kMaxFrameNumber));
    return;
  }
  const uint32_t id = hello.id();
  std::map<uint32_t, uint64_t>* index = nullptr;
  Role role = Role::kUnknown;
  if (hello.role() == v1::Hello::RENDERER) {
    if (!std::binary_search(configured_renderers.begin(), configured_renderers.end(), id)) {
      dropPeer(key, peer, "bad_hello", fmt::format("renderer {} is not expected here", id));
      return;
    }
    index = &renderer_peers;
    role = Role::kRenderer;
  } else if (hello.role() == v1::Hello::COMPOSITOR) {
    if (!is_master) {
      dropPeer(key, peer, "bad_hello", "only the master (compositor 0) accepts compositors");
      return;
    }
    if (id == 0 || id >= static_cast<uint32_t>(wall.compositors_size())) {
      dropPeer(key, peer, "bad_hello",
               fmt::format("compositor {} is not one of 1..{}", id, wall.compositors_size() - 1));
      return;
    }
    index = &compositor_peers;
    role = Role::kCompositor;
  } else {
    dropPeer(key, peer, "bad_hello", "Hello without a role");
    return;
  }

  // A restarted peer may come back before its old stream timed out: the new stream wins.
  if (auto old = index->find(id); old != index->end()) {
    auto old_peer = peers.find(old->second);
    index->erase(old);
    if (old_peer != peers.end()) {
      m_closed->with("replaced").inc();
      old_peer->second.conn->close("replaced by a new stream");
      old_peer->second.role = Role::kUnknown;
      dead_peers.push_back(old_peer->first);
      cleanup_timer.start(microseconds(0));
    }
  }
  peer.role = role;
  peer.id = id;
  (*index)[id] = key;
  MW_INFO("{} joined", peerName(peer));
  if (role == Role::kRenderer) {
    if (absent_renderers.erase(id) > 0) updateExpected();
  } else {
    barrier->add(id);
  }
  if (is_master) noteLastFrame(peer, hello.last_frame());
  // It may take part in the frames already granted (a rejoin gets them at once).
  if (is_master && started) sendOutstandingGrants(*peer.conn);
  if (is_master) startGranting(/*forced=*/false);
  advance();
}

void CompositorDaemon::Impl::handleFragment(uint64_t key, Peer& peer, v1::Fragment& fragment,
                                            size_t bytes) {
  if (fragment.renderer_id() != peer.id) {
    m_dropped->with("bad_fragment").inc();
    dropPeer(key, peer, "bad_fragment",
             fmt::format("fragment of renderer {} on renderer {}'s stream", fragment.renderer_id(),
                         peer.id));
    return;
  }
  if (auto valid = pixels::validateFragment(fragment, limits); !valid) {
    m_dropped->with("bad_fragment").inc();
    dropPeer(
        key, peer, "bad_fragment",
        fmt::format("bad fragment of frame {}: {}", fragment.frame(), valid.error().message()));
    return;
  }
  const uint64_t frame = fragment.frame();
  const pixels::AddResult r = assembler->add(std::move(fragment));
  if (r == pixels::AddResult::kAccepted) {
    m_fragments->inc();
    advance();
    return;
  }
  m_dropped->with(addResultLabel(r)).inc();
  MW_DEBUG("renderer {}: fragment of frame {} ({} bytes) dropped: {}", peer.id, frame, bytes,
           addResultLabel(r));
}

// ---------------------------------------------------------------------------------------------
// The master link (non-master compositors)

void CompositorDaemon::Impl::onMasterConnected() {
  v1::StreamMessage m;
  auto* hello = m.mutable_hello();
  hello->set_role(v1::Hello::COMPOSITOR);
  hello->set_id(opt.id);
  hello->set_wall_fingerprint(fingerprint);
  hello->set_version(kProtocolVersion);
  // A restarted master numbers its grants after this (see Hello.last_frame).
  hello->set_last_frame(std::max({last_presented, assembler->lastCompleted(), last_grant_seen}));
  master_link->send(m);
  // Frames composited while the link was down were never reported: the barrier waits for them.
  for (const auto& slot : ring) {
    if (slot.frame != 0) master_link->send(slot.swap_ready);
  }
  fresh_master_connection = true;
  MW_INFO("connected to the master at {}", master_address);
}

void CompositorDaemon::Impl::onMasterMessage(std::span<const std::byte> data) {
  m_bytes_in->inc(data.size() + net::kFrameHeaderBytes);
  if (!scratch.ParseFromArray(data.data(), static_cast<int>(data.size()))) {
    m_dropped->with("master_unparseable").inc();
    bad_input_log.log(core::LogLevel::kWarn, "master: unparseable message dropped");
    return;
  }
  if (scratch.has_grant()) {
    onGrant(scratch.grant().frame(), scratch.grant().deadline_us());
  } else if (scratch.has_swap_release()) {
    const uint64_t receipt = net::wallClockUs();
    onRelease(scratch.swap_release().frame(), scratch.swap_release().release_time_us(), receipt);
    advance();
  } else {
    m_dropped->with("master_protocol").inc();
    bad_input_log.log(core::LogLevel::kWarn, "master: unexpected message dropped");
  }
}

void CompositorDaemon::Impl::onGrant(uint64_t frame, uint64_t deadline_us) {
  if (frame == 0) return;
  if (fresh_master_connection) {
    fresh_master_connection = false;
    if (last_presented != 0 && frame <= last_presented) {
      // The master never grants a frame again once it is released: it restarted.
      MW_WARN(
          "the master grants frame {} after frame {} was presented: it restarted; "
          "starting over",
          frame, last_presented);
      assembler =
          std::make_unique<pixels::FrameAssembler>(std::vector<uint32_t>{}, frames_in_flight);
      updateExpected();
      for (auto& slot : ring) slot.frame = 0;
      last_grant_seen = 0;
      released_through = 0;
      last_presented = 0;
    } else {
      // The first grant after a (re)connection is the oldest in flight: anything older was
      // released without us.
      for (auto& slot : ring) {
        if (slot.frame != 0 && slot.frame < frame) {
          m_unpresented->inc();
          slot.frame = 0;
        }
      }
      if (frame > assembler->lastCompleted() + 1) fastForward(frame - 1);
    }
  } else if (frame > last_grant_seen + 1 && last_grant_seen != 0) {
    fastForward(frame - 1);  // grants never skip on one stream; be safe anyway
  }
  if (frame > assembler->lastCompleted() + frames_in_flight) {
    fastForward(frame - frames_in_flight);
  }
  last_grant_seen = std::max(last_grant_seen, frame);
  assembler->granted(frame, deadline_us);
  noteGrant(frame);
  advance();
}

// ---------------------------------------------------------------------------------------------
// Pacing

void CompositorDaemon::Impl::updateExpected() {
  std::vector<uint32_t> expected;
  for (uint32_t r : configured_renderers) {
    if (!absent_renderers.contains(r)) expected.push_back(r);
  }
  assembler->setRenderers(std::move(expected));
}

// Runs the pacing steps until none makes progress. Re-entrant calls (a step that ends up here
// again, e.g. a release that frees a slot) only ask for another round.
void CompositorDaemon::Impl::advance() {
  if (advancing) {
    advance_again = true;
    return;
  }
  advancing = true;
  bool progress = true;
  while (progress || advance_again) {
    advance_again = false;
    progress = false;
    if (is_master) progress = grantMore() || progress;
    progress = compositeReady() || progress;
    if (is_master) progress = releaseReady() || progress;
  }
  advancing = false;
  rearmDeadline();
}

bool CompositorDaemon::Impl::grantMore() {
  if (!started || stopping) return false;
  bool any = false;
  while (true) {
    const uint64_t previous = grant_window->lastGranted();
    const auto frame = grant_window->grantNext();
    if (!frame) break;
    if (*frame != previous + 1) {
      // The window skipped the numbers a peer saw under an earlier master (skipPast): nothing of
      // them is in flight, so the assembler and the barrier move past them too.
      MW_INFO("granting from frame {}: frames up to {} were numbered before this master started",
              *frame, *frame - 1);
      assembler->skipPast(*frame - 1);
      barrier->skipPast(*frame - 1);
    }
    const uint64_t deadline = net::wallClockUs() + uint64_t{deadline_ms} * 1000;
    const uint32_t step = governor->step();
    outstanding[*frame] = {deadline, step};
    v1::StreamMessage m;
    m.mutable_grant()->set_frame(*frame);
    m.mutable_grant()->set_deadline_us(deadline);
    m.mutable_grant()->set_quality_step(step);
    for (const auto& [key, peer] : peers) {
      if (peer.role != Role::kUnknown && peer.conn->isOpen()) peer.conn->send(m);
    }
    assembler->granted(*frame, deadline);
    noteGrant(*frame);
    MW_DEBUG("granted frame {}", *frame);
    any = true;
  }
  return any;
}

void CompositorDaemon::Impl::sendOutstandingGrants(net::FramedConnection& conn) {
  for (const auto& [frame, grant] : outstanding) {
    v1::StreamMessage m;
    m.mutable_grant()->set_frame(frame);
    m.mutable_grant()->set_deadline_us(grant.deadline_us);
    m.mutable_grant()->set_quality_step(grant.quality_step);
    conn.send(m);
  }
}

// Master: a peer said Hello having seen frames up to `last_frame`, under this master or one
// before a restart. Grants must stay above it, or frame numbers would repeat.
void CompositorDaemon::Impl::noteLastFrame(const Peer& peer, uint64_t last_frame) {
  if (last_frame <= peers_last_frame) return;
  peers_last_frame = last_frame;
  grant_window->skipPast(last_frame);
  if (started && last_frame > grant_window->lastGranted()) {
    MW_WARN(
        "{} saw frame {}, above this master's frame {}: the frames in flight finish, then "
        "grants go on from frame {}",
        peerName(peer), last_frame, grant_window->lastGranted(), last_frame + 1);
  }
}

void CompositorDaemon::Impl::startGranting(bool forced) {
  if (!is_master || started) return;
  std::vector<uint32_t> missing_r, missing_c;
  for (uint32_t r : configured_renderers) {
    if (!renderer_peers.contains(r)) missing_r.push_back(r);
  }
  for (const auto& c : wall.compositors()) {
    if (c.id() != 0 && !compositor_peers.contains(c.id())) missing_c.push_back(c.id());
  }
  if (!forced && (!missing_r.empty() || !missing_c.empty())) return;
  if (!missing_r.empty() || !missing_c.empty()) {
    MW_WARN("starting after {} ms without renderers [{}] and compositors [{}]", opt.start_wait_ms,
            fmt::join(missing_r, ","), fmt::join(missing_c, ","));
  } else {
    MW_INFO("every renderer and compositor is connected: granting frames");
  }
  started = true;
  start_timer.stop();
  advance();
}

bool CompositorDaemon::Impl::compositeReady() {
  bool any = false;
  while (true) {
    const uint64_t next = assembler->lastCompleted() + 1;
    // The ring slot of the next frame still holds an older frame waiting for its release.
    if (ring[next % ring.size()].frame != 0) break;
    auto ready = assembler->takeReady(net::wallClockUs());
    if (!ready) break;
    compositeFrame(*ready);
    any = true;
  }
  return any;
}

void CompositorDaemon::Impl::compositeFrame(pixels::ReadyFrame& ready) {
  Slot& slot = ring[ready.frame % ring.size()];
  slot.frame = ready.frame;
  fragment_ptrs.clear();
  for (const auto& f : ready.fragments) fragment_ptrs.push_back(&f);
  targets.clear();
  for (size_t i = 0; i < tile_rects.size(); ++i) {
    targets.push_back({tile_rects[i], &slot.tiles[i], fragment_ptrs});
  }
  const int64_t t0 = net::nowUs();
  compositor->compositeFrame(targets, background_rgba);
  const int64_t composite_us = net::nowUs() - t0;

  FrameStats& st = slot.stats;
  st = FrameStats{};
  st.frame = ready.frame;
  st.compositor = opt.id;
  // Renderers that left are not waited for, but the frame still lacks their part.
  std::set<uint32_t> missing(ready.missing_renderers.begin(), ready.missing_renderers.end());
  std::set<uint32_t> sent;
  for (const auto& f : ready.fragments) {
    const uint64_t bytes = f.ByteSizeLong();
    st.bytes_in += bytes;
    st.renderers.push_back({f.renderer_id(), f.level(), f.render_us(), f.triangles_drawn(), bytes,
                            f.viewport_x(), f.viewport_y(), f.scale(), f.cpu_us(),
                            f.band_triangles()});
    // The LOD of the frame: every renderer drew with the grant's step; tau is per level.
    st.cluster_lod = f.cluster_lod();
    st.quality_step = f.quality_step();
    if (f.level() < 64) {
      if (st.tau_px.size() <= f.level()) st.tau_px.resize(f.level() + 1, 0.0);
      st.tau_px[f.level()] = f.tau_px();
    }
    sent.insert(f.renderer_id());
    // Every renderer draws the same snapshot, so their gazes agree; the newest arrival is the
    // one a late packet would show, and the conservative end of gaze-to-photon latency.
    if (!st.has_gaze || f.gaze_arrival_time_us() > st.gaze_arrival_time_us) {
      st.has_gaze = true;
      st.gaze_x_px = f.gaze_x_px();
      st.gaze_y_px = f.gaze_y_px();
      st.gaze_arrival_time_us = f.gaze_arrival_time_us();
    }
  }
  for (uint32_t r : absent_renderers) {
    if (!sent.contains(r)) missing.insert(r);
  }
  st.missing_renderers.assign(missing.begin(), missing.end());
  st.degraded = !missing.empty();
  st.composite_ms = static_cast<double>(composite_us) / 1000.0;
  if (auto g = grant_times.find(ready.frame); g != grant_times.end()) st.grant_time_us = g->second;
  // Older grants can no longer be composited.
  grant_times.erase(grant_times.begin(), grant_times.upper_bound(ready.frame));

  ++frames_composited;
  m_composited->inc();
  m_composite_us->observe(static_cast<double>(composite_us));
  if (st.degraded) {
    ++frames_degraded;
    m_degraded->inc();
    MW_DEBUG("frame {} degraded: missing renderers [{}]", ready.frame,
             fmt::join(st.missing_renderers, ","));
  }

  auto* sr = slot.swap_ready.mutable_swap_ready();
  sr->Clear();
  sr->set_frame(ready.frame);
  sr->set_compositor_id(opt.id);
  sr->set_degraded(st.degraded);
  for (uint32_t r : st.missing_renderers) sr->add_missing_renderers(r);
  sr->set_composite_us(static_cast<uint32_t>(std::min<int64_t>(composite_us, UINT32_MAX)));
  if (is_master) {
    barrier->ready(ready.frame, 0);
  } else {
    if (master_link->isConnected()) master_link->send(slot.swap_ready);
    if (ready.frame <= released_through) {
      // Released while we were away from the barrier: show it now rather than never.
      const uint64_t now = net::wallClockUs();
      present(slot, now, now);
    }
  }
}

bool CompositorDaemon::Impl::releaseReady() {
  bool any = false;
  while (auto frame = barrier->takeReleasable()) {
    any = true;
    const uint64_t release_time = net::wallClockUs();
    v1::StreamMessage m;
    m.mutable_swap_release()->set_frame(*frame);
    m.mutable_swap_release()->set_release_time_us(release_time);
    for (const auto& [key, peer] : peers) {
      if (peer.role == Role::kCompositor && peer.conn->isOpen()) peer.conn->send(m);
    }
    grant_window->swapped(*frame);
    outstanding.erase(*frame);
    feedGovernor(*frame, release_time);
    onRelease(*frame, release_time, net::wallClockUs());
  }
  if (grant_window->finished() && !stopping) {
    requestStop(fmt::format("the last frame ({}) is presented", grant_window->lastSwapped()));
  }
  return any;
}

// Master: a frame's time is the interval between its release and the one before (the rate the
// wall shows frames at); a gap in the numbers (a restart, skipped frames) starts over.
void CompositorDaemon::Impl::feedGovernor(uint64_t frame, uint64_t release_time_us) {
  if (governor_last_frame != 0 && frame == governor_last_frame + 1 &&
      release_time_us > governor_last_release_us) {
    const uint32_t before = governor->step();
    const uint32_t after =
        governor->onFrame(static_cast<double>(release_time_us - governor_last_release_us) / 1000.0);
    if (after != before) {
      m_quality_changes->inc();
      MW_DEBUG("governor: quality step {} -> {} (smoothed {:.1f} ms)", before, after,
               governor->smoothedMs());
    }
    m_quality_step->set(after);
    m_governor_ms->set(governor->smoothedMs());
  }
  governor_last_frame = frame;
  governor_last_release_us = release_time_us;
}

void CompositorDaemon::Impl::onRelease(uint64_t frame, uint64_t release_time_us,
                                       uint64_t receipt_us) {
  if (frame <= released_through) return;
  released_through = frame;
  for (auto& slot : ring) {
    if (slot.frame != 0 && slot.frame < frame) {
      // Released without us (we were away); it will never be shown.
      m_unpresented->inc();
      slot.frame = 0;
    }
  }
  Slot& slot = ring[frame % ring.size()];
  if (slot.frame == frame) present(slot, release_time_us, receipt_us);
}

void CompositorDaemon::Impl::present(Slot& slot, uint64_t release_time_us, uint64_t receipt_us) {
  const int64_t skew = static_cast<int64_t>(receipt_us) - static_cast<int64_t>(release_time_us);
  views.clear();
  for (size_t i = 0; i < tile_coords.size(); ++i) {
    views.push_back({tile_coords[i].column, tile_coords[i].row, &slot.tiles[i]});
  }
  const int64_t t0 = net::nowUs();
  for (auto& sink : sinks) {
    if (auto s = sink->present(slot.frame, views); !s) {
      m_sink_errors->inc();
      bad_input_log.log(core::LogLevel::kError, fmt::format("{}: frame {}: {}", sink->name(),
                                                            slot.frame, s.error().message()));
    }
  }
  const int64_t present_us = net::nowUs() - t0;
  // The photons: the tiles have left for every sink (display, files) by now.
  slot.stats.present_time_us = net::wallClockUs();
  slot.stats.skew_us = skew;
  slot.stats.release_time_us = release_time_us;
  slot.stats.present_ms = static_cast<double>(present_us) / 1000.0;
  m_skew_us->observe(static_cast<double>(std::max<int64_t>(skew, 0)));
  m_present_us->observe(static_cast<double>(present_us));
  m_presented->inc();
  if (stats_log) {
    if (auto s = stats_log->append(slot.stats); !s) {
      bad_input_log.log(core::LogLevel::kError, s.error().message());
    }
  }
  const uint64_t frame = slot.frame;
  last_presented = frame;
  slot.frame = 0;
  MW_DEBUG("presented frame {} (skew {} us)", frame, skew);
  if (!is_master && opt.frames != 0 && frame >= opt.frames) {
    requestStop(fmt::format("frame {} is presented", frame));
  }
}

// The wall clock of a frame's grant (the master's own, another compositor's receipt), for the
// stats: a frame-locked packet waiting at stated becomes the view only once its frame is granted.
void CompositorDaemon::Impl::noteGrant(uint64_t frame) {
  grant_times.insert_or_assign(frame, net::wallClockUs());  // a restarted master grants anew
  // Bounded however the frames go: at most a window's worth of grants is still open.
  while (grant_times.size() > 4 * (frames_in_flight + 1)) grant_times.erase(grant_times.begin());
}

// Completes every frame up to `through` without compositing it: frames this compositor was
// never granted (it was away) or that the master released without it.
void CompositorDaemon::Impl::fastForward(uint64_t through) {
  const uint64_t before = assembler->lastCompleted();
  if (through <= before) return;
  // O(1) however far the master jumped (a restarted master skips what its peers saw).
  assembler->skipPast(through);
  const uint64_t skipped = through - before;
  m_skipped->inc(skipped);
  MW_INFO("skipped {} frame(s) up to {} that this compositor was not part of", skipped, through);
}

void CompositorDaemon::Impl::rearmDeadline() {
  const uint64_t next = assembler->lastCompleted() + 1;
  auto deadline = assembler->nextDeadline();
  if (!deadline || ring[next % ring.size()].frame != 0) {
    deadline_timer.stop();
    return;
  }
  const uint64_t now = net::wallClockUs();
  deadline_timer.start(microseconds(*deadline > now ? *deadline - now : 0));
}

// ---------------------------------------------------------------------------------------------
// Life cycle

void CompositorDaemon::Impl::requestStop(std::string_view why) {
  if (stopping) return;
  stopping = true;
  MW_INFO("stopping: {}", why);
  net::notifyStopping();
  // Let the last SwapRelease / SwapReady leave before the sockets close.
  flush_started_us = net::nowUs();
  flush_timer.startPeriodic(milliseconds(5));
}

void CompositorDaemon::Impl::flushTick() {
  size_t pending = 0;
  for (const auto& [key, peer] : peers) {
    if (peer.conn->isOpen()) pending += peer.conn->pendingBytes();
  }
  if (master_link && master_link->connection() != nullptr) {
    pending += master_link->connection()->pendingBytes();
  }
  if (pending == 0 || net::nowUs() - flush_started_us > kFlushTimeoutUs) {
    flush_timer.stop();
    loop.stop();
  }
}

void CompositorDaemon::Impl::housekeeping() {
  const int64_t now = net::nowUs();
  for (auto& [key, peer] : peers) {
    if (peer.role == Role::kUnknown && peer.conn->isOpen() &&
        now - peer.accepted_us > kHelloTimeoutUs) {
      dropPeer(key, peer, "no_hello", "no Hello within 5 s");
    }
  }
  net::notifyStatus(fmt::format(
      "frames {} (degraded {}), presented {}, renderers {}/{}, {}", frames_composited,
      frames_degraded, last_presented, renderer_peers.size(), configured_renderers.size(),
      is_master
          ? fmt::format("compositors {}/{}", compositor_peers.size() + 1, wall.compositors_size())
          : (master_link->isConnected() ? std::string("master connected")
                                        : std::string("master not connected"))));
}

// Pings while frames are composited, and while there is nothing to wait for: the master before
// its first grant or with nothing in flight, another compositor with no granted frame open or no
// master to get one from. A frame that stays granted but never completes stops the pings.
bool CompositorDaemon::Impl::watchdogProgress() {
  const bool moved = frames_composited != watchdog_seen;
  watchdog_seen = frames_composited;
  if (moved) return true;
  if (is_master) return !started || grant_window->inFlight() == 0;
  return !master_link->isConnected() || !assembler->nextDeadline().has_value();
}

core::Status CompositorDaemon::Impl::finish() {
  core::Status first;
  for (auto& sink : sinks) {
    if (auto s = sink->finish(); !s && first) first = s.error().context(sink->name());
  }
  MW_INFO("done: {} frames composited ({} degraded), last presented {}", frames_composited,
          frames_degraded, last_presented);
  return first;
}

// ---------------------------------------------------------------------------------------------

CompositorDaemon::CompositorDaemon(std::unique_ptr<Impl> impl) : impl_(std::move(impl)) {}
CompositorDaemon::~CompositorDaemon() = default;

core::Result<std::unique_ptr<CompositorDaemon>> CompositorDaemon::create(
    net::EventLoop& loop, CompositorDaemonOptions options) {
  auto impl = std::make_unique<Impl>(loop, std::move(options));
  if (auto s = impl->init(); !s) return s.error();
  return std::unique_ptr<CompositorDaemon>(new CompositorDaemon(std::move(impl)));
}

core::Status CompositorDaemon::run() {
  impl_->loop.run();
  return impl_->finish();
}

}  // namespace metawall::compositord

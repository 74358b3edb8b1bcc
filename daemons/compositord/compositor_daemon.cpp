#include "compositor_daemon.h"

#include <algorithm>
#include <chrono>
#include <utility>

#include <fmt/format.h>

#include "compositor_config.h"
#include "compositor_metrics.h"
#include "follower_link.h"
#include "follower_pacing.h"
#include "frame_overlay.h"
#include "frame_ring.h"
#include "frame_stats_log.h"
#include "master_pacing.h"
#include "metawall/auth/stream_key.h"
#include "metawall/core/host_port.h"
#include "metawall/core/log.h"
#include "metawall/daemon/daemon_shell.h"
#include "metawall/net/framed_stream.h"
#include "metawall/net/metrics.h"
#include "metawall/net/systemd.h"
#include "metawall/scanout/window_sink.h"
#include "metawall/v1/stream.pb.h"
#include "metawall/wall/lod_governor.h"
#include "peer_table.h"

namespace metawall::compositord {
namespace {

using std::chrono::microseconds;
using std::chrono::milliseconds;

// At the end of a run the master waits this long at most for its last releases to leave.
constexpr int64_t kFlushTimeoutUs = 2'000'000;

v1::StreamMessage grantMessage(const Grant& grant) {
  v1::StreamMessage m;
  m.mutable_grant()->set_frame(grant.frame);
  m.mutable_grant()->set_deadline_us(grant.deadline_us);
  m.mutable_grant()->set_quality_step(grant.quality_step);
  m.mutable_grant()->set_start_at_us(grant.start_at_us);
  return m;
}

// What the master and the other compositors (followers) do differently, chosen once at set-up:
// the master grants frames and releases the swap barrier (MasterPacing); a follower gets both
// from the master over its FollowerLink (FollowerPacing). Everything else is the same parts.
class Role {
 public:
  virtual ~Role() = default;
  // Once the listener is up: the master begins its start wait, a follower connects to the
  // master.
  virtual core::Status start() = 0;
  // The peer table's events (see PeerTable::Events); the frame ring has heard of them first.
  virtual void joined(PeerId peer, uint64_t last_frame, net::FramedConnection& stream) = 0;
  virtual void left(PeerId peer) = 0;
  virtual void swapReady(uint32_t compositor, uint64_t frame) = 0;
  // The pacing steps around compositing: new grants before, releases after. True when one
  // made progress.
  virtual bool grant() = 0;
  virtual bool release() = 0;
  // The frame ring has just composited `slot`'s frame.
  virtual void composited(FrameRing::Slot& slot) = 0;
  // connected_compositors: the master's compositor streams; a follower's link (1 or 0).
  virtual double connectedCompositors() const = 0;
  // The end of the systemd status line.
  virtual std::string status() const = 0;
  // Nothing to wait for (the watchdog pings without progress): the master before its first
  // grant or with nothing in flight, a follower with no granted frame open or no master to get
  // one from.
  virtual bool idle() const = 0;
  // Bytes queued on the role's own stream (the follower's link), for the flush at the end.
  virtual size_t pendingBytes() = 0;
  // When the role must run again without any input (the master's swap barrier deadline), wall
  // clock; nullopt when never.
  virtual std::optional<uint64_t> nextDeadline() const = 0;
};

}  // namespace

struct CompositorDaemon::Impl {
  class Master;
  class Follower;

  Impl(net::EventLoop& event_loop, CompositorDaemonOptions options)
      : loop(event_loop),
        opt(std::move(options)),
        m(metrics),
        deadline_timer(loop, [this] { advance(); }),
        housekeeping_timer(loop, [this] { housekeeping(); }),
        flush_timer(loop, [this] { flushTick(); }),
        window_timer(loop, [this] {
          for (auto* w : windows) w->pumpEvents();
        }) {}

  core::Status init();
  core::Status initNetwork();
  // Every peer stream's options: the output budget (CompositorConfig::peer_output_budget_bytes).
  net::FramedOptions peerOptions() const {
    net::FramedOptions o;
    o.max_pending_bytes = cfg.peer_output_budget_bytes;
    return o;
  }

  // The peer table's events.
  void onJoined(PeerId peer, uint64_t last_frame, net::FramedConnection& stream);
  void onLeft(PeerId peer);
  void onFragment(v1::Fragment& fragment, size_t bytes);

  // Pacing: runs the role's steps and the frame ring until none makes progress.
  void advance();
  bool compositeReady();
  void rearmDeadline();

  // Life cycle.
  void requestStop(std::string_view why);
  void flushTick();
  void housekeeping();
  // --overlay-image: the picture again when its file changed (at start and once a second).
  void pollOverlayImage();
  bool watchdogProgress();
  core::Status finish();

  net::EventLoop& loop;
  CompositorDaemonOptions opt;
  CompositorConfig cfg;
  std::optional<OverlayImageFile> overlay_image;  // --overlay-image
  // The wall's stream key, which every stream proves (docs/SECURITY.md); set in init().
  std::optional<auth::StreamKey> key;

  // Metrics (the registry owns them).
  net::MetricsRegistry metrics;
  CompositorMetrics m;

  // The parts (see their headers).
  std::unique_ptr<FrameRing> ring;
  std::vector<scanout::WindowSink*> windows;  // among the ring's sinks
  std::unique_ptr<net::FramedListener> listener;
  std::unique_ptr<PeerTable> peers;
  std::unique_ptr<Role> role;

  // Progress.
  uint64_t watchdog_seen = 0;
  bool stopping = false;
  bool advancing = false;
  bool advance_again = false;
  int64_t flush_started_us = 0;

  // Loop registrations last, so they go first on destruction.
  net::Timer deadline_timer;
  net::Timer housekeeping_timer;
  net::Timer flush_timer;
  net::Timer window_timer;
  daemon::DaemonShell shell{loop};
};

// ---------------------------------------------------------------------------------------------
// The master: grants, the start wait, releases and the governor (MasterPacing).

class CompositorDaemon::Impl::Master final : public Role {
 public:
  explicit Master(Impl& daemon)
      : d_(daemon),
        pacing_(MasterPacingConfig{d_.cfg.frames_in_flight, d_.opt.frames, d_.cfg.deadline_ms,
                                   d_.cfg.renderers, d_.cfg.followers, d_.cfg.governor,
                                   d_.cfg.pace_starts, minGrantIntervalUs(d_.opt.max_fps)}),
        m_quality_step_(d_.metrics.gauge("metawall_compositor_quality_step",
                                         "Master: the governor's quality step of the newest grant "
                                         "(0 = full quality)")),
        m_governor_seconds_(
            d_.metrics.gauge("metawall_compositor_governor_frame_seconds",
                             "Master: the governor's smoothed frame time, seconds")),
        m_quality_changes_(d_.metrics.counter("metawall_compositor_quality_changes_total",
                                              "Master: changes of the governor's quality step")),
        m_barrier_timeouts_(d_.metrics.counter(
            "metawall_compositor_barrier_timeouts_total",
            "Master: compositors the swap barrier went on without at a frame's deadline")),
        start_timer_(d_.loop, [this] { tryStart(/*forced=*/true); }) {
    const wall::GovernorConfig& gc = d_.cfg.governor;
    if (gc.target_ms > 0) {
      MW_INFO("governor: target {:.1f} ms per frame, quality floor {}, up to step {}", gc.target_ms,
              gc.quality_floor, wall::maxQualityStep(gc.levels, gc.quality_floor));
    }
  }

  core::Status start() override {
    if (d_.opt.start_wait_ms > 0) start_timer_.start(milliseconds(d_.opt.start_wait_ms));
    tryStart(/*forced=*/d_.opt.start_wait_ms == 0);
    return {};
  }

  void joined(PeerId peer, uint64_t last_frame, net::FramedConnection& stream) override {
    const bool past = peer.role == PeerRole::kRenderer
                          ? pacing_.rendererJoined(peer.id, last_frame)
                          : pacing_.compositorJoined(peer.id, last_frame);
    if (past) {
      MW_WARN(
          "{} saw frame {}, above this master's frame {}: the frames in flight finish, then "
          "grants go on from frame {}",
          peerName(peer, stream), last_frame, pacing_.lastGranted(), last_frame + 1);
    }
    // It may take part in the frames already granted (a rejoin gets them at once).
    for (const Grant& g : pacing_.grantsInFlight()) stream.send(grantMessage(g));
    tryStart(/*forced=*/false);
  }

  void left(PeerId peer) override {
    if (peer.role == PeerRole::kRenderer) {
      pacing_.rendererLeft(peer.id);
    } else {
      pacing_.compositorLeft(peer.id);
    }
  }

  // A report of a frame never granted, or of no frame, is out of protocol (master_pacing.h):
  // dropped, counted, and the stream closed; an old one is ignored.
  void swapReady(uint32_t compositor, uint64_t frame) override {
    const SwapReadyCheck check = pacing_.swapReady(frame, compositor);
    if (check != SwapReadyCheck::kNotGranted && check != SwapReadyCheck::kNoFrame) return;
    d_.m.dropped.with("swap_ready_frame").inc();
    d_.peers->closePeer(
        PeerId{PeerRole::kCompositor, compositor}, "swap_ready_frame",
        check == SwapReadyCheck::kNoFrame
            ? fmt::format("SwapReady of frame {}, no frame number (1..{})", frame,
                          pacing::kMaxFrameNumber)
            : fmt::format("SwapReady of frame {}, never granted (the newest grant is {})", frame,
                          pacing_.lastGranted()));
  }

  bool grant() override {
    if (d_.stopping) return false;
    bool any = false;
    while (auto g = pacing_.nextGrant(net::wallClockUs())) {
      const uint64_t frame = g->grant.frame;
      if (g->renumbered_through != 0) {
        MW_INFO("granting from frame {}: frames up to {} were numbered before this master started",
                frame, g->renumbered_through);
        d_.ring->skipPast(g->renumbered_through);
      }
      d_.peers->sendToAll(grantMessage(g->grant));
      d_.ring->granted(frame, g->grant.deadline_us, net::wallClockUs());
      MW_DEBUG("granted frame {}", frame);
      any = true;
    }
    return any;
  }

  bool release() override {
    bool any = false;
    while (auto r = pacing_.nextRelease(net::wallClockUs())) {
      any = true;
      v1::StreamMessage release;
      release.mutable_swap_release()->set_frame(r->frame);
      release.mutable_swap_release()->set_release_time_us(r->release_time_us);
      d_.peers->sendToCompositors(release);
      if (r->governor) {
        if (r->governor->step_after != r->governor->step_before) {
          m_quality_changes_.inc();
          MW_DEBUG("governor: quality step {} -> {} (smoothed {:.1f} ms)", r->governor->step_before,
                   r->governor->step_after, r->governor->smoothed_ms);
        }
        m_quality_step_.set(r->governor->step_after);
        m_governor_seconds_.set(r->governor->smoothed_ms / 1000.0);
      }
      if (!r->timed_out.empty()) {
        m_barrier_timeouts_.inc(r->timed_out.size());
        barrier_log_.log(core::LogLevel::kWarn,
                         fmt::format("frame {} released without compositor(s) [{}]: no SwapReady "
                                     "by the barrier's deadline; frames go on without them until "
                                     "they report in step",
                                     r->frame, fmt::join(r->timed_out, ",")));
      }
      if (d_.ring->release(r->frame, r->release_time_us, net::wallClockUs(),
                           r->missing_compositors)) {
        pacing_.shown(r->frame, net::wallClockUs());
      }
    }
    if (pacing_.finished() && !d_.stopping) {
      d_.requestStop(fmt::format("the last frame ({}) is presented", pacing_.lastReleased()));
    }
    return any;
  }

  void composited(FrameRing::Slot& slot) override {
    pacing_.swapReady(slot.frame, 0);
    if (!slot.stats.degraded) {
      uint64_t assembled = 0;
      for (const auto& r : slot.stats.renderers) assembled = std::max(assembled, r.arrival_time_us);
      if (assembled != 0) pacing_.assembled(slot.frame, assembled);
    }
  }

  double connectedCompositors() const override {
    return static_cast<double>(d_.peers->compositors());
  }

  std::string status() const override {
    return fmt::format("compositors {}/{}", d_.peers->compositors() + 1, d_.cfg.compositors);
  }

  bool idle() const override { return !pacing_.started() || pacing_.inFlight() == 0; }

  size_t pendingBytes() override { return 0; }

  // The barrier's deadline, or the time a grant held back by --max-fps is due, the earlier.
  std::optional<uint64_t> nextDeadline() const override {
    auto deadline = pacing_.nextBarrierDeadline();
    const auto due = pacing_.nextGrantDue(net::wallClockUs());
    if (due && (!deadline || *due < *deadline)) deadline = due;
    return deadline;
  }

 private:
  void tryStart(bool forced) {
    const auto report = pacing_.tryStart(forced);
    if (!report) {
      if (forced && pacing_.waitingForARenderer()) {
        MW_WARN("no renderer connected after {} ms: the first grant waits for one",
                d_.opt.start_wait_ms);
      }
      return;
    }
    if (!report->missing_renderers.empty() || !report->missing_compositors.empty()) {
      MW_WARN("starting after {} ms without renderers [{}] and compositors [{}]",
              d_.opt.start_wait_ms, fmt::join(report->missing_renderers, ","),
              fmt::join(report->missing_compositors, ","));
    } else {
      MW_INFO("every renderer and compositor is connected: granting frames");
    }
    start_timer_.stop();
    d_.advance();
  }

  Impl& d_;
  MasterPacing pacing_;
  net::Gauge& m_quality_step_;
  net::Gauge& m_governor_seconds_;
  net::Counter& m_quality_changes_;
  net::Counter& m_barrier_timeouts_;
  core::RateLimitedLog barrier_log_{1.0, 5.0};
  net::Timer start_timer_;  // last, so it goes first on destruction
};

// ---------------------------------------------------------------------------------------------
// A follower: the link to the master and what it does with grants and releases (FollowerPacing).

class CompositorDaemon::Impl::Follower final : public Role {
 public:
  explicit Follower(Impl& daemon) : d_(daemon), pacing_(d_.cfg.frames_in_flight) {}

  core::Status start() override {
    FollowerLink::Callbacks cb;
    // A restarted master numbers its grants after last_frame (see Hello.last_frame).
    cb.last_frame = [this] {
      return std::max(
          {d_.ring->lastPresented(), d_.ring->lastCompleted(), pacing_.lastGrantSeen()});
    };
    cb.on_established = [this] { onMasterConnected(); };
    cb.on_grant = [this](uint64_t frame, uint64_t deadline_us) { onGrant(frame, deadline_us); };
    cb.on_release = [this](uint64_t frame, uint64_t release_time_us, uint64_t receipt_us) {
      onRelease(frame, release_time_us, receipt_us);
    };
    auto link =
        FollowerLink::connect(d_.loop, d_.cfg.master_address,
                              FollowerLink::Identity{&*d_.key, d_.opt.id, d_.cfg.fingerprint}, d_.m,
                              std::move(cb), d_.peerOptions());
    if (!link) return link.error().context("--master " + d_.cfg.master_address);
    link_ = std::move(*link);
    MW_INFO("connecting to the master at {}", d_.cfg.master_address);
    return {};
  }

  // A follower accepts no compositors (HelloPolicy::accepts_compositors), so only renderers
  // join and leave, and no SwapReady comes; the frame ring follows renderers by itself.
  void joined(PeerId, uint64_t, net::FramedConnection&) override {}
  void left(PeerId) override {}
  void swapReady(uint32_t, uint64_t) override {}
  // Grants and releases come from the master (onGrant, the link's on_release).
  bool grant() override { return false; }
  bool release() override { return false; }

  void composited(FrameRing::Slot& slot) override {
    if (link_->isConnected()) link_->send(slot.swap_ready);
    if (slot.frame <= d_.ring->releasedThrough()) {
      // Released while we were away from the barrier: show it now rather than never.
      const uint64_t frame = slot.frame;
      const uint64_t now = net::wallClockUs();
      d_.ring->present(slot, now, now);
      presented(frame);
    }
  }

  double connectedCompositors() const override { return link_ && link_->isConnected() ? 1.0 : 0.0; }

  std::string status() const override {
    return link_->isConnected() ? std::string("master connected")
                                : std::string("master not connected");
  }

  bool idle() const override { return !link_->isConnected() || !d_.ring->frameOpen(); }

  size_t pendingBytes() override { return link_ ? link_->pendingBytes() : 0; }

  std::optional<uint64_t> nextDeadline() const override { return std::nullopt; }

 private:
  // The master proved itself on a new stream (the link said Hello at connect).
  void onMasterConnected() {
    // Frames composited while the link was down were never reported: the barrier waits for them.
    for (const FrameRing::Slot* slot : d_.ring->heldSlots()) link_->send(slot->swap_ready);
    pacing_.connected();
    MW_INFO("connected to the master at {}", d_.cfg.master_address);
  }

  void onGrant(uint64_t frame, uint64_t deadline_us) {
    const uint64_t last_presented = d_.ring->lastPresented();
    const auto plan = pacing_.onGrant(frame, last_presented, d_.ring->lastCompleted());
    if (!plan) {
      refused("master_grant_frame", plan.error());
      return;
    }
    if (plan->start_over) {
      MW_WARN(
          "the master grants frame {} after frame {} was presented: it restarted; "
          "starting over",
          frame, last_presented);
      d_.ring->startOver();
    }
    if (plan->drop_before != 0) d_.ring->dropBefore(plan->drop_before);
    if (plan->skip_through != 0) d_.ring->fastForward(plan->skip_through);
    d_.ring->granted(frame, deadline_us, net::wallClockUs());
    d_.advance();
  }

  void onRelease(uint64_t frame, uint64_t release_time_us, uint64_t receipt_us) {
    if (auto s = pacing_.onRelease(frame); !s) {
      refused("master_release_frame", s.error());
      return;
    }
    if (d_.ring->release(frame, release_time_us, receipt_us)) presented(frame);
    d_.advance();
  }

  // A grant or release that FollowerPacing refused: dropped, counted, logged rate-limited.
  void refused(std::string_view label, const core::Error& why) {
    d_.m.dropped.with(label).inc();
    bad_master_log_.log(core::LogLevel::kWarn, fmt::format("master {}: dropped: {}",
                                                           d_.cfg.master_address, why.message()));
  }

  // --frames: a follower stops once it presented the last frame (the master stops on its own).
  void presented(uint64_t frame) {
    if (d_.opt.frames != 0 && frame >= d_.opt.frames) {
      d_.requestStop(fmt::format("frame {} is presented", frame));
    }
  }

  Impl& d_;
  FollowerPacing pacing_;
  core::RateLimitedLog bad_master_log_{5.0, 20.0};
  std::unique_ptr<FollowerLink> link_;
};

// ---------------------------------------------------------------------------------------------
// Set-up

core::Status CompositorDaemon::Impl::init() {
  auto resolved = resolveConfig(opt);
  if (!resolved) return resolved.error();
  cfg = std::move(*resolved);
  auto loaded_key =
      auth::loadRequiredStreamKey(opt.stream_key, "metawall-compositord", "--stream-key FILE");
  if (!loaded_key) {
    return opt.stream_key.empty() ? loaded_key.error() : loaded_key.error().context("--stream-key");
  }
  key.emplace(std::move(*loaded_key));

  metrics.gaugeFunction("metawall_compositor_connected_renderers",
                        "Renderer streams that proved themselves",
                        [this] { return static_cast<double>(peers ? peers->renderers() : 0); });
  metrics.gaugeFunction("metawall_compositor_connected_compositors",
                        "Master: compositor streams that proved themselves; others: 1 while the "
                        "link to the master is established",
                        [this] { return role ? role->connectedCompositors() : 0.0; });
  metrics.gaugeFunction("metawall_compositor_unproven_streams",
                        "Accepted streams that have not proved the stream key (yet)",
                        [this] { return static_cast<double>(peers ? peers->unproven() : 0); });
  // The listener's counts under the names stated's query listener uses too.
  net::shared_metrics::connectionsAccepted(
      metrics, [this] { return static_cast<double>(listener ? listener->accepted() : 0); });
  net::shared_metrics::connectionsOpen(
      metrics, [this] { return static_cast<double>(listener ? listener->openConnections() : 0); });
  metrics.gaugeFunction("metawall_compositor_last_presented_frame", "Newest frame presented",
                        [this] { return static_cast<double>(ring ? ring->lastPresented() : 0); });

  auto sinks = openSinks(
      cfg, opt.fps, [this] { requestStop("window closed"); },
      [this](char typed) {
        if (typed != 'o' || !ring) return;
        ring->setOverlay(!ring->overlay());
        MW_INFO("overlay {} (key 'o' in the window)", ring->overlay() ? "on" : "off");
      });
  if (!sinks) return sinks.error();
  windows = sinks->windows;
  std::optional<FrameStatsLog> stats_log;
  if (!opt.stats_path.empty()) {
    auto log = FrameStatsLog::open(opt.stats_path);
    if (!log) return log.error().context("--stats");
    stats_log.emplace(std::move(*log));
  }
  ring = std::make_unique<FrameRing>(
      FrameRingConfig{opt.id, cfg.geometry.tile_width_px, cfg.geometry.tile_height_px,
                      cfg.tile_coords, cfg.tile_rects, cfg.renderers, cfg.frames_in_flight,
                      cfg.background_rgba, opt.threads, cfg.geometry.planeRect(),
                      cfg.limits.viewport_width, cfg.limits.viewport_height, opt.overlay},
      std::move(sinks->sinks), std::move(stats_log), m);
  if (!opt.overlay_image.empty()) {
    overlay_image.emplace(opt.overlay_image);
    pollOverlayImage();
  }

  PeerTable::Events events;
  events.on_joined = [this](PeerId p, uint64_t last_frame, net::FramedConnection& s) {
    onJoined(p, last_frame, s);
  };
  events.on_left = [this](PeerId p) { onLeft(p); };
  events.on_fragment = [this](v1::Fragment& f, size_t bytes) { onFragment(f, bytes); };
  events.on_swap_ready = [this](uint32_t id, uint64_t frame) {
    role->swapReady(id, frame);
    advance();
  };
  peers = std::make_unique<PeerTable>(loop, *key, opt.id,
                                      HelloPolicy{cfg.fingerprint, cfg.renderers, cfg.compositors,
                                                  /*accepts_compositors=*/cfg.is_master},
                                      cfg.limits, m, std::move(events), cfg.max_unproven_streams);
  if (cfg.is_master) {
    role = std::make_unique<Master>(*this);
  } else {
    role = std::make_unique<Follower>(*this);
  }
  return initNetwork();
}

core::Status CompositorDaemon::Impl::initNetwork() {
  const std::string& listen_address = cfg.listen_address;
  net::ListenerOptions limits;
  limits.max_connections = cfg.max_streams;
  limits.on_failure = [this](net::AcceptFailure failure) {
    m.refused.with(net::acceptFailureName(failure)).inc();
  };
  auto l = net::FramedListener::listen(
      loop, listen_address,
      [this](std::unique_ptr<net::FramedConnection> c) {
        peers->accept(std::move(c), net::nowUs());
      },
      peerOptions(), std::move(limits));
  if (!l) return l.error().context("listen " + listen_address);
  listener = std::move(*l);

  std::string metrics_address = opt.metrics;
  if (metrics_address.empty()) {
    for (const auto& c : cfg.wall.compositors()) {
      if (c.id() == opt.id && c.metrics_port() != 0) {
        auto hp = core::parseHostPort(listen_address);
        if (hp) {
          metrics_address = core::formatHostPort(hp->host, static_cast<uint16_t>(c.metrics_port()));
        }
      }
    }
  }
  daemon::registerBuildInfo(metrics);
  if (auto s = shell.serveMetrics(metrics, metrics_address); !s) return s;
  daemon::PortFile ports;
  ports.add("listen", std::to_string(listener->localPort()));
  ports.add("metrics", std::to_string(shell.metricsPort()));
  if (auto s = shell.writePortFile(opt.port_file, ports); !s) return s;

  if (auto s = role->start(); !s) return s;

  shell.stopOnSignals([this] { stopping = true; });
  housekeeping_timer.startPeriodic(std::chrono::seconds(1));
  if (!windows.empty()) window_timer.startPeriodic(milliseconds(50));
  shell.startWatchdog([this] { return watchdogProgress(); });

  MW_INFO(
      "compositor {}{} of wall '{}' listening on {}{}; tiles {}; renderers [{}]; D={}, "
      "deadline {} ms, {} thread(s), {} mode; at most {} streams ({} unproven), {} KiB unsent "
      "each",
      opt.id, cfg.is_master ? " (master)" : "", cfg.wall.name(), listener->localAddress(),
      shell.metricsPort() != 0 ? fmt::format(", /metrics on port {}", shell.metricsPort()) : "",
      cfg.tile_coords.size(), fmt::join(cfg.renderers, ","), cfg.frames_in_flight, cfg.deadline_ms,
      opt.threads, wall::viewModeName(opt.mode), cfg.max_streams, cfg.max_unproven_streams,
      cfg.peer_output_budget_bytes >> 10);
  shell.ready();
  return {};
}

// ---------------------------------------------------------------------------------------------
// The peer table's events

void CompositorDaemon::Impl::onJoined(PeerId peer, uint64_t last_frame,
                                      net::FramedConnection& stream) {
  if (peer.role == PeerRole::kRenderer) ring->rendererJoined(peer.id);
  role->joined(peer, last_frame, stream);
  advance();
}

void CompositorDaemon::Impl::onLeft(PeerId peer) {
  if (peer.role == PeerRole::kRenderer) {
    ring->rendererLeft(peer.id);
    MW_INFO("renderer {} left: frames stop waiting for it", peer.id);
  } else {
    MW_WARN("compositor {} left: the swap barrier goes on without it", peer.id);
  }
  role->left(peer);
  advance();
}

void CompositorDaemon::Impl::onFragment(v1::Fragment& fragment, size_t bytes) {
  if (ring->add(std::move(fragment), bytes, net::wallClockUs())) advance();
}

// ---------------------------------------------------------------------------------------------
// Pacing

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
    progress = role->grant() || progress;
    progress = compositeReady() || progress;
    progress = role->release() || progress;
  }
  advancing = false;
  rearmDeadline();
}

bool CompositorDaemon::Impl::compositeReady() {
  bool any = false;
  while (FrameRing::Slot* slot = ring->compositeNext(net::wallClockUs())) {
    role->composited(*slot);
    any = true;
  }
  return any;
}

// The earlier of the frame ring's compositing deadline and the role's own (the master's barrier).
void CompositorDaemon::Impl::rearmDeadline() {
  auto deadline = ring->nextDeadline();
  if (const auto own = role->nextDeadline(); own && (!deadline || *own < *deadline)) {
    deadline = own;
  }
  if (!deadline) {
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
  const size_t pending = peers->pendingBytes() + role->pendingBytes();
  if (pending == 0 || net::nowUs() - flush_started_us > kFlushTimeoutUs) {
    flush_timer.stop();
    loop.stop();
  }
}

void CompositorDaemon::Impl::housekeeping() {
  peers->reapUnproven(net::nowUs());
  pollOverlayImage();
  net::notifyStatus(fmt::format("frames {} (degraded {}), presented {}, renderers {}/{}, {}",
                                ring->framesComposited(), ring->framesDegraded(),
                                ring->lastPresented(), peers->renderers(), cfg.renderers.size(),
                                role->status()));
}

// Pings while frames are composited, and while there is nothing to wait for (Role::idle). A
// frame that stays granted but never completes stops the pings.
void CompositorDaemon::Impl::pollOverlayImage() {
  if (!overlay_image || !ring) return;
  auto changed = overlay_image->poll();
  if (!changed) {
    MW_WARN("{} (the overlay shows the picture it had)", changed.error().message());
    return;
  }
  // A margin of 16 pixels from the wall's top-left corner.
  if (*changed) ring->setOverlayImage(overlay_image->image(16, 16));
}

bool CompositorDaemon::Impl::watchdogProgress() {
  const bool moved = ring->framesComposited() != watchdog_seen;
  watchdog_seen = ring->framesComposited();
  if (moved) return true;
  return role->idle();
}

core::Status CompositorDaemon::Impl::finish() {
  core::Status first = ring->finish();
  MW_INFO("done: {} frames composited ({} degraded), last presented {}", ring->framesComposited(),
          ring->framesDegraded(), ring->lastPresented());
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

#include "render_daemon.h"

#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <chrono>
#include <csignal>
#include <cstdio>
#include <cstring>
#include <ctime>
#include <deque>
#include <optional>
#include <span>
#include <utility>
#include <vector>

#include <fmt/format.h>

#include "dataset.h"
#include "metawall/core/log.h"
#include "metawall/core/wall_file.h"
#include "metawall/mesh/partition_file.h"
#include "metawall/net/framed_stream.h"
#include "metawall/net/metrics.h"
#include "metawall/net/systemd.h"
#include "metawall/pixels/fragment_codec.h"
#include "metawall/pixels/image.h"
#include "metawall/render/gl_context.h"
#include "metawall/v1/snapshot.pb.h"
#include "metawall/v1/stream.pb.h"
#include "metawall/wall/from_wall_file.h"
#include "metawall/wall/lod_governor.h"
#include "metawall/wall/lod_tau.h"

namespace metawall::renderd {
namespace {

using std::chrono::microseconds;
using std::chrono::milliseconds;

// CPU time of the whole process (every thread), microseconds.
int64_t processCpuUs() {
  timespec ts{};
  clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &ts);
  return int64_t{ts.tv_sec} * 1'000'000 + ts.tv_nsec / 1000;
}

// The stream protocol this build speaks (stream.proto, Hello.version).
constexpr uint32_t kProtocolVersion = 1;

core::Status writePortFile(const std::string& path, uint16_t metrics_port) {
  const std::string tmp = fmt::format("{}.tmp-{}", path, getpid());
  std::FILE* f = std::fopen(tmp.c_str(), "w");
  if (f == nullptr) return core::Error(fmt::format("{}: cannot create: {}", tmp, strerror(errno)));
  const std::string text = fmt::format("metrics {}\n", metrics_port);
  const bool ok = std::fwrite(text.data(), 1, text.size(), f) == text.size();
  if (std::fclose(f) != 0 || !ok || std::rename(tmp.c_str(), path.c_str()) != 0) {
    std::remove(tmp.c_str());
    return core::Error(fmt::format("{}: cannot write: {}", path, strerror(errno)));
  }
  return {};
}

std::string hostPort(const std::string& host, uint32_t port) {
  return host.find(':') != std::string::npos ? fmt::format("[{}]:{}", host, port)
                                             : fmt::format("{}:{}", host, port);
}

}  // namespace

// How long the master waits for our Hello at start-up while some compositor is unreachable.
constexpr std::chrono::seconds kHelloWait{3};

struct RenderDaemon::Impl {
  // One compositor: its stream and the tiles it scans out (wall pixels).
  struct Link {
    uint32_t id = 0;
    std::string address;
    std::vector<wall::Rect> tiles;
    std::unique_ptr<net::Reconnector> stream;
    v1::StreamMessage out;  // this frame's fragment for the link, reused from frame to frame
  };
  // A granted frame waiting to be drawn, oldest first.
  struct Pending {
    uint64_t frame = 0;
    uint64_t deadline_us = 0;   // master's wall clock
    uint32_t quality_step = 0;  // the governor's step (Grant.quality_step)
    int64_t granted_us = 0;     // our monotonic clock
    enum class Snap { kWaiting, kHave, kNone } snap = Snap::kWaiting;
    std::string snap_problem;  // why kNone, for the log and the metric label
    v1::Snapshot snapshot;
  };

  Impl(net::EventLoop& event_loop, RenderDaemonOptions options)
      : loop(event_loop),
        opt(std::move(options)),
        pump_timer(loop, [this] { pump(); }),
        hello_timer(loop, [this] { helloMasterAnyway(); }),
        housekeeping_timer(loop, [this] { housekeeping(); }) {}

  core::Status init();
  core::Status initData();
  core::Status initNetwork();

  void onCompositorConnected(Link& link);
  void sayHello(Link& link);
  void helloMasterAnyway();
  void onCompositorMessage(Link& link, std::span<const std::byte> data);
  void onGrant(const v1::Grant& grant);
  void requestSnapshot(Pending& p);
  void onStatedMessage(std::span<const std::byte> data);
  void onStatedClosed(const std::string& reason);
  Pending* findPending(uint64_t frame);
  void pump();
  void renderFrame(Pending& p);
  render::ViewRequest viewRequest(const wall::FrameView& view, const wall::LevelView& lv,
                                  uint32_t quality_step) const;
  void housekeeping();
  bool watchdogProgress();

  net::EventLoop& loop;
  RenderDaemonOptions opt;

  // The wall, the data set and what this renderer draws.
  v1::WallFile wall;
  uint64_t fingerprint = 0;
  wall::FrameViewConfig view_config;
  int level = 0;
  PartitionChoice choice;
  // The LOD cut: the mode, this level's tau at full quality (its own pixels), and what the
  // governor's steps scale it by (the pyramid's levels and the wall file's quality floor).
  render::LodMode lod_mode = render::LodMode::kCluster;
  double level_tau_px = 0.5;
  int levels = 1;
  double quality_floor = 0.25;
  std::string stated_address;

  // Metrics (the registry owns them).
  net::MetricsRegistry metrics;
  net::Counter* m_frames = nullptr;
  net::Counter* m_skipped = nullptr;
  net::Counter* m_snapshots = nullptr;
  net::Counter* m_render_errors = nullptr;
  net::Counter* m_triangles = nullptr;
  net::Counter* m_clusters_drawn = nullptr;
  net::Counter* m_clusters_total = nullptr;
  net::Counter* m_bytes_sent = nullptr;
  net::Counter* m_fragments_sent = nullptr;
  net::Gauge* m_cull_ratio = nullptr;
  net::Gauge* m_tau = nullptr;
  net::Gauge* m_quality_step = nullptr;
  net::CounterFamily* m_no_snapshot = nullptr;
  net::CounterFamily* m_fragments_dropped = nullptr;
  net::CounterFamily* m_input_dropped = nullptr;
  net::Histogram* m_render_us = nullptr;
  net::Histogram* m_readback_us = nullptr;
  net::Histogram* m_encode_us = nullptr;
  net::Histogram* m_frame_us = nullptr;

  // Rendering: the context before the renderer, so that the renderer goes first.
  std::unique_ptr<render::GlContext> context;
  std::unique_ptr<render::PartitionRenderer> renderer;
  pixels::ViewportImage image;
  pixels::FragmentEncoder encoder;

  // Frames.
  std::deque<Pending> pending;
  uint64_t last_grant = 0;               // newest frame accepted from the master
  bool fresh_master = false;             // the master link just (re)connected
  v1::Snapshot last_snapshot;            // newest snapshot that arrived (default view before any)
  std::deque<uint64_t> stated_inflight;  // frames asked of stated, in order
  v1::QueryResponse response;            // parsed input, reused
  v1::StreamMessage scratch;             // parsed input, reused
  uint64_t frames_rendered = 0;
  uint64_t frames_without_snapshot = 0;
  uint64_t frames_skipped = 0;
  uint64_t last_frame = 0;
  uint64_t watchdog_seen = 0;
  core::RateLimitedLog problem_log{2.0, 10.0};

  // Loop registrations last, so that they go first on destruction.
  std::vector<Link> links;               // by compositor id; links[0] is the master
  bool all_compositors_reached = false;  // every link was connected at once, at least once
  std::unique_ptr<net::Reconnector> stated;
  net::Timer pump_timer;
  net::Timer hello_timer;  // a compositor that never comes up must not keep us from the master
  net::Timer housekeeping_timer;
  std::unique_ptr<net::SignalHandler> signals;
  std::unique_ptr<net::MetricsServer> metrics_server;
  std::unique_ptr<net::WatchdogPinger> watchdog;
};

// ---------------------------------------------------------------------------------------------
// Set-up

core::Status RenderDaemon::Impl::init() {
  auto loaded = core::loadWallFile(opt.wall_path);
  if (!loaded) return loaded.error();
  wall = std::move(*loaded);
  fingerprint = core::wallFingerprint(wall);
  bool known = false;
  for (const auto& r : wall.renderers()) known = known || r.id() == opt.id;
  if (!known) {
    return core::Error(fmt::format("{}: renderer {} is not in the wall file (ids 0..{})",
                                   opt.wall_path, opt.id, wall.renderers_size() - 1));
  }
  view_config.geometry = wall::geometryOf(wall);
  view_config.scales = wall::scalesOf(wall::levelSpecsOf(wall));
  view_config.border_band_px = static_cast<int>(wall.border_band_px());
  view_config.mode = opt.mode;
  lod_mode = opt.lod.value_or(wall.lod() == v1::LOD_EXACT ? render::LodMode::kExact
                                                          : render::LodMode::kCluster);
  quality_floor = wall.quality_floor();
  // Fullres is one level at scale 1 over the whole wall: the fovea's tau everywhere.
  levels = opt.mode == wall::ViewMode::kFullres ? 1 : static_cast<int>(view_config.scales.size());
  stated_address = opt.stated.empty() ? wall.stated().query() : opt.stated;
  if (stated_address.empty()) {
    return core::Error(
        fmt::format("{}: no stated query address (stated {{ query }} or --stated)", opt.wall_path));
  }

  m_frames = &metrics.counter("metawall_renderer_frames_total", "Frames rendered and sent");
  m_skipped = &metrics.counter("metawall_renderer_frames_skipped_total",
                               "Granted frames skipped: their deadline passed while a newer one "
                               "waited");
  m_snapshots = &metrics.counter("metawall_renderer_snapshots_total",
                                 "Frames drawn with their own snapshot from stated");
  m_render_errors =
      &metrics.counter("metawall_renderer_render_errors_total", "Frames whose rendering failed");
  m_triangles = &metrics.counter("metawall_renderer_triangles_drawn_total",
                                 "Triangles of the clusters drawn, summed over frames");
  m_clusters_drawn = &metrics.counter("metawall_renderer_clusters_drawn_total",
                                      "Clusters that passed culling, summed over frames");
  m_clusters_total = &metrics.counter("metawall_renderer_clusters_total",
                                      "Clusters tested for culling, summed over frames");
  m_tau = &metrics.gauge("metawall_renderer_tau_px",
                         "The LOD cut's error threshold of the last frame, pixels of this level");
  m_quality_step = &metrics.gauge("metawall_renderer_quality_step",
                                  "The governor's quality step of the last frame (0 = full)");
  m_cull_ratio = &metrics.gauge("metawall_renderer_cull_ratio",
                                "Share of the partition's clusters culled in the last frame");
  m_bytes_sent = &metrics.counter("metawall_renderer_bytes_sent_total",
                                  "Fragment bytes queued to compositors, length prefixes included");
  m_fragments_sent =
      &metrics.counter("metawall_renderer_fragments_sent_total", "Fragments queued to compositors");
  m_no_snapshot =
      &metrics.counterFamily("metawall_renderer_frames_without_snapshot_total",
                             "Frames drawn with the last known state, by reason", "reason");
  m_fragments_dropped = &metrics.counterFamily(
      "metawall_renderer_fragments_dropped_total",
      "Fragments not sent: compositor not connected or its stream backed up", "reason");
  m_input_dropped =
      &metrics.counterFamily("metawall_renderer_input_dropped_total",
                             "Messages from compositors or stated dropped, by reason", "reason");
  m_render_us = &metrics.histogram("metawall_renderer_render_us",
                                   "Culling, drawing and glFinish per frame, microseconds",
                                   net::Histogram::latencyBucketsUs());
  m_readback_us = &metrics.histogram("metawall_renderer_readback_us",
                                     "Colour and depth readback per frame, microseconds",
                                     net::Histogram::latencyBucketsUs());
  m_encode_us = &metrics.histogram("metawall_renderer_encode_us",
                                   "Cutting and encoding the fragments of a frame, microseconds",
                                   net::Histogram::latencyBucketsUs());
  m_frame_us =
      &metrics.histogram("metawall_renderer_grant_to_send_us",
                         "From a frame's grant to its fragments being queued, microseconds",
                         net::Histogram::latencyBucketsUs());
  metrics.gaugeFunction("metawall_renderer_connected_compositors", "Compositor streams up", [this] {
    double n = 0;
    for (const auto& l : links) n += l.stream && l.stream->isConnected() ? 1 : 0;
    return n;
  });
  metrics.gaugeFunction("metawall_renderer_stated_connected", "1 while stated's stream is up",
                        [this] { return stated && stated->isConnected() ? 1.0 : 0.0; });
  metrics.gaugeFunction("metawall_renderer_pending_grants", "Granted frames not drawn yet",
                        [this] { return static_cast<double>(pending.size()); });
  metrics.gaugeFunction("metawall_renderer_last_frame", "Newest frame sent",
                        [this] { return static_cast<double>(last_frame); });

  if (auto s = initData(); !s) return s;
  return initNetwork();
}

core::Status RenderDaemon::Impl::initData() {
  auto manifest = loadManifest(opt.dataset_dir);
  if (!manifest) return manifest.error();
  auto chosen = choosePartition(*manifest, opt.dataset_dir, wall, opt.id, opt.mode);
  if (!chosen) return chosen.error();
  choice = std::move(*chosen);
  view_config.bounds = choice.bounds;
  level = static_cast<int>(choice.entry.level());
  if (opt.mode == wall::ViewMode::kFullres) {
    level_tau_px = wall.fovea_tau_px();
  } else {
    const auto fractions =
        wall::lodFractions(view_config.geometry, wall::acuityOf(wall), wall::levelSpecsOf(wall));
    level_tau_px = wall::levelTausPx(fractions, view_config.scales, wall.fovea_tau_px())
                       .at(static_cast<size_t>(level));
  }

  auto file = mesh::PartitionFile::open(choice.path);
  if (!file) return file.error();
  if (auto s = checkAgainstManifest(*file, choice.entry, choice.path); !s) return s;

  auto ctx = render::GlContext::create(render::ContextOptions{opt.egl_device});
  if (!ctx) return ctx.error().context(fmt::format("GL context (--egl-device {})", opt.egl_device));
  context = std::move(*ctx);
  render::PartitionExpectation expect;
  expect.wall_fingerprint = fingerprint;
  expect.layout =
      opt.mode == wall::ViewMode::kFullres ? mesh::kLayoutFullres : mesh::kLayoutFoveated;
  expect.level = choice.entry.level();
  expect.renderer_id = opt.id;
  auto r = render::PartitionRenderer::create(*context, *file, expect);
  if (!r) return r.error().context(choice.path);
  renderer = std::move(*r);

  // One frame of the default view before READY: it proves the whole render path works (an error
  // here is a start-up error, not a silent renderer later), and it takes the first frame's costs
  // (shader compilation in the driver, framebuffer allocation: hundreds of milliseconds on
  // llvmpipe for a wall-sized fullres framebuffer) out of the first granted frame's deadline.
  const wall::FrameView view = wall::computeFrameView(view_config, wall::ViewInput{});
  const int64_t t0 = net::nowUs();
  auto warm =
      renderer->render(viewRequest(view, wall::levelView(view_config, view, level), 0), image);
  if (!warm) return warm.error().context(fmt::format("{}: first render", choice.path));
  MW_INFO("first render: {} of {} clusters, {} triangles, {:.1f} ms", warm->clusters_drawn,
          warm->clusters_total, warm->triangles_drawn,
          static_cast<double>(net::nowUs() - t0) / 1000.0);
  MW_INFO("renderer {} ({} mode, level {}, {} LOD{}): {} ({} triangles, {} clusters) on {}", opt.id,
          layoutName(opt.mode), level, lod_mode == render::LodMode::kCluster ? "cluster" : "exact",
          lod_mode == render::LodMode::kCluster ? fmt::format(" at tau {:.3f} px", level_tau_px)
                                                : std::string(),
          choice.path, renderer->triangleCount(), renderer->clusterCount(), context->description());
  return {};  // the file is unmapped here: the renderer holds its own copy
}

core::Status RenderDaemon::Impl::initNetwork() {
  std::string metrics_address = opt.metrics;
  if (metrics_address.empty()) {
    for (const auto& r : wall.renderers()) {
      if (r.id() == opt.id && r.metrics_port() != 0) {
        metrics_address = hostPort(r.host().empty() ? "127.0.0.1" : r.host(), r.metrics_port());
      }
    }
  }
  if (!metrics_address.empty()) {
    auto m = net::MetricsServer::start(loop, metrics, metrics_address);
    if (!m) return m.error().context("--metrics " + metrics_address);
    metrics_server = std::move(*m);
  }
  if (!opt.port_file.empty()) {
    if (auto s = writePortFile(opt.port_file, metrics_server ? metrics_server->localPort() : 0);
        !s) {
      return s.error().context("--port-file");
    }
  }

  const wall::WallGeometry& g = view_config.geometry;
  links.resize(static_cast<size_t>(wall.compositors_size()));
  for (const auto& c : wall.compositors()) {
    Link& link = links[c.id()];  // ids are 0..c-1, each once (validated)
    link.id = c.id();
    link.address = c.listen();
    for (const auto& t : c.tiles()) {
      link.tiles.push_back(g.tileRect(static_cast<int>(t.column()), static_cast<int>(t.row())));
    }
  }
  for (Link& link : links) {
    net::FramedCallbacks cb;
    Link* l = &link;
    cb.on_connected = [this, l] { onCompositorConnected(*l); };
    cb.on_message = [this, l](std::span<const std::byte> d) { onCompositorMessage(*l, d); };
    // The Reconnector logs the loss and the attempts; frames just go on without this stream.
    auto r = net::Reconnector::create(loop, link.address, std::move(cb));
    if (!r) return r.error().context(fmt::format("compositor {} {}", link.id, link.address));
    link.stream = std::move(*r);
  }
  {
    net::FramedCallbacks cb;
    cb.on_message = [this](std::span<const std::byte> d) { onStatedMessage(d); };
    cb.on_closed = [this](const std::string& reason) { onStatedClosed(reason); };
    auto r = net::Reconnector::create(loop, stated_address, std::move(cb));
    if (!r) return r.error().context("stated " + stated_address);
    stated = std::move(*r);
  }

  signals = std::make_unique<net::SignalHandler>(loop, std::initializer_list<int>{SIGINT, SIGTERM},
                                                 [this](int signo) {
                                                   MW_INFO("signal {}: stopping", signo);
                                                   net::notifyStopping();
                                                   loop.stop();
                                                 });
  housekeeping_timer.startPeriodic(std::chrono::seconds(1));
  watchdog = std::make_unique<net::WatchdogPinger>(loop, [this] { return watchdogProgress(); });
  MW_INFO("renderer {} of wall '{}': {} compositor(s), stated at {}{}", opt.id, wall.name(),
          links.size(), stated_address,
          metrics_server ? fmt::format(", /metrics on port {}", metrics_server->localPort()) : "");
  net::notifyReady();
  return {};
}

// ---------------------------------------------------------------------------------------------
// Streams

void RenderDaemon::Impl::onCompositorConnected(Link& link) {
  if (link.id == 0) {
    // The master sends the grants still in flight after our Hello; anything older is gone.
    fresh_master = true;
    pending.clear();
  }
  if (all_compositors_reached) {
    sayHello(link);
    return;
  }
  // At start-up the master hears from us only once every compositor can take our fragments:
  // it grants frame 1 when every renderer said Hello to it, and a frame granted before we reach
  // some compositor would be degraded there for no reason. Later (a compositor or the master
  // restarted) every Hello goes at once, or a dead compositor would stop the wall.
  if (link.id != 0) sayHello(link);
  if (link.id == 0) hello_timer.start(kHelloWait);
  if (std::all_of(links.begin(), links.end(),
                  [](const Link& l) { return l.stream && l.stream->isConnected(); })) {
    all_compositors_reached = true;
    hello_timer.stop();
    sayHello(links[0]);
  }
}

void RenderDaemon::Impl::helloMasterAnyway() {
  if (all_compositors_reached) return;
  std::vector<uint32_t> missing;
  for (const Link& l : links) {
    if (!l.stream->isConnected()) missing.push_back(l.id);
  }
  MW_WARN("compositors [{}] still unreachable after {} s: joining the master without them",
          fmt::join(missing, ","), std::chrono::duration<double>(kHelloWait).count());
  all_compositors_reached = true;
  if (links[0].stream->isConnected()) sayHello(links[0]);
}

void RenderDaemon::Impl::sayHello(Link& link) {
  v1::StreamMessage m;
  auto* hello = m.mutable_hello();
  hello->set_role(v1::Hello::RENDERER);
  hello->set_id(opt.id);
  hello->set_wall_fingerprint(fingerprint);
  hello->set_version(kProtocolVersion);
  // A restarted master numbers its grants after this, so frame numbers never repeat.
  hello->set_last_frame(std::max(last_grant, last_frame));
  link.stream->send(m);
  MW_DEBUG("said Hello to compositor {} at {}", link.id, link.address);
}

void RenderDaemon::Impl::onCompositorMessage(Link& link, std::span<const std::byte> data) {
  if (!scratch.ParseFromArray(data.data(), static_cast<int>(data.size()))) {
    m_input_dropped->with("compositor_unparseable").inc();
    problem_log.log(core::LogLevel::kWarn,
                    fmt::format("compositor {}: unparseable message dropped", link.id));
    return;
  }
  if (link.id == 0 && scratch.has_grant()) {
    onGrant(scratch.grant());
    return;
  }
  m_input_dropped->with("compositor_protocol").inc();
  problem_log.log(core::LogLevel::kWarn,
                  fmt::format("compositor {}: unexpected message dropped (only the master "
                              "sends Grants to renderers)",
                              link.id));
}

void RenderDaemon::Impl::onGrant(const v1::Grant& grant) {
  const uint64_t frame = grant.frame();
  if (frame == 0) {
    m_input_dropped->with("grant_frame_0").inc();
    return;
  }
  if (fresh_master) {
    // A master that restarted numbers on after the peers' Hello.last_frame (from 1 if it heard
    // of none); one that only lost our stream resends its outstanding grants. Either way its
    // first grant now is where we stand.
    fresh_master = false;
  } else if (frame <= last_grant) {
    m_input_dropped->with("grant_repeated").inc();
    return;
  }
  last_grant = frame;
  Pending& p = pending.emplace_back();
  p.frame = frame;
  p.deadline_us = grant.deadline_us();
  p.quality_step = grant.quality_step();
  p.granted_us = net::nowUs();
  requestSnapshot(p);
  pump_timer.start(microseconds(0));
}

void RenderDaemon::Impl::requestSnapshot(Pending& p) {
  if (!stated->isConnected()) {
    p.snap = Pending::Snap::kNone;
    p.snap_problem = "stated_unreachable";
    return;
  }
  v1::QueryRequest request;
  request.set_snapshot_frame(p.frame);
  if (!stated->send(request)) {
    p.snap = Pending::Snap::kNone;
    p.snap_problem = "stated_unreachable";
    return;
  }
  stated_inflight.push_back(p.frame);
}

RenderDaemon::Impl::Pending* RenderDaemon::Impl::findPending(uint64_t frame) {
  for (auto& p : pending) {
    if (p.frame == frame) return &p;
  }
  return nullptr;
}

void RenderDaemon::Impl::onStatedMessage(std::span<const std::byte> data) {
  if (stated_inflight.empty()) {
    m_input_dropped->with("stated_unexpected").inc();
    problem_log.log(core::LogLevel::kWarn, "stated: a response nobody asked for, dropped");
    return;
  }
  // stated answers in request order: the response is for the oldest frame asked.
  const uint64_t frame = stated_inflight.front();
  stated_inflight.pop_front();
  Pending* p = findPending(frame);
  if (!response.ParseFromArray(data.data(), static_cast<int>(data.size()))) {
    m_input_dropped->with("stated_unparseable").inc();
    if (p != nullptr && p->snap == Pending::Snap::kWaiting) {
      p->snap = Pending::Snap::kNone;
      p->snap_problem = "stated_unparseable";
    }
  } else if (response.has_snapshot()) {
    // A late answer (the frame was drawn or skipped already) still updates the last known state.
    if (response.snapshot().frame() >= last_snapshot.frame()) last_snapshot = response.snapshot();
    if (p != nullptr && p->snap == Pending::Snap::kWaiting) {
      p->snapshot = response.snapshot();
      p->snap = Pending::Snap::kHave;
    }
  } else if (p != nullptr && p->snap == Pending::Snap::kWaiting) {
    p->snap = Pending::Snap::kNone;
    p->snap_problem = "stated_refused";
    problem_log.log(core::LogLevel::kWarn,
                    fmt::format("stated refused snapshot {}: {}", frame,
                                response.has_error() ? response.error() : "no snapshot"));
  }
  pump_timer.start(microseconds(0));
}

void RenderDaemon::Impl::onStatedClosed(const std::string& reason) {
  // The Reconnector logs the loss; the frames asked of this stream will get no answer.
  MW_DEBUG("stated stream closed ({}): {} request(s) unanswered", reason, stated_inflight.size());
  for (uint64_t frame : stated_inflight) {
    if (Pending* p = findPending(frame); p != nullptr && p->snap == Pending::Snap::kWaiting) {
      p->snap = Pending::Snap::kNone;
      p->snap_problem = "stated_unreachable";
    }
  }
  stated_inflight.clear();
  pump_timer.start(microseconds(0));
}

// ---------------------------------------------------------------------------------------------
// Frames

// Draws the oldest granted frame once its snapshot is settled, one frame per loop pass, so that
// grants and snapshots that arrive meanwhile are read between frames.
void RenderDaemon::Impl::pump() {
  while (!pending.empty()) {
    Pending& p = pending.front();
    if (p.snap == Pending::Snap::kWaiting) {
      const int64_t waited = net::nowUs() - p.granted_us;
      const int64_t limit = int64_t{opt.snapshot_timeout_ms} * 1000;
      if (waited < limit) {
        pump_timer.start(microseconds(limit - waited));
        return;
      }
      p.snap = Pending::Snap::kNone;
      p.snap_problem = "stated_timeout";
    }
    if (pending.size() > 1 && p.deadline_us != 0 && net::wallClockUs() > p.deadline_us) {
      // Too late to count, and a newer frame waits: catch up rather than fall further behind.
      ++frames_skipped;
      m_skipped->inc();
      problem_log.log(core::LogLevel::kWarn,
                      fmt::format("frame {} skipped: its deadline passed", p.frame));
      pending.pop_front();
      continue;
    }
    renderFrame(p);
    pending.pop_front();
    if (!pending.empty()) pump_timer.start(microseconds(0));
    return;
  }
}

render::ViewRequest RenderDaemon::Impl::viewRequest(const wall::FrameView& view,
                                                    const wall::LevelView& lv,
                                                    uint32_t quality_step) const {
  render::ViewRequest request;
  request.width = lv.width;
  request.height = lv.height;
  request.placement = pixels::ViewportPlacement{lv.viewport_px.x, lv.viewport_px.y, lv.scale};
  request.frustum = lv.frustum;
  request.plane_frustum = lv.plane_frustum;
  request.plane_width = lv.plane_width;
  request.plane_height = lv.plane_height;
  request.model_view = view.model_view;
  request.higher_level_px = lv.higher_level_px;
  request.higher_scale = lv.higher_scale;
  request.border_band_px = lv.border_band_px;
  request.own_border_band_px = lv.own_border_band_px;
  request.wall_px = lv.wall_px;
  request.colour = opt.colour;
  request.renderer_id = opt.id;
  request.cull = opt.cull;
  request.lod = lod_mode;
  request.tau_px = level_tau_px * wall::tauMultiplier(quality_step, level, levels, quality_floor);
  return request;
}

void RenderDaemon::Impl::renderFrame(Pending& p) {
  if (p.snap == Pending::Snap::kHave) {
    m_snapshots->inc();
    if (p.snapshot.frame() >= last_snapshot.frame()) last_snapshot = p.snapshot;
  } else {
    ++frames_without_snapshot;
    m_no_snapshot->with(p.snap_problem).inc();
    problem_log.log(core::LogLevel::kWarn,
                    fmt::format("frame {}: no snapshot ({}); drawing with the last known state "
                                "(frame {})",
                                p.frame, p.snap_problem, last_snapshot.frame()));
  }
  const v1::Snapshot& snapshot = p.snap == Pending::Snap::kHave ? p.snapshot : last_snapshot;
  const wall::ViewInput input = wall::viewInputOf(snapshot);
  const wall::FrameView view = wall::computeFrameView(view_config, input);
  const wall::LevelView lv = wall::levelView(view_config, view, level);

  const render::ViewRequest request = viewRequest(view, lv, p.quality_step);

  const int64_t cpu0 = processCpuUs();
  const int64_t t0 = net::nowUs();
  auto stats = renderer->render(request, image);
  const int64_t render_us = net::nowUs() - t0;
  if (!stats) {
    m_render_errors->inc();
    problem_log.log(core::LogLevel::kError, fmt::format("frame {}: rendering failed: {}", p.frame,
                                                        stats.error().message()));
    return;
  }
  m_render_us->observe(stats->render_ms * 1000.0);
  m_readback_us->observe(stats->readback_ms * 1000.0);
  m_triangles->inc(stats->triangles_drawn);
  m_tau->set(request.tau_px);
  m_quality_step->set(p.quality_step);
  m_clusters_drawn->inc(stats->clusters_drawn);
  m_clusters_total->inc(stats->clusters_total);
  m_cull_ratio->set(stats->clusters_total == 0
                        ? 0.0
                        : 1.0 - static_cast<double>(stats->clusters_drawn) /
                                    static_cast<double>(stats->clusters_total));

  const int64_t t1 = net::nowUs();
  for (Link& link : links) {
    auto* f = link.out.mutable_fragment();
    // Nothing drawn: every pixel is vacant, and the encoder need not scan them to know.
    encoder.encode(image, request.placement, link.tiles, *f, stats->triangles_drawn == 0);
    f->set_frame(p.frame);
    f->set_renderer_id(opt.id);
    f->set_level(static_cast<uint32_t>(level));
    f->set_render_us(static_cast<uint32_t>(std::clamp<int64_t>(render_us, 0, UINT32_MAX)));
    f->set_triangles_drawn(stats->triangles_drawn);
    f->set_band_triangles(stats->band_triangles);
    f->set_cluster_lod(request.lod == render::LodMode::kCluster);
    f->set_tau_px(static_cast<float>(request.tau_px));
    f->set_quality_step(p.quality_step);
    f->set_gaze_x_px(static_cast<float>(view.gaze_x_px));
    f->set_gaze_y_px(static_cast<float>(view.gaze_y_px));
    f->set_gaze_arrival_time_us(input.arrival_time_us);
  }
  // The frame's CPU time (all threads: llvmpipe's too), what it would cost a node of its own.
  const auto cpu_us =
      static_cast<uint32_t>(std::clamp<int64_t>(processCpuUs() - cpu0, 0, UINT32_MAX));
  for (Link& link : links) {
    link.out.mutable_fragment()->set_cpu_us(cpu_us);
    net::FramedConnection* conn = link.stream->connection();
    if (conn == nullptr) {
      m_fragments_dropped->with("not_connected").inc();
      continue;
    }
    if (conn->aboveHighWater()) {
      // Queueing behind older frames would only make this one late too.
      m_fragments_dropped->with("backpressure").inc();
      continue;
    }
    const size_t bytes = link.out.ByteSizeLong() + net::kFrameHeaderBytes;
    if (conn->send(link.out)) {
      m_fragments_sent->inc();
      m_bytes_sent->inc(bytes);
    } else {
      m_fragments_dropped->with("send_failed").inc();
    }
  }
  const int64_t t2 = net::nowUs();
  m_encode_us->observe(static_cast<double>(t2 - t1));
  m_frame_us->observe(static_cast<double>(t2 - p.granted_us));
  ++frames_rendered;
  m_frames->inc();
  last_frame = p.frame;
  MW_DEBUG("frame {}: {} triangles, render {} us, encode {} us", p.frame, stats->triangles_drawn,
           render_us, t2 - t1);
}

// ---------------------------------------------------------------------------------------------
// Life cycle

void RenderDaemon::Impl::housekeeping() {
  size_t up = 0;
  for (const auto& l : links) up += l.stream->isConnected() ? 1 : 0;
  net::notifyStatus(fmt::format(
      "frames {} (without snapshot {}, skipped {}), last {}, compositors {}/{}, stated {}",
      frames_rendered, frames_without_snapshot, frames_skipped, last_frame, up, links.size(),
      stated->isConnected() ? "connected" : "not connected"));
}

// Pings while frames are drawn, and while there is nothing to draw (waiting for grants). A frame
// that stays granted but is never drawn stops the pings.
bool RenderDaemon::Impl::watchdogProgress() {
  const bool moved = frames_rendered + frames_skipped != watchdog_seen;
  watchdog_seen = frames_rendered + frames_skipped;
  return moved || pending.empty();
}

// ---------------------------------------------------------------------------------------------

RenderDaemon::RenderDaemon(std::unique_ptr<Impl> impl) : impl_(std::move(impl)) {}
RenderDaemon::~RenderDaemon() = default;

core::Result<std::unique_ptr<RenderDaemon>> RenderDaemon::create(net::EventLoop& loop,
                                                                 RenderDaemonOptions options) {
  auto impl = std::make_unique<Impl>(loop, std::move(options));
  if (auto s = impl->init(); !s) return s.error();
  return std::unique_ptr<RenderDaemon>(new RenderDaemon(std::move(impl)));
}

void RenderDaemon::run() {
  impl_->loop.run();
  MW_INFO("done: {} frames rendered ({} without a snapshot, {} skipped)", impl_->frames_rendered,
          impl_->frames_without_snapshot, impl_->frames_skipped);
}

}  // namespace metawall::renderd

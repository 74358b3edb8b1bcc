// RenderDaemon's wiring (render_daemon.h): set-up, the loop's callbacks and the frame's render
// step. The policies live in parts of their own: grant_queue.h (which granted frame to draw, skip
// or wait for), snapshot_fetcher.h (stated's snapshot of each frame), hello_gate.h (when the
// master hears our Hello), compositor_session.h (each compositor stream's handshake and what its
// messages mean) and fragment_sender.h (the fragments and their backpressure).
#include "render_daemon.h"

#include <algorithm>
#include <chrono>
#include <ctime>
#include <optional>
#include <span>
#include <utility>
#include <vector>

#include <fmt/format.h>

#include "compositor_session.h"
#include "fragment_sender.h"
#include "grant_queue.h"
#include "hello_gate.h"
#include "metawall/auth/stream_key.h"
#include "metawall/core/host_port.h"
#include "metawall/core/log.h"
#include "metawall/daemon/daemon_shell.h"
#include "metawall/dataset/dataset.h"
#include "metawall/mesh/partition_file.h"
#include "metawall/mesh/partition_merge.h"
#include "metawall/net/framed_stream.h"
#include "metawall/net/metrics.h"
#include "metawall/net/systemd.h"
#include "metawall/pacing/frame_pacing.h"
#include "metawall/pixels/fragment_codec.h"
#include "metawall/pixels/image.h"
#include "metawall/render/gl_context.h"
#include "metawall/v1/snapshot.pb.h"
#include "metawall/v1/stream.pb.h"
#include "metawall/wall/from_wall_file.h"
#include "metawall/wall/lod_governor.h"
#include "metawall/wall/lod_tau.h"
#include "metawall/wall/viewers.h"
#include "metawall/wall/wall_file.h"
#include "snapshot_fetcher.h"

namespace metawall::renderd {
namespace {

// Added to dataset::choosePartition's refusal of another node's data set (kOtherNode): how the
// right one is made, in metawall-prep's options, which the library does not name.
constexpr char kPrepNodeHint[] = " (metawall-prep --node HOST writes a node's data set)";

using std::chrono::microseconds;

// CPU time of the whole process (every thread), microseconds.
int64_t processCpuUs() {
  timespec ts{};
  clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &ts);
  return int64_t{ts.tv_sec} * 1'000'000 + ts.tv_nsec / 1000;
}

// Every level's tau at full quality, in its own pixels, for a viewer `viewer_distance_m` from the
// wall: the acuity model's angles, and with them the levels' LOD fractions, follow the distance.
std::vector<double> levelTausAt(const v1::WallFile& wall, wall::WallGeometry geometry,
                                std::span<const int> scales, wall::ViewMode mode,
                                double viewer_distance_m) {
  if (mode == wall::ViewMode::kFullres) return {wall.fovea_tau_px()};
  geometry.viewer_distance_m = viewer_distance_m;
  const auto fractions =
      wall::lodFractions(geometry, wall::acuityOf(wall), wall::levelSpecsOf(wall));
  return wall::levelTausPx(fractions, scales, wall.fovea_tau_px());
}

// The work probes of several viewers' split (wall::ModelWork): about kWorkProbes of the level's
// depth-0 clusters, evenly over the deal order (Morton order: spread over the model), each with
// the triangles of the clusters it stands for.
std::vector<wall::ModelWork::Probe> workProbes(const mesh::PartitionView& level0) {
  constexpr size_t kWorkProbes = 2048;
  size_t depth0 = 0;
  for (const auto& c : level0.clusters) depth0 += c.depth == 0 ? 1 : 0;
  const size_t stride = std::max<size_t>(1, depth0 / kWorkProbes);
  std::vector<wall::ModelWork::Probe> probes;
  size_t i = 0;
  for (const auto& c : level0.clusters) {
    if (c.depth != 0 || i++ % stride != 0) continue;
    probes.push_back({glm::dvec3(c.sphere_center),
                      static_cast<double>(c.triangle_count) * static_cast<double>(stride)});
  }
  return probes;
}

}  // namespace

struct RenderDaemon::Impl {
  Impl(net::EventLoop& event_loop, RenderDaemonOptions options)
      : loop(event_loop),
        opt(std::move(options)),
        grants(int64_t{opt.snapshot_timeout_ms} * 1000),
        pump_timer(loop, [this] { pump(); }),
        hello_timer(loop, [this] { helloMasterAnyway(); }),
        housekeeping_timer(loop, [this] { housekeeping(); }) {}

  core::Status init();
  core::Status initData();
  core::Status initNetwork();

  void onCompositorConnected(CompositorLink& link);
  void onCompositorClosed(CompositorLink& link);
  void sayHello(CompositorLink& link);
  void helloMasterAnyway();
  // The master's stream is up and every other compositor proved itself (HelloGate's all_ready).
  bool allReady() const;
  // Does what the gate says: the kHelloWait timer, and the Hellos on streams that are up.
  void follow(const HelloGate::Action& action);
  void onCompositorMessage(CompositorLink& link, std::span<const std::byte> data);
  void dropCompositorStream(CompositorLink& link, std::string_view why);
  void onGrant(const v1::Grant& grant);
  void requestSnapshot(GrantedFrame& f);
  void onSnapshotAnswer(const SnapshotFetcher::Answer& answer);
  void pump();
  void renderFrame(GrantedFrame& f);
  render::ViewRequest viewRequest(const wall::FrameView& view, const wall::LevelView& lv,
                                  double tau_px, uint32_t quality_step) const;
  core::Status initViewers(const v1::DatasetManifest& manifest);
  // Several viewers: what this renderer draws of the frame (its viewer's level, its share).
  struct Share {
    int level = 0;
    uint32_t viewer = 0;
    render::PartitionRenderer* renderer = nullptr;  // null: this renderer has nothing to draw
    std::vector<render::StencilExclusion> exclusions;
    std::vector<wall::Rect> clips;  // the winners' interiors, for the compositors
    uint32_t deal_rank = 0, deal_count = 1;
  };
  Share viewerShare(const v1::Snapshot& snapshot, wall::ViewInput& input,
                    std::vector<v1::FrameViewer>& viewers_out);
  void housekeeping();
  bool watchdogProgress();

  net::EventLoop& loop;
  RenderDaemonOptions opt;

  // The wall, the data set and what this renderer draws.
  v1::WallFile wall;
  uint64_t fingerprint = 0;
  // The wall's stream key, proved on every compositor stream (set before the sessions exist).
  std::optional<auth::StreamKey> key;
  wall::FrameViewConfig view_config;
  int level = 0;
  dataset::PartitionChoice choice;
  // The LOD cut: the mode, this level's tau at full quality (its own pixels), and what the
  // governor's steps scale it by (the pyramid's levels and the wall file's quality floor).
  render::LodMode lod_mode = render::LodMode::kCluster;
  double level_tau_px = 0.5;
  // Every level's tau for the viewer's distance of the latest frame (a head tracker's), kept
  // while it stays the same.
  double tau_distance_m = 0;
  std::vector<double> taus_at_distance_px;
  int levels = 1;
  // Several viewers (wall.max_viewers above 1, foveated): each level's partitions merged in deal
  // order, one renderer per level (level_renderers[k]), dealt at every frame by the split of
  // the renderers between the viewers' pyramids (wall/viewers.h), with the planner's LOD
  // fractions at the wall's viewing distance.
  int max_viewers = 1;
  std::vector<std::unique_ptr<render::PartitionRenderer>> level_renderers;
  std::vector<double> split_fractions;
  // The work of each frame's viewports, from a sample of level 0's clusters: the renderers go
  // where the model is, not where the gaze merely is.
  std::optional<wall::ModelWork> model_work;
  double quality_floor = 0.25;
  double max_triangles_per_px = 1.0;  // the wall file's triangle budget
  std::string stated_address;

  // Metrics (the registry owns them).
  net::MetricsRegistry metrics;
  net::Counter* m_frames = nullptr;
  net::Counter* m_skipped = nullptr;
  net::Counter* m_snapshots = nullptr;
  net::Counter* m_render_errors = nullptr;
  net::Counter* m_triangles = nullptr;
  net::Counter* m_clusters_drawn = nullptr;
  net::Counter* m_clusters_tested = nullptr;
  net::Counter* m_bytes_sent = nullptr;
  net::Counter* m_fragments_sent = nullptr;
  net::Gauge* m_cull_ratio = nullptr;
  net::Gauge* m_tau = nullptr;
  net::Gauge* m_quality_step = nullptr;
  net::CounterFamily* m_no_snapshot = nullptr;
  net::CounterFamily* m_fragments_dropped = nullptr;
  net::CounterFamily* m_input_dropped = nullptr;
  net::CounterFamily* m_auth_failures = nullptr;
  net::CounterFamily* m_streams_closed = nullptr;
  // Durations in seconds (Prometheus' base unit).
  net::Histogram* m_render_seconds = nullptr;
  net::Histogram* m_readback_seconds = nullptr;
  net::Histogram* m_encode_seconds = nullptr;
  net::Histogram* m_frame_seconds = nullptr;

  // Rendering: the context before the renderer, so that the renderer goes first.
  std::unique_ptr<render::GlContext> context;
  std::unique_ptr<render::PartitionRenderer> renderer;
  pixels::ViewportImage image;
  std::optional<FragmentSender> sender;  // made once its counters are registered

  // Frames.
  GrantQueue grants;
  HelloGate hello_gate;
  v1::StreamMessage scratch;  // parsed input, reused
  uint64_t frames_rendered = 0;
  uint64_t frames_without_snapshot = 0;
  uint64_t frames_skipped = 0;
  uint64_t last_frame = 0;
  uint64_t watchdog_seen = 0;
  core::RateLimitedLog problem_log{2.0, 10.0};

  // Each compositor stream's handshake, by compositor id, beside its link.
  std::vector<CompositorSession> sessions;

  // Loop registrations last, so that they go first on destruction.
  std::vector<CompositorLink> links;  // by compositor id; links[0] is the master
  std::unique_ptr<SnapshotFetcher> stated;
  net::Timer pump_timer;
  net::Timer hello_timer;  // a compositor that never comes up must not keep us from the master
  net::Timer housekeeping_timer;
  daemon::DaemonShell shell{loop};
};

// ---------------------------------------------------------------------------------------------
// Set-up

core::Status RenderDaemon::Impl::init() {
  auto loaded = wall::loadWallFile(opt.wall_path);
  if (!loaded) return loaded.error();
  wall = std::move(*loaded);
  fingerprint = wall::wallFingerprint(wall);
  bool known = false;
  for (const auto& r : wall.renderers()) known = known || r.id() == opt.id;
  if (!known) {
    return core::Error(fmt::format("{}: renderer {} is not in the wall file (ids 0..{})",
                                   opt.wall_path, opt.id, wall.renderers_size() - 1));
  }
  // Before the slow part of the set-up (the data set, the GL context): a renderer that could
  // never join its wall should say so at once.
  auto loaded_key =
      auth::loadRequiredStreamKey(opt.stream_key, "metawall-renderd", "--stream-key FILE");
  if (!loaded_key) return loaded_key.error();
  key.emplace(std::move(*loaded_key));
  view_config.geometry = wall::geometryOf(wall);
  view_config.scales = wall::scalesOf(wall::levelSpecsOf(wall));
  view_config.border_band_px = static_cast<int>(wall.border_band_px());
  view_config.mode = opt.mode;
  lod_mode = opt.lod.value_or(wall.lod() == v1::LOD_EXACT ? render::LodMode::kExact
                                                          : render::LodMode::kCluster);
  quality_floor = wall.quality_floor();
  max_triangles_per_px = wall.max_triangles_per_px();
  // Fullres is one level at scale 1 over the whole wall: the fovea's tau everywhere.
  levels = opt.mode == wall::ViewMode::kFullres ? 1 : static_cast<int>(view_config.scales.size());
  stated_address = opt.stated.empty() ? wall.stated().query() : opt.stated;
  if (stated_address.empty()) {
    return core::Error(
        fmt::format("{}: no stated query address (stated {{ query }} or --stated)", opt.wall_path));
  }

  m_frames =
      &metrics.counter("metawall_renderer_frames_rendered_total", "Frames rendered and sent");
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
  m_clusters_tested = &metrics.counter("metawall_renderer_clusters_tested_total",
                                       "Clusters tested for culling, summed over frames");
  m_tau = &metrics.gauge("metawall_renderer_tau_pixels",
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
  // bad_server: a compositor or stated that could not prove the wall's stream key; refused: a
  // compositor or stated refused us.
  m_auth_failures = &net::shared_metrics::authFailures(metrics);
  // The links' own ends, "compositor_<reason>" and "stated_<reason>" (net::closeReasonName).
  m_streams_closed = &net::shared_metrics::streamsClosed(metrics);
  m_render_seconds = &metrics.histogram("metawall_renderer_render_seconds",
                                        "Culling, drawing and glFinish per frame, seconds",
                                        net::Histogram::latencyBucketsSeconds());
  m_readback_seconds = &metrics.histogram("metawall_renderer_readback_seconds",
                                          "Colour and depth readback per frame, seconds",
                                          net::Histogram::latencyBucketsSeconds());
  m_encode_seconds = &metrics.histogram("metawall_renderer_encode_seconds",
                                        "Cutting and encoding the fragments of a frame, seconds",
                                        net::Histogram::latencyBucketsSeconds());
  m_frame_seconds =
      &metrics.histogram("metawall_renderer_grant_to_send_seconds",
                         "From a frame's grant to its fragments being queued, seconds",
                         net::Histogram::latencyBucketsSeconds());
  metrics.gaugeFunction("metawall_renderer_connected_compositors",
                        "Compositor streams up (connected, handshake done)", [this] {
                          double n = 0;
                          for (const auto& l : links) n += l.up ? 1 : 0;
                          return n;
                        });
  metrics.gaugeFunction("metawall_renderer_stated_connected", "1 while stated's stream is up",
                        [this] { return stated && stated->isConnected() ? 1.0 : 0.0; });
  metrics.gaugeFunction("metawall_renderer_pending_grants", "Granted frames not drawn yet",
                        [this] { return static_cast<double>(grants.size()); });
  metrics.gaugeFunction("metawall_renderer_last_sent_frame", "Newest frame sent",
                        [this] { return static_cast<double>(last_frame); });
  sender.emplace(*m_fragments_sent, *m_bytes_sent, *m_fragments_dropped);

  if (auto s = initData(); !s) return s;
  return initNetwork();
}

core::Status RenderDaemon::Impl::initData() {
  auto manifest = dataset::loadManifest(opt.dataset_dir);
  if (!manifest) return manifest.error();
  dataset::PartitionRefusal why{};
  auto chosen = dataset::choosePartition(*manifest, opt.dataset_dir, wall, opt.id, opt.mode, &why);
  if (!chosen) {
    // Another node's data set: how to make the right one is metawall-prep's option (the same
    // words as metawall-launch's check, launch::checkDataset).
    if (why == dataset::PartitionRefusal::kOtherNode) {
      return core::Error(chosen.error().message() + kPrepNodeHint);
    }
    return chosen.error();
  }
  choice = std::move(*chosen);
  view_config.bounds = choice.bounds;
  level = static_cast<int>(choice.entry.level());
  tau_distance_m = view_config.geometry.viewer_distance_m;
  taus_at_distance_px =
      levelTausAt(wall, view_config.geometry, view_config.scales, opt.mode, tau_distance_m);
  level_tau_px = taus_at_distance_px.at(static_cast<size_t>(level));

  auto file = mesh::PartitionFile::open(choice.path);
  if (!file) return file.error();
  if (auto s = dataset::checkAgainstManifest(*file, choice.entry, choice.path); !s) return s;

  auto ctx = render::GlContext::create(render::ContextOptions{opt.egl_device});
  if (!ctx) {
    // "gpu" fails only where no GPU is; the library does not know the option that says otherwise.
    const std::string hint =
        opt.egl_device == "gpu" ? "; use --egl-device auto to accept software rendering" : "";
    return core::Error(ctx.error().message() + hint)
        .context(fmt::format("GL context (--egl-device {})", opt.egl_device));
  }
  context = std::move(*ctx);
  MW_INFO("GL context: {}", context->summary());
  if (context->info().software && opt.egl_device == "auto") {
    // A wall node drawing on the CPU is a frame-rate problem nobody sees in the log otherwise:
    // the GPU's driver is missing from the EGL vendor list, or the unit may not open its nodes.
    const auto nodes = render::gpuDeviceNodes();
    if (!nodes.empty()) {
      MW_WARN(
          "--egl-device auto fell back to Mesa's software renderer although this machine has "
          "GPU device nodes ({}): check the GPU's EGL driver and the unit's DeviceAllow=; "
          "--egl-device gpu refuses to start instead",
          fmt::join(nodes, ", "));
    }
  }
  // Several viewers: every level merged, this renderer's own partition among them.
  max_viewers = opt.mode == wall::ViewMode::kFoveated ? static_cast<int>(wall.max_viewers()) : 1;
  if (max_viewers > 1) {
    if (auto s = initViewers(*manifest); !s) return s;
  } else {
    render::PartitionExpectation expect;
    expect.wall_fingerprint = fingerprint;
    expect.layout = dataset::partitionLayout(opt.mode);
    expect.level = choice.entry.level();
    expect.renderer_id = opt.id;
    auto r = render::PartitionRenderer::create(*context, *file, expect);
    if (!r) return r.error().context(choice.path);
    renderer = std::move(*r);
  }
  render::PartitionRenderer& first =
      max_viewers > 1 ? *level_renderers.at(static_cast<size_t>(level)) : *renderer;

  // One frame of the default view before READY: it proves the whole render path works (an error
  // here is a start-up error, not a silent renderer later), and it takes the first frame's costs
  // (shader compilation in the driver, framebuffer allocation: hundreds of milliseconds on
  // llvmpipe for a wall-sized fullres framebuffer) out of the first granted frame's deadline.
  const wall::FrameView view = wall::computeFrameView(view_config, wall::ViewInput{});
  const int64_t t0 = net::nowUs();
  auto warm = first.render(
      viewRequest(view, wall::levelView(view_config, view, level), level_tau_px, 0), image);
  if (!warm) return warm.error().context(fmt::format("{}: first render", choice.path));
  MW_INFO("first render: {} of {} clusters, {} triangles, {:.1f} ms", warm->clusters_drawn,
          warm->clusters_total, warm->triangles_drawn,
          static_cast<double>(net::nowUs() - t0) / 1000.0);
  MW_INFO("renderer {} ({} mode, level {}, {} LOD{}): {} ({} triangles, {} clusters) on {}", opt.id,
          wall::viewModeName(opt.mode), level,
          lod_mode == render::LodMode::kCluster ? "cluster" : "exact",
          lod_mode == render::LodMode::kCluster ? fmt::format(" at tau {:.3f} px", level_tau_px)
                                                : std::string(),
          choice.path, first.triangleCount(), first.clusterCount(), context->description());
  return {};  // the file is unmapped here: the renderer holds its own copy
}

core::Status RenderDaemon::Impl::initNetwork() {
  std::string metrics_address = opt.metrics;
  if (metrics_address.empty()) {
    for (const auto& r : wall.renderers()) {
      if (r.id() == opt.id && r.metrics_port() != 0) {
        metrics_address = core::formatHostPort(r.host().empty() ? "127.0.0.1" : r.host(),
                                               static_cast<uint16_t>(r.metrics_port()));
      }
    }
  }
  daemon::registerBuildInfo(metrics);
  if (auto s = shell.serveMetrics(metrics, metrics_address); !s) return s;
  daemon::PortFile ports;
  ports.add("metrics", std::to_string(shell.metricsPort()));
  if (auto s = shell.writePortFile(opt.port_file, ports); !s) return s;

  const wall::WallGeometry& g = view_config.geometry;
  links.resize(static_cast<size_t>(wall.compositors_size()));
  sessions.reserve(links.size());
  for (uint32_t id = 0; id < links.size(); ++id)
    sessions.emplace_back(*key, opt.id, id, fingerprint);
  for (const auto& c : wall.compositors()) {
    CompositorLink& link = links[c.id()];  // ids are 0..c-1, each once (validated)
    link.id = c.id();
    link.address = c.listen();
    for (const auto& t : c.tiles()) {
      link.tiles.push_back(g.tileRect(static_cast<int>(t.column()), static_cast<int>(t.row())));
    }
  }
  for (CompositorLink& link : links) {
    net::FramedCallbacks cb;
    CompositorLink* l = &link;
    cb.on_connected = [this, l] { onCompositorConnected(*l); };
    cb.on_closed = [this, l](const net::StreamClosed& closed) {
      m_streams_closed->with(fmt::format("compositor_{}", net::closeReasonName(closed.reason)))
          .inc();
      onCompositorClosed(*l);
    };
    cb.on_message = [this, l](std::span<const std::byte> d) { onCompositorMessage(*l, d); };
    // A Refused is written to the socket as it is sent, so that closing the stream right after
    // it does not drop it (the stream's output is empty during the handshake: nothing but the
    // Hello went out, and the compositor answered that). Fragments are queued as before.
    net::ReconnectOptions options;
    options.framed.write_at_once = true;
    // The Reconnector logs the loss and the attempts; frames just go on without this stream.
    auto r = net::Reconnector::create(loop, link.address, std::move(cb), options);
    if (!r) return r.error().context(fmt::format("compositor {} {}", link.id, link.address));
    link.stream = std::move(*r);
  }
  {
    auto f = SnapshotFetcher::create(
        loop, stated_address, SnapshotFetcher::Identity{&*key, opt.id, fingerprint},
        SnapshotFetcher::Counters{*m_input_dropped, *m_auth_failures, *m_streams_closed},
        problem_log, [this](const SnapshotFetcher::Answer& answer) { onSnapshotAnswer(answer); });
    if (!f) return f.error().context("stated " + stated_address);
    stated = std::move(*f);
    // The master may grant once it heard our Hello: not before we can ask stated for snapshots.
    stated->onUp([this] { follow(hello_gate.proven(allReady())); });
  }

  shell.stopOnSignals({});
  housekeeping_timer.startPeriodic(std::chrono::seconds(1));
  shell.startWatchdog([this] { return watchdogProgress(); });
  MW_INFO(
      "renderer {} of wall '{}': {} compositor(s), stated at {}{}", opt.id, wall.name(),
      links.size(), stated_address,
      shell.metricsPort() != 0 ? fmt::format(", /metrics on port {}", shell.metricsPort()) : "");
  shell.ready();
  return {};
}

// ---------------------------------------------------------------------------------------------
// Streams

void RenderDaemon::Impl::onCompositorConnected(CompositorLink& link) {
  // A new stream proves nothing yet: no fragments and no grants on it before its handshake.
  sessions[link.id].reset();
  link.up = false;
  follow(hello_gate.connected(link.id, allReady()));
}

bool RenderDaemon::Impl::allReady() const {
  return stated && stated->isConnected() && links[0].stream->isConnected() &&
         std::all_of(links.begin() + 1, links.end(), [](const CompositorLink& l) { return l.up; });
}

void RenderDaemon::Impl::follow(const HelloGate::Action& action) {
  if (action.wait == HelloGate::Action::Wait::kStart) hello_timer.start(kHelloWait);
  if (action.wait == HelloGate::Action::Wait::kStop) hello_timer.stop();
  for (uint32_t id : action.hello) {
    if (links[id].stream->isConnected()) sayHello(links[id]);
  }
}

void RenderDaemon::Impl::onCompositorClosed(CompositorLink& link) {
  sessions[link.id].reset();
  link.up = false;
}

void RenderDaemon::Impl::helloMasterAnyway() {
  if (!hello_gate.waitOver()) return;
  std::vector<uint32_t> missing;
  for (const CompositorLink& l : links) {
    if (l.id != 0 && !l.up) missing.push_back(l.id);
  }
  MW_WARN(
      "compositors [{}] still not joined (unreachable, or not proven){} after {} s: joining the "
      "master without them",
      fmt::join(missing, ","),
      stated->isConnected() ? ""
                            : ", and stated's query stream not up (frames without a snapshot "
                              "show the last known state)",
      std::chrono::duration<double>(kHelloWait).count());
  if (links[0].stream->isConnected()) sayHello(links[0]);
}

void RenderDaemon::Impl::sayHello(CompositorLink& link) {
  // A restarted master numbers its grants after last_frame, so frame numbers never repeat.
  link.stream->send(sessions[link.id].hello(std::max(grants.lastGrant(), last_frame)));
  MW_DEBUG("said Hello to compositor {} at {}", link.id, link.address);
}

// Closes the link's stream; it is dialled again after its backoff (a compositor that keeps
// failing is not redialled in a tight loop).
void RenderDaemon::Impl::dropCompositorStream(CompositorLink& link, std::string_view why) {
  sessions[link.id].reset();
  link.up = false;
  link.stream->reconnect(why);
}

void RenderDaemon::Impl::onCompositorMessage(CompositorLink& link,
                                             std::span<const std::byte> data) {
  CompositorSession& session = sessions[link.id];
  if (!scratch.ParseFromArray(data.data(), static_cast<int>(data.size()))) {
    m_input_dropped->with("compositor_unparseable").inc();
    problem_log.log(core::LogLevel::kWarn,
                    fmt::format("{} at {}: unparseable message; closing the stream", session.name(),
                                link.address));
    dropCompositorStream(link, "unparseable message");
    return;
  }
  CompositorSession::Outcome o = session.onMessage(scratch);
  using Action = CompositorSession::Outcome::Action;
  switch (o.action) {
    case Action::kSendProof:
      link.stream->send(o.reply);
      link.up = true;
      MW_INFO("{} at {} proved itself: joined", session.name(), link.address);
      // The master sends the grants still in flight after our Proof; anything older is gone.
      if (link.id == 0) grants.masterConnected();
      if (link.id != 0) follow(hello_gate.proven(allReady()));
      return;
    case Action::kGrant:
      onGrant(*o.grant);
      return;
    case Action::kDrop:
      m_input_dropped->with(o.label).inc();
      problem_log.log(core::LogLevel::kWarn,
                      fmt::format("{} at {}: {}; dropped", session.name(), link.address, o.detail));
      return;
    case Action::kClose:
      m_input_dropped->with(o.label).inc();
      problem_log.log(core::LogLevel::kWarn, fmt::format("{} at {}: {}; closing the stream",
                                                         session.name(), link.address, o.detail));
      dropCompositorStream(link, o.detail);
      return;
    case Action::kRefuse: {
      m_auth_failures->with(o.label).inc();
      problem_log.log(core::LogLevel::kWarn, fmt::format("{} at {}: {}; refused, reconnecting",
                                                         session.name(), link.address, o.detail));
      const std::string bytes = o.reply.SerializeAsString();
      if (net::FramedConnection* conn = link.stream->connection()) {
        conn->sendBytes(std::as_bytes(std::span(bytes)));
      }
      dropCompositorStream(link, o.detail);
      return;
    }
    case Action::kRefused:
      m_auth_failures->with(o.label).inc();
      problem_log.log(core::LogLevel::kWarn,
                      fmt::format("{} refused us: {}; reconnecting", session.name(), o.detail));
      dropCompositorStream(link, "refused");
      return;
  }
}

void RenderDaemon::Impl::onGrant(const v1::Grant& grant) {
  switch (grants.accept(grant, net::nowUs())) {
    case GrantQueue::Verdict::kFrameZero:
      m_input_dropped->with("grant_frame_0").inc();
      return;
    case GrantQueue::Verdict::kTooLarge:
      m_input_dropped->with("grant_frame_too_large").inc();
      problem_log.log(core::LogLevel::kWarn,
                      fmt::format("master: a grant of frame {}, above the largest frame number "
                                  "{}; dropped",
                                  grant.frame(), pacing::kMaxFrameNumber));
      return;
    case GrantQueue::Verdict::kRepeated:
      m_input_dropped->with("grant_repeated").inc();
      return;
    case GrantQueue::Verdict::kQueued:
      break;
  }
  // Late latching asks for the snapshot when the frame is about to be drawn (pump); the wall
  // file's LATCH_GRANT asks now.
  if (wall.latch() == v1::LATCH_GRANT) requestSnapshot(grants.back());
  pump_timer.start(microseconds(0));
}

void RenderDaemon::Impl::requestSnapshot(GrantedFrame& f) {
  grants.asked(f, net::nowUs());
  if (!stated->request(f.frame)) {
    f.snapshot_state = SnapshotState::kNone;
    f.snapshot_problem = "stated_unreachable";
  }
}

void RenderDaemon::Impl::onSnapshotAnswer(const SnapshotFetcher::Answer& answer) {
  if (answer.snapshot != nullptr) {
    grants.settleWith(answer.frame, *answer.snapshot);
  } else if (grants.settleWithout(answer.frame, std::string(answer.problem)) &&
             answer.problem == "stated_refused") {
    problem_log.log(core::LogLevel::kWarn,
                    fmt::format("stated refused snapshot {}: {}", answer.frame, answer.detail));
  }
  pump_timer.start(microseconds(0));
}

// ---------------------------------------------------------------------------------------------
// Frames

// Draws the oldest granted frame once its snapshot is settled, one frame per loop pass, so that
// grants and snapshots that arrive meanwhile are read between frames. What to draw, skip or wait
// for is GrantQueue's policy.
void RenderDaemon::Impl::pump() {
  while (true) {
    const GrantQueue::Step step = grants.next(net::nowUs(), net::wallClockUs());
    switch (step.action) {
      case GrantQueue::Step::Action::kIdle:
        return;
      case GrantQueue::Step::Action::kLatch:
        requestSnapshot(grants.front());
        continue;
      case GrantQueue::Step::Action::kWait:
        pump_timer.start(microseconds(step.wait_us));
        return;
      case GrantQueue::Step::Action::kSkip:
        // Too late to count, and a newer frame waits: catch up rather than fall further behind.
        ++frames_skipped;
        m_skipped->inc();
        problem_log.log(core::LogLevel::kWarn,
                        fmt::format("frame {} skipped: its deadline passed", grants.front().frame));
        grants.pop();
        continue;
      case GrantQueue::Step::Action::kDraw:
        renderFrame(grants.front());
        grants.pop();
        if (!grants.empty()) pump_timer.start(microseconds(0));
        return;
    }
  }
}

render::ViewRequest RenderDaemon::Impl::viewRequest(const wall::FrameView& view,
                                                    const wall::LevelView& lv, double tau_px,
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
  const double multiplier = wall::tauMultiplier(quality_step, lv.level, levels, quality_floor);
  request.tau_px = tau_px * multiplier;
  // The level's budget, all its renderers together; a governor's step that raises tau by m
  // lowers it as the cut's triangles go, by m^2.
  request.triangle_budget = max_triangles_per_px * static_cast<double>(lv.width) *
                            static_cast<double>(lv.height) / (multiplier * multiplier);
  return request;
}

core::Status RenderDaemon::Impl::initViewers(const v1::DatasetManifest& manifest) {
  auto chosen = dataset::chooseEveryLevel(manifest, opt.dataset_dir, wall);
  if (!chosen) return chosen.error();
  uint64_t triangles = 0;
  std::vector<wall::ModelWork::Probe> probes;
  for (const auto& level_choices : *chosen) {
    std::vector<mesh::PartitionFile> files;
    std::vector<mesh::PartitionView> views;
    for (const dataset::PartitionChoice& c : level_choices) {
      auto file = mesh::PartitionFile::open(c.path);
      if (!file) return file.error();
      if (auto s = dataset::checkAgainstManifest(*file, c.entry, c.path); !s) return s;
      files.push_back(std::move(*file));
    }
    for (const auto& file : files) views.push_back(file.view());
    auto merged = mesh::mergeDealtPartitions(views);
    if (!merged) return merged.error().context(level_choices.front().path);
    if (level_renderers.empty()) probes = workProbes(merged->view());
    render::PartitionExpectation expect;
    expect.wall_fingerprint = fingerprint;
    expect.layout = dataset::partitionLayout(wall::ViewMode::kFoveated);
    expect.level = level_choices.front().entry.level();
    auto r = render::PartitionRenderer::create(*context, merged->view(), expect);
    if (!r) return r.error().context(level_choices.front().path);
    triangles += (*r)->triangleCount();
    level_renderers.push_back(std::move(*r));
  }
  split_fractions =
      wall::lodFractions(view_config.geometry, wall::acuityOf(wall), wall::levelSpecsOf(wall));
  model_work.emplace(std::move(probes), split_fractions);
  // The split must be possible for any viewers, so that no snapshot can fail a frame.
  const std::vector<wall::ViewerGaze> many(static_cast<size_t>(max_viewers));
  if (auto s = wall::splitViewers(view_config.geometry, view_config.scales, split_fractions, many,
                                  wall.renderers_size(), view_config.border_band_px);
      !s) {
    return s.error().context(opt.wall_path);
  }
  MW_INFO("several viewers (at most {}): every level's partitions loaded, {} triangles",
          max_viewers, triangles);
  return {};
}

RenderDaemon::Impl::Share RenderDaemon::Impl::viewerShare(
    const v1::Snapshot& snapshot, wall::ViewInput& input,
    std::vector<v1::FrameViewer>& viewers_out) {
  const std::vector<wall::ViewerGaze> viewers =
      wall::viewersOf(snapshot, wall.roles(), max_viewers);
  // The model's place this frame (the same for every viewer: only the viewports differ).
  const wall::WallGeometry& g = view_config.geometry;
  const wall::FrameView shared = wall::computeFrameView(view_config, input);
  model_work->project(
      wall::wallFrustum(g, shared.near_plane, shared.far_plane, shared.eye_m).projection() *
          shared.model_view,
      g.planeRect());
  auto split =
      wall::splitViewers(g, view_config.scales, split_fractions, viewers, wall.renderers_size(),
                         view_config.border_band_px, model_work->viewportWork());
  for (size_t v = 0; v < viewers.size(); ++v) {
    v1::FrameViewer& out = viewers_out.emplace_back();
    if (viewers[v].device) out.set_device(*viewers[v].device);
    out.set_gaze_x_px(static_cast<float>(std::clamp(viewers[v].gaze_x, 0.0, 1.0) * g.widthPx()));
    out.set_gaze_y_px(static_cast<float>(std::clamp(viewers[v].gaze_y, 0.0, 1.0) * g.heightPx()));
    out.set_served(split.ok() && split->served[v]);
  }
  Share share;   // nothing to draw until the split says what
  if (!split) {  // initViewers proved every viewer count splits: not expected
    problem_log.log(core::LogLevel::kError,
                    fmt::format("splitting the renderers failed: {}", split.error().message()));
    return share;
  }
  const auto a = wall::assignmentOf(*split, static_cast<int>(opt.id));
  if (!a) return share;  // every renderer is dealt: not expected either
  const wall::ViewerGroup& group = split->groups[a->group];
  share.level = group.level;
  share.viewer = static_cast<uint32_t>(group.viewer);
  share.renderer = level_renderers.at(static_cast<size_t>(group.level)).get();
  share.deal_rank = a->rank;
  share.deal_count = a->count;
  for (const wall::WinningViewport& w : wall::winnersOver(*split, a->group)) {
    share.exclusions.push_back(render::StencilExclusion{
        .rect = w.rect, .scale = w.scale, .band_px = view_config.border_band_px, .push = w.push});
    share.clips.push_back(w.interior);
  }
  input.gaze_x = viewers[static_cast<size_t>(group.viewer)].gaze_x;
  input.gaze_y = viewers[static_cast<size_t>(group.viewer)].gaze_y;
  return share;
}

void RenderDaemon::Impl::renderFrame(GrantedFrame& f) {
  const bool own = f.snapshot_state == SnapshotState::kHave;
  if (own) {
    m_snapshots->inc();
  } else {
    ++frames_without_snapshot;
    m_no_snapshot->with(f.snapshot_problem).inc();
    problem_log.log(core::LogLevel::kWarn,
                    fmt::format("frame {}: no snapshot ({}); drawing with the last known state "
                                "(frame {})",
                                f.frame, f.snapshot_problem, stated->lastSnapshot().frame()));
  }
  const v1::Snapshot& snapshot = own ? f.snapshot : stated->lastSnapshot();
  wall::ViewInput input = wall::viewInputOf(snapshot, wall.roles());
  std::vector<v1::FrameViewer> viewers;
  Share share;
  share.level = level;
  share.renderer = renderer.get();
  if (max_viewers > 1) share = viewerShare(snapshot, input, viewers);
  const wall::FrameView view = wall::computeFrameView(view_config, input);
  const wall::LevelView lv = wall::levelView(view_config, view, share.level);
  if (view.eye_m.z != tau_distance_m) {
    tau_distance_m = view.eye_m.z;
    taus_at_distance_px =
        levelTausAt(wall, view_config.geometry, view_config.scales, opt.mode, tau_distance_m);
  }

  render::ViewRequest request = viewRequest(
      view, lv, taus_at_distance_px.at(static_cast<size_t>(share.level)), f.quality_step);
  if (max_viewers > 1) {
    // The viewports that win over this one replace its own pyramid's finer level.
    request.higher_level_px = wall::Rect{};
    request.exclusions = std::move(share.exclusions);
    request.deal_rank = share.deal_rank;
    request.deal_count = share.deal_count;
  }

  const int64_t cpu0 = processCpuUs();
  const int64_t t0 = net::nowUs();
  const uint64_t start_wall_us = net::wallClockUs();
  core::Result<render::RenderStats> stats = render::RenderStats{};
  if (share.renderer != nullptr) {
    stats = share.renderer->render(request, image);
  } else {
    image.resize(request.width, request.height);
    image.clear();
  }
  const int64_t render_us = net::nowUs() - t0;
  const uint64_t readback_end_us = net::wallClockUs();
  if (!stats) {
    m_render_errors->inc();
    problem_log.log(core::LogLevel::kError, fmt::format("frame {}: rendering failed: {}", f.frame,
                                                        stats.error().message()));
    return;
  }
  m_render_seconds->observe(stats->render_ms / 1000.0);
  m_readback_seconds->observe(stats->readback_ms / 1000.0);
  m_triangles->inc(stats->triangles_drawn);
  // The tau the cut used: the budget may have raised it.
  const double tau_drawn = stats->tau_px > 0 ? stats->tau_px : request.tau_px;
  m_tau->set(tau_drawn);
  m_quality_step->set(f.quality_step);
  m_clusters_drawn->inc(stats->clusters_drawn);
  m_clusters_tested->inc(stats->clusters_total);
  m_cull_ratio->set(stats->clusters_total == 0
                        ? 0.0
                        : 1.0 - static_cast<double>(stats->clusters_drawn) /
                                    static_cast<double>(stats->clusters_total));

  const int64_t t1 = net::nowUs();
  FragmentHeader header;
  header.frame = f.frame;
  header.renderer_id = opt.id;
  header.level = static_cast<uint32_t>(share.level);
  header.viewer = share.viewer;
  header.viewers = std::move(viewers);
  header.clips = std::move(share.clips);
  header.render_us = render_us;
  header.triangles_drawn = stats->triangles_drawn;
  header.band_triangles = stats->band_triangles;
  header.cluster_lod = request.lod == render::LodMode::kCluster;
  header.tau_px = tau_drawn;
  header.quality_step = f.quality_step;
  header.gaze_x_px = view.gaze_x_px;
  header.gaze_y_px = view.gaze_y_px;
  header.gaze_arrival_time_us = input.arrival_time_us;
  header.state_frame = input.state_frame;
  header.times.set_gaze_send_us(input.send_time_us);
  header.times.set_latch_us(own ? snapshot.latched_time_us() : 0);
  header.times.set_render_start_us(start_wall_us);
  header.times.set_readback_end_us(readback_end_us);
  // The read-back ends the render call: the GPU finished its length before.
  const auto readback_us = static_cast<uint64_t>(std::max(0.0, stats->readback_ms * 1000.0));
  header.times.set_render_end_us(readback_end_us >= start_wall_us + readback_us
                                     ? readback_end_us - readback_us
                                     : start_wall_us);
  // Nothing drawn: every pixel is vacant, and the encoder need not scan them to know.
  sender->encode(image, request.placement, stats->triangles_drawn == 0, header, links);
  // The frame's CPU time (all threads: llvmpipe's too), what it would cost a node of its own.
  const auto cpu_us =
      static_cast<uint32_t>(std::clamp<int64_t>(processCpuUs() - cpu0, 0, UINT32_MAX));
  sender->send(cpu_us, net::wallClockUs(), links);
  const int64_t t2 = net::nowUs();
  m_encode_seconds->observe(static_cast<double>(t2 - t1) / 1e6);
  m_frame_seconds->observe(static_cast<double>(t2 - f.granted_us) / 1e6);
  ++frames_rendered;
  m_frames->inc();
  last_frame = f.frame;
  MW_DEBUG("frame {}: {} triangles, render {} us, encode {} us", f.frame, stats->triangles_drawn,
           render_us, t2 - t1);
}

// ---------------------------------------------------------------------------------------------
// Life cycle

void RenderDaemon::Impl::housekeeping() {
  size_t up = 0;
  for (const auto& l : links) up += l.up ? 1 : 0;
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
  return moved || grants.empty();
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

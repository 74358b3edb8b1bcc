#include "compositor_config.h"

#include <algorithm>
#include <utility>

#include <fmt/format.h>

#include "metawall/core/log.h"
#include "metawall/scanout/make_sink.h"
#include "metawall/wall/from_wall_file.h"
#include "metawall/wall/wall_file.h"

namespace metawall::compositord {

core::Result<CompositorConfig> resolveConfig(const CompositorDaemonOptions& opt) {
  CompositorConfig c;
  auto loaded = wall::loadWallFile(opt.wall_path);
  if (!loaded) return loaded.error();
  c.wall = std::move(*loaded);
  const v1::WallFile& wall = c.wall;
  c.geometry = wall::geometryOf(wall);
  c.fingerprint = wall::wallFingerprint(wall);
  c.id = opt.id;
  c.is_master = opt.id == 0;
  if (opt.threads < 1) return core::Error(fmt::format("--threads {} must be >= 1", opt.threads));

  const v1::Compositor* me = nullptr;
  const v1::Compositor* master = nullptr;
  for (const auto& comp : wall.compositors()) {
    if (comp.id() == opt.id) me = &comp;
    if (comp.id() == 0) master = &comp;
    if (comp.id() != 0) c.followers.push_back(comp.id());
  }
  if (me == nullptr) {
    return core::Error(fmt::format("{}: no compositor {} (the wall has {})", opt.wall_path, opt.id,
                                   wall.compositors_size()));
  }
  c.compositors = static_cast<uint32_t>(wall.compositors_size());
  // A bare `--out kms` takes the connector and mode from this compositor's wall-file entry.
  c.outs = opt.outs;
  for (auto& spec : c.outs) {
    if (spec == "kms" && !me->kms_connector().empty()) {
      spec = "kms:" + me->kms_connector();
      if (!me->kms_mode().empty()) spec += "@" + me->kms_mode();
    }
  }
  for (const auto& t : me->tiles()) {
    const int col = static_cast<int>(t.column()), row = static_cast<int>(t.row());
    c.tile_coords.push_back({col, row});
    c.tile_rects.push_back(c.geometry.tileRect(col, row));
  }

  if (opt.renderers) {
    for (uint32_t r : *opt.renderers) {
      if (r >= static_cast<uint32_t>(wall.renderers_size())) {
        return core::Error(fmt::format("--renderers: renderer {} is not in the wall file (0..{})",
                                       r, wall.renderers_size() - 1));
      }
      c.renderers.push_back(r);
    }
  } else {
    for (const auto& r : wall.renderers()) c.renderers.push_back(r.id());
  }
  std::sort(c.renderers.begin(), c.renderers.end());
  c.renderers.erase(std::unique(c.renderers.begin(), c.renderers.end()), c.renderers.end());

  c.frames_in_flight = std::max<uint32_t>(1, wall.frames_in_flight());
  c.deadline_ms = opt.deadline_ms > 0 ? opt.deadline_ms : wall.frame_deadline_ms();
  c.pace_starts = wall.latch() != v1::LATCH_GRANT;
  c.background_rgba = scanout::opaqueFromRgb(wall.background_rgb());
  const bool fullres = opt.mode == wall::ViewMode::kFullres;
  if (fullres) {
    // The baseline: one viewport = the whole wall at s = 1 (see CompositorDaemonOptions::mode).
    c.limits.viewport_width = c.geometry.widthPx();
    c.limits.viewport_height = c.geometry.heightPx();
    c.limits.max_scale = 1;
    if (c.limits.viewport_width > pixels::kMaxViewportSize ||
        c.limits.viewport_height > pixels::kMaxViewportSize) {
      return core::Error(
          fmt::format("--mode fullres: the wall's {}x{} pixels exceed the largest "
                      "viewport a fragment may carry ({} per side)",
                      c.limits.viewport_width, c.limits.viewport_height, pixels::kMaxViewportSize));
    }
  } else {
    c.limits.viewport_width = c.geometry.tile_width_px;
    c.limits.viewport_height = c.geometry.tile_height_px;
    c.limits.max_scale = pixels::kMaxScale;
  }
  c.listen_address = opt.listen.empty() ? me->listen() : opt.listen;
  c.master_address = opt.master.empty() ? master->listen() : opt.master;

  c.max_unproven_streams = std::max<uint32_t>(1, opt.max_unproven_streams);
  // Tools that query a compositor's stream port (none today) and slack for a burst of reconnects.
  constexpr size_t kSpareStreams = 16;
  const size_t peers = static_cast<size_t>(wall.renderers_size()) +
                       (c.is_master ? static_cast<size_t>(c.compositors) : 0);
  c.max_streams =
      opt.max_streams > 0 ? opt.max_streams : 2 * peers + c.max_unproven_streams + kSpareStreams;
  c.peer_output_budget_bytes = peerOutputBudget(c.frames_in_flight);

  if (c.is_master) {
    c.governor.target_ms = opt.target_ms.value_or(wall.target_frame_ms());
    // Fullres has one level: the whole wall at full resolution.
    c.governor.levels = fullres ? 1 : static_cast<int>(wall::levelSpecsOf(wall).size());
    c.governor.quality_floor = wall.quality_floor();
    c.governor.frames_in_flight = static_cast<int>(c.frames_in_flight);
  }
  return c;
}

size_t peerOutputBudget(uint32_t frames_in_flight) {
  constexpr size_t kControlMessageBound = 1024;  // a Grant or SwapRelease is about 30 bytes
  constexpr size_t kMessagesPerFrame = 2;        // a Grant, and to a compositor a SwapRelease
  constexpr size_t kSlack = 256;
  return std::max<size_t>(256u << 10, static_cast<size_t>(std::max<uint32_t>(1, frames_in_flight)) *
                                          kMessagesPerFrame * kControlMessageBound * kSlack);
}

core::Result<Sinks> openSinks(const CompositorConfig& config, int fps,
                              std::function<void()> on_window_close,
                              std::function<void(char)> on_window_key) {
  const auto& geometry = config.geometry;
  scanout::SinkContext ctx;
  ctx.geometry = geometry;
  const bool owns_all =
      config.tile_coords.size() == static_cast<size_t>(geometry.columns) * geometry.rows;
  if (!owns_all) ctx.tiles = config.tile_coords;
  ctx.fps = fps;
  ctx.window_title = fmt::format("metawall compositor {}", config.id);
  ctx.on_window_close = std::move(on_window_close);
  ctx.on_window_key = std::move(on_window_key);
  Sinks out;
  for (const auto& spec : config.outs) {
    const bool stitched = spec.starts_with("wall:") || spec.starts_with("movie:") ||
                          spec.starts_with("thumb:") || spec.starts_with("window:wall");
    if (stitched && !owns_all) {
      // A stitched output needs every tile; separate processes each write png: tiles and the
      // launcher stitches them (scanout::StitchedWallSink::stitchFromTileDir).
      MW_WARN(
          "--out {}: compositor {} owns {} of the wall's {} tiles, so the stitched output "
          "shows only those (stitch png: tiles instead)",
          spec, config.id, config.tile_coords.size(), geometry.columns * geometry.rows);
    }
    auto sink = scanout::makeSink(spec, ctx);
    if (!sink) return sink.error().context(fmt::format("--out '{}'", spec));
    if (auto* w = dynamic_cast<scanout::WindowSink*>(sink->get())) out.windows.push_back(w);
    MW_INFO("output {}", (*sink)->name());
    out.sinks.push_back(std::move(*sink));
  }
  return out;
}

}  // namespace metawall::compositord

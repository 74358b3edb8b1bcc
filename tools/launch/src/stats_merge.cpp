#include "metawall/launch/stats_merge.h"

#include <algorithm>
#include <charconv>
#include <cmath>
#include <iterator>
#include <map>
#include <numeric>
#include <optional>
#include <set>

#include <fmt/format.h>
#include <google/protobuf/util/json_util.h>

#include "metawall/v1/frame_stats.pb.h"
#include "metawall/wall/frame_view.h"
#include "metawall/wall/gaze_motion.h"
#include "metawall/wall/pyramid.h"

namespace metawall::launch {
namespace {

using nlohmann::json;

double round3(double v) {
  return std::round(v * 1000.0) / 1000.0;
}

// One stats line as the compositor wrote it (frame_stats.proto in protobuf's JSON mapping);
// nullopt for a line that is not one (a cut last line) or has no frame number. Unknown fields
// are ignored, so lines of a newer compositor still merge.
std::optional<v1::FrameStats> parseLine(const std::string& line) {
  google::protobuf::util::JsonParseOptions options;
  options.ignore_unknown_fields = true;
  v1::FrameStats m;
  if (!google::protobuf::util::JsonStringToMessage(line, &m, options).ok() || m.frame() == 0) {
    return std::nullopt;
  }
  return m;
}

// A float of the lines (FrameViewer's gaze) as the double its shortest text reads as: 216.00002,
// not 216.00001525878906, in stats.json.
double floatValue(float v) {
  char text[32];
  const auto written = std::to_chars(text, text + sizeof text, v);
  double out = v;
  if (written.ec == std::errc()) std::from_chars(text, written.ptr, out);
  return out;
}

// tau as the lines used to hold it (4 significant digits): a whole number was an integer there,
// and stats.json keeps it one.
json tauValue(double t) {
  if (std::abs(t) < 1e4 && t == std::trunc(t)) return static_cast<int64_t>(t);
  return t;
}

struct RendererAcc {
  uint32_t level = 0;
  uint64_t triangles = 0;
  std::optional<uint64_t> partition_triangles, band_triangles;
  double render_ms = 0;
  double cpu_ms = 0;
  uint64_t bytes = 0;
  std::optional<uint64_t> pixels;  // summed over compositors, where the lines say it
  std::optional<uint32_t> viewer;  // whose pyramid it drew (several viewers)
};

struct ViewportKey {
  int x, y, scale;
  auto operator<=>(const ViewportKey&) const = default;
};

// The frame's path on its critical renderer (stats_merge.h "stages_ms"): each stage ends where
// the next begins, so they add up to the packet's send time to the photons. A stage with either
// end unknown (0) is left out.
std::vector<std::pair<std::string_view, double>> frameStages(const v1::FrameStats& line,
                                                             const v1::FrameStats::Renderer& r) {
  const v1::FrameTimes& t = r.times();
  // The release reached this compositor skew_us after the master's clock said it.
  const uint64_t receipt =
      line.release_time_us() == 0
          ? 0
          : static_cast<uint64_t>(static_cast<int64_t>(line.release_time_us()) + line.skew_us());
  const uint64_t points[] = {t.gaze_send_us(),
                             line.gaze_arrival_time_us(),
                             t.latch_us(),
                             t.render_start_us(),
                             t.render_end_us(),
                             t.readback_end_us(),
                             t.sent_us(),
                             r.arrival_time_us(),
                             line.composite_done_time_us(),
                             receipt,
                             line.present_time_us()};
  static_assert(std::size(points) == kStageNames.size() + 1);
  std::vector<std::pair<std::string_view, double>> out;
  for (size_t i = 0; i < kStageNames.size(); ++i) {
    if (points[i] == 0 || points[i + 1] == 0) continue;
    out.emplace_back(
        kStageNames[i],
        (static_cast<double>(points[i + 1]) - static_cast<double>(points[i])) / 1000.0);
  }
  return out;
}

}  // namespace

double percentile(std::vector<double> values, double p) {
  if (values.empty()) return 0;
  std::sort(values.begin(), values.end());
  const double rank = std::ceil(p * static_cast<double>(values.size()));
  const size_t i = static_cast<size_t>(std::clamp(rank, 1.0, static_cast<double>(values.size())));
  return values[i - 1];
}

double coefficientOfVariation(const std::vector<double>& values) {
  if (values.empty()) return 0;
  const double n = static_cast<double>(values.size());
  const double mean = std::accumulate(values.begin(), values.end(), 0.0) / n;
  double var = 0;
  for (double v : values) var += (v - mean) * (v - mean);
  return mean > 0 ? std::sqrt(var / n) / mean : 0;
}

double median(std::vector<double> values) {
  if (values.empty()) return 0;
  std::sort(values.begin(), values.end());
  const size_t n = values.size();
  return n % 2 == 1 ? values[n / 2] : (values[n / 2 - 1] + values[n / 2]) / 2.0;
}

MergedStats mergeStats(const StatsMergeOptions& options,
                       const std::vector<CompositorStats>& input) {
  MergedStats out;
  // frame -> compositor -> line
  std::map<uint64_t, std::map<uint32_t, v1::FrameStats>> by_frame;
  for (const auto& c : input) {
    for (const auto& line : c.lines) {
      if (line.empty()) continue;
      auto m = parseLine(line);
      if (!m) {
        ++out.skipped_lines;
        continue;
      }
      const uint64_t frame = m->frame();
      by_frame[frame][c.compositor] = std::move(*m);
    }
  }
  const bool fullres = options.mode == wall::ViewMode::kFullres;
  const int tile_w = options.geometry.tile_width_px, tile_h = options.geometry.tile_height_px;
  const int wall_w = options.geometry.widthPx(), wall_h = options.geometry.heightPx();

  json frames = json::array();
  std::vector<double> frame_ms, composite_ms, g2p_ms, p2p_ms, render_ms, bytes_per_frame,
      busiest_cpu_ms, busiest_triangles;
  // level -> per-frame total triangles, per-frame busiest-renderer balance
  std::map<uint32_t, std::vector<double>> level_triangles, level_balance;
  std::map<uint32_t, std::set<uint32_t>> level_renderers;
  size_t degraded_frames = 0;
  // Frames judged against the script (their state_frame known), and those not the script's.
  size_t judged_frames = 0, off_script_frames = 0;
  std::optional<uint64_t> prev_frame, prev_release;
  // The quality steps seen so far: a frame without one (the master's line is missing or older)
  // neither counts as a change nor resets the comparison.
  std::optional<uint64_t> prev_quality;
  size_t quality_changes = 0;
  // Real-time runs: the frames with a true gaze, those whose true gaze the fovea held, the errors.
  size_t true_gaze_frames = 0, in_fovea_frames = 0;
  std::vector<double> gaze_error_deg;
  std::map<std::string_view, std::vector<double>> stage_ms;
  // Several viewers: the most any frame had; 0 while no frame had viewers.
  size_t viewers_max = 0;

  // Without the path's last frame from the caller: the newest state any frame showed, the path's
  // end as far as the lines tell (see stats_merge.h).
  uint64_t newest_state = 0;
  for (const auto& [number, lines] : by_frame) {
    for (const auto& [cid, m] : lines) {
      if (m.has_state_frame()) newest_state = std::max(newest_state, m.state_frame());
    }
  }

  for (auto& [number, lines] : by_frame) {
    out.frames.push_back(number);
    json f = json::object();
    f["number"] = number;

    // Several viewers: the frame's viewers as the master's line names them, else any
    // compositor's (every renderer computes them alike from the frame's snapshot).
    const v1::FrameStats* viewers_line = nullptr;
    if (auto it = lines.find(options.master); it != lines.end() && it->second.viewers_size() > 0) {
      viewers_line = &it->second;
    } else {
      for (const auto& [cid, m] : lines) {
        if (m.viewers_size() > 0) {
          viewers_line = &m;
          break;
        }
      }
    }

    // The gaze: the line with the newest arrival time (they agree unless a packet raced).
    // A non-finite coordinate (network input) is no gaze, as JSON's null was. With several
    // viewers the frame's gaze is viewer 0's, as its viewports are, read from the viewers (a
    // line's own gaze_px is rounded to a tenth, and lines of older compositors held whichever
    // viewer's fragment came newest).
    json gaze = nullptr;
    double gaze_x = 0, gaze_y = 0;
    uint64_t newest_arrival = 0;
    bool have_gaze = false;
    if (viewers_line != nullptr) {
      const v1::FrameViewer& v0 = viewers_line->viewers(0);
      if (std::isfinite(v0.gaze_x_px()) && std::isfinite(v0.gaze_y_px())) {
        gaze_x = floatValue(v0.gaze_x_px());
        gaze_y = floatValue(v0.gaze_y_px());
        have_gaze = true;
      }
    } else {
      for (const auto& [cid, m] : lines) {
        if (m.gaze_px_size() != 2 || !std::isfinite(m.gaze_px(0)) || !std::isfinite(m.gaze_px(1))) {
          continue;
        }
        const uint64_t arrival = m.gaze_arrival_time_us();
        if (!have_gaze || arrival > newest_arrival) {
          gaze_x = m.gaze_px(0);
          gaze_y = m.gaze_px(1);
          newest_arrival = arrival;
          have_gaze = true;
        }
      }
    }
    if (have_gaze) gaze = json::array({gaze_x, gaze_y});
    f["gaze_px"] = gaze;

    // Renderers and their viewports.
    std::map<uint32_t, RendererAcc> renderers;
    std::map<uint32_t, std::set<ViewportKey>> viewports;  // level -> placements seen
    // Several viewers: viewer -> level -> placements seen; `viewports` is then viewer 0's alone.
    std::map<uint32_t, std::map<uint32_t, std::set<ViewportKey>>> viewer_viewports;
    std::set<uint32_t> missing;
    bool degraded = false;
    double comp_ms = 0;
    std::optional<double> g2p, p2p;
    for (const auto& [cid, m] : lines) {
      degraded = degraded || m.degraded();
      comp_ms = std::max(comp_ms, m.composite_ms());
      missing.insert(m.missing_renderers().begin(), m.missing_renderers().end());
      if (m.has_gaze_to_photon_us()) {
        const double ms = static_cast<double>(m.gaze_to_photon_us()) / 1000.0;
        p2p = p2p ? std::max(*p2p, ms) : ms;
        // A frame-locked packet waits at stated until its frame is granted: from then on.
        const uint64_t present = m.present_time_us();
        const uint64_t from = std::max(m.gaze_arrival_time_us(), m.grant_time_us());
        if (present > 0 && from > 0) {
          const double eff = (static_cast<double>(present) - static_cast<double>(from)) / 1000.0;
          g2p = g2p ? std::max(*g2p, eff) : eff;
        }
      }
      for (const auto& r : m.renderers()) {
        auto& acc = renderers[r.id()];
        acc.level = r.level();
        acc.triangles = std::max<uint64_t>(acc.triangles, r.triangles_drawn());
        if (r.has_partition_triangles()) {
          acc.partition_triangles =
              std::max<uint64_t>(acc.partition_triangles.value_or(0), r.partition_triangles());
        }
        if (r.has_band_triangles()) {
          acc.band_triangles =
              std::max<uint64_t>(acc.band_triangles.value_or(0), r.band_triangles());
        }
        acc.render_ms = std::max(acc.render_ms, static_cast<double>(r.render_us()) / 1000.0);
        acc.cpu_ms = std::max(acc.cpu_ms, static_cast<double>(r.cpu_us()) / 1000.0);
        acc.bytes += r.bytes();
        if (r.has_pixels()) acc.pixels = acc.pixels.value_or(0) + r.pixels();
        if (r.has_viewer()) acc.viewer = r.viewer();
        if (r.has_scale()) {
          const ViewportKey key{r.viewport_x(), r.viewport_y(), static_cast<int>(r.scale())};
          // A renderer that names no viewer in a frame of several is viewer 0's (a line of a
          // compositor that left the default out).
          const uint32_t viewer = r.has_viewer() ? r.viewer() : 0;
          if (viewers_line == nullptr || viewer == 0) viewports[acc.level].insert(key);
          if (viewers_line != nullptr) viewer_viewports[viewer][acc.level].insert(key);
        }
      }
    }
    // A compositor that did not report the frame (it was away) leaves its tiles out of it.
    if (lines.size() < input.size()) degraded = true;

    json vps = json::array();
    if (fullres) {
      vps.push_back(
          {{"level", 0}, {"x", 0}, {"y", 0}, {"width", wall_w}, {"height", wall_h}, {"scale", 1}});
    } else {
      std::vector<wall::Viewport> planned;
      if (have_gaze && !options.scales.empty() && wall_w > 0 && wall_h > 0) {
        planned =
            wall::layoutPyramid(options.geometry, options.scales, gaze_x / wall_w, gaze_y / wall_h);
      }
      const size_t levels = std::max(options.scales.size(),
                                     viewports.empty() ? size_t{0} : viewports.rbegin()->first + 1);
      for (size_t level = 0; level < levels; ++level) {
        auto it = viewports.find(static_cast<uint32_t>(level));
        if (it != viewports.end() && !it->second.empty()) {
          const auto& v = *it->second.begin();
          vps.push_back({{"level", level},
                         {"x", v.x},
                         {"y", v.y},
                         {"width", v.scale * tile_w},
                         {"height", v.scale * tile_h},
                         {"scale", v.scale}});
        } else if (level < planned.size()) {
          const auto& v = planned[level];
          vps.push_back({{"level", level},
                         {"x", v.rect.x},
                         {"y", v.rect.y},
                         {"width", v.rect.width},
                         {"height", v.rect.height},
                         {"scale", v.scale}});
        }
      }
    }
    // Real-time runs: where the trace's gaze was when the frame reached the wall.
    uint64_t swap_us = 0;
    for (const auto& [cid, m] : lines) swap_us = std::max(swap_us, m.present_time_us());
    if (!options.trace.empty() && swap_us >= options.trace_start_us && wall_w > 0 && wall_h > 0) {
      const double t = static_cast<double>(swap_us - options.trace_start_us) * 1e-6;
      const auto after = std::upper_bound(
          options.trace.begin(), options.trace.end(), t,
          [](double at, const StatsMergeOptions::TraceRow& row) { return at < row.t_s; });
      if (after != options.trace.begin()) {
        const auto& row = *std::prev(after);
        const double tx = row.x * wall_w, ty = row.y * wall_h;
        f["true_gaze_px"] = json::array({tx, ty});
        ++true_gaze_frames;
        if (have_gaze) {
          const double error = wall::gazeAngleDeg(
              options.geometry, {gaze_x / wall_w, gaze_y / wall_h}, {row.x, row.y});
          f["gaze_error_deg"] = round3(error);
          gaze_error_deg.push_back(error);
        }
        bool inside = false;
        if (!vps.empty()) {
          const auto& v0 = vps[0];
          const double b = options.border_band_px;
          inside = tx >= v0["x"].get<double>() + b &&
                   tx < v0["x"].get<double>() + v0["width"].get<double>() - b &&
                   ty >= v0["y"].get<double>() + b &&
                   ty < v0["y"].get<double>() + v0["height"].get<double>() - b;
        }
        f["true_gaze_in_fovea"] = inside;
        if (inside) ++in_fovea_frames;
      }
    }
    f["viewports"] = std::move(vps);

    // Several viewers: each with its gaze, its renderers and the viewports they drew.
    if (viewers_line != nullptr) {
      json viewers = json::array();
      for (int i = 0; i < viewers_line->viewers_size(); ++i) {
        const v1::FrameViewer& v = viewers_line->viewers(i);
        const auto index = static_cast<uint32_t>(i);
        json vj = json::object();
        vj["device"] = v.has_device() ? json(v.device()) : json(nullptr);
        vj["gaze_px"] = std::isfinite(v.gaze_x_px()) && std::isfinite(v.gaze_y_px())
                            ? json::array({floatValue(v.gaze_x_px()), floatValue(v.gaze_y_px())})
                            : json(nullptr);
        vj["served"] = v.served();
        json own = json::array();
        if (auto it = viewer_viewports.find(index); it != viewer_viewports.end()) {
          for (const auto& [level, placements] : it->second) {
            if (placements.empty()) continue;
            const auto& p = *placements.begin();
            own.push_back({{"level", level},
                           {"x", p.x},
                           {"y", p.y},
                           {"width", fullres ? wall_w : p.scale * tile_w},
                           {"height", fullres ? wall_h : p.scale * tile_h},
                           {"scale", p.scale}});
          }
        }
        vj["viewports"] = std::move(own);
        json ids = json::array();
        for (const auto& [id, acc] : renderers) {
          if (acc.viewer.value_or(0) == index) ids.push_back(id);
        }
        vj["renderers"] = std::move(ids);
        viewers.push_back(std::move(vj));
      }
      viewers_max = std::max(viewers_max, static_cast<size_t>(viewers_line->viewers_size()));
      f["viewers"] = std::move(viewers);
    }

    // Where the time went: along the renderer whose fragment came last to the compositor that
    // presented last, the one that held the photons back.
    const v1::FrameStats* last_line = nullptr;
    for (const auto& [cid, m] : lines) {
      if (last_line == nullptr || m.present_time_us() > last_line->present_time_us()) {
        last_line = &m;
      }
    }
    const v1::FrameStats::Renderer* critical = nullptr;
    if (last_line != nullptr) {
      for (const auto& r : last_line->renderers()) {
        if (r.has_arrival_time_us() &&
            (critical == nullptr || r.arrival_time_us() > critical->arrival_time_us())) {
          critical = &r;
        }
      }
    }
    if (critical != nullptr) {
      json stages = json::object();
      for (const auto& [name, ms] : frameStages(*last_line, *critical)) {
        stages[std::string(name)] = round3(ms);
        stage_ms[name].push_back(ms);
      }
      f["critical_renderer"] = critical->id();
      f["stages_ms"] = std::move(stages);
    }

    // Frame time from the master's consecutive swaps.
    json fms = nullptr;
    auto master = lines.find(options.master);
    std::optional<uint64_t> release;
    if (master != lines.end()) release = master->second.release_time_us();
    if (release && prev_release && prev_frame && *prev_frame + 1 == number &&
        *release > *prev_release) {
      const double ms = static_cast<double>(*release - *prev_release) / 1000.0;
      fms = round3(ms);
      frame_ms.push_back(ms);
    }
    prev_frame = number;
    prev_release = release;
    f["frame_ms"] = fms;
    // The governor's choices for the frame are the master's; lines written before the governor
    // said them leave the keys out rather than claim a default.
    if (master != lines.end()) {
      const v1::FrameStats& mm = master->second;
      if (!mm.lod().empty()) f["lod"] = mm.lod();
      // A non-finite tau (network input) leaves tau out, as JSON's null did.
      if (!mm.tau_px().empty() && std::all_of(mm.tau_px().begin(), mm.tau_px().end(),
                                              [](double t) { return std::isfinite(t); })) {
        json tau = json::array();
        for (double t : mm.tau_px()) tau.push_back(tauValue(t));
        f["tau_px"] = std::move(tau);
      }
      if (mm.has_quality_step()) {
        const uint64_t q = mm.quality_step();
        f["quality"] = q;
        if (prev_quality && *prev_quality != q) ++quality_changes;
        prev_quality = q;
      }
    }
    f["composite_ms"] = round3(comp_ms);
    composite_ms.push_back(comp_ms);
    if (g2p) {
      f["gaze_to_photon_ms"] = round3(*g2p);
      g2p_ms.push_back(*g2p);
    } else {
      f["gaze_to_photon_ms"] = nullptr;
    }
    if (p2p) {
      f["packet_to_photon_ms"] = round3(*p2p);
      p2p_ms.push_back(*p2p);
    } else {
      f["packet_to_photon_ms"] = nullptr;
    }
    // The state the frame showed: the stalest any compositor saw (their lines agree unless a
    // renderer drew without its snapshot).
    std::optional<uint64_t> state_frame;
    for (const auto& [cid, m] : lines) {
      if (m.has_state_frame()) {
        state_frame = state_frame ? std::min(*state_frame, m.state_frame()) : m.state_frame();
      }
    }
    if (state_frame) {
      f["state_frame"] = *state_frame;
      // A frame without a frame-locked state (0) showed no frame of any path.
      if (options.frame_locked &&
          (options.script_frames > 0 || number <= newest_state || *state_frame == 0)) {
        const uint64_t expected =
            options.script_frames > 0 ? std::min(number, options.script_frames) : number;
        const bool off = *state_frame != expected;
        f["off_script"] = off;
        ++judged_frames;
        if (off) {
          ++off_script_frames;
          degraded = true;
        }
      }
    }
    f["degraded"] = degraded;
    if (degraded) ++degraded_frames;
    f["missing_renderers"] = missing;
    f["compositors"] = lines.size();

    json rj = json::array();
    uint64_t frame_bytes = 0;
    std::optional<uint64_t> frame_pixels;
    double slowest = 0, busiest_cpu = 0;
    uint64_t most_triangles = 0;
    std::map<uint32_t, std::vector<double>> tri_by_level;
    for (const auto& [id, acc] : renderers) {
      json r = {{"id", id},
                {"level", acc.level},
                {"triangles_drawn", acc.triangles},
                {"render_ms", round3(acc.render_ms)},
                {"cpu_ms", round3(acc.cpu_ms)},
                {"bytes_sent", acc.bytes}};
      // The two passes only where a renderer said them: 0 would read as "drew nothing".
      if (acc.partition_triangles) r["partition_triangles"] = *acc.partition_triangles;
      if (acc.band_triangles) r["band_triangles"] = *acc.band_triangles;
      if (acc.viewer) r["viewer"] = *acc.viewer;
      if (acc.pixels) {
        r["pixels"] = *acc.pixels;
        frame_pixels = frame_pixels.value_or(0) + *acc.pixels;
      }
      rj.push_back(std::move(r));
      most_triangles = std::max(most_triangles, acc.triangles);
      frame_bytes += acc.bytes;
      slowest = std::max(slowest, acc.render_ms);
      busiest_cpu = std::max(busiest_cpu, acc.cpu_ms);
      tri_by_level[acc.level].push_back(static_cast<double>(acc.triangles));
      level_renderers[acc.level].insert(id);
    }
    f["renderers"] = std::move(rj);
    if (frame_pixels) f["pixels_drawn"] = *frame_pixels;
    f["renderer_cpu_ms_max"] = renderers.empty() ? json(nullptr) : json(round3(busiest_cpu));
    if (!renderers.empty()) {
      bytes_per_frame.push_back(static_cast<double>(frame_bytes));
      render_ms.push_back(slowest);
      busiest_cpu_ms.push_back(busiest_cpu);
      busiest_triangles.push_back(static_cast<double>(most_triangles));
    }
    for (const auto& [level, tris] : tri_by_level) {
      const double total = std::accumulate(tris.begin(), tris.end(), 0.0);
      level_triangles[level].push_back(total);
      const double mean = total / static_cast<double>(tris.size());
      const double busiest = *std::max_element(tris.begin(), tris.end());
      level_balance[level].push_back(mean > 0 ? busiest / mean : 1.0);
    }
    frames.push_back(std::move(f));
  }

  json summary = json::object();
  summary["frames"] = by_frame.size();
  summary["frames_degraded"] = degraded_frames;
  summary["frames_off_script"] = judged_frames > 0 ? json(off_script_frames) : json(nullptr);
  if (!options.trace.empty()) {
    summary["realtime"] = {
        {"frames", true_gaze_frames},
        {"in_fovea_share", true_gaze_frames > 0
                               ? json(std::round(static_cast<double>(in_fovea_frames) /
                                                 static_cast<double>(true_gaze_frames) * 10000.0) /
                                      10000.0)
                               : json(nullptr)},
        {"gaze_error_deg_p50",
         gaze_error_deg.empty() ? json(nullptr) : json(round3(percentile(gaze_error_deg, 0.5)))},
        {"gaze_error_deg_p99",
         gaze_error_deg.empty() ? json(nullptr) : json(round3(percentile(gaze_error_deg, 0.99)))}};
  }
  const double fmed = median(frame_ms);
  summary["frame_ms_median"] = round3(fmed);
  const double mean = frame_ms.empty() ? 0.0
                                       : std::accumulate(frame_ms.begin(), frame_ms.end(), 0.0) /
                                             static_cast<double>(frame_ms.size());
  summary["frame_ms_mean"] = round3(mean);
  summary["frame_ms_p99"] = round3(percentile(frame_ms, 0.99));
  summary["frame_ms_cv"] = std::round(coefficientOfVariation(frame_ms) * 10000.0) / 10000.0;
  summary["fps"] = fmed > 0 ? round3(1000.0 / fmed) : 0.0;
  summary["composite_ms_median"] = round3(median(composite_ms));
  if (g2p_ms.empty()) {
    summary["gaze_to_photon_ms_p50"] = nullptr;
    summary["gaze_to_photon_ms_p99"] = nullptr;
  } else {
    summary["gaze_to_photon_ms_p50"] = round3(percentile(g2p_ms, 0.5));
    summary["gaze_to_photon_ms_p99"] = round3(percentile(g2p_ms, 0.99));
  }
  if (p2p_ms.empty()) {
    summary["packet_to_photon_ms_p50"] = nullptr;
    summary["packet_to_photon_ms_p99"] = nullptr;
  } else {
    summary["packet_to_photon_ms_p50"] = round3(percentile(p2p_ms, 0.5));
    summary["packet_to_photon_ms_p99"] = round3(percentile(p2p_ms, 0.99));
  }
  if (!stage_ms.empty()) {
    json stages = json::object();
    for (std::string_view name : kStageNames) {
      auto it = stage_ms.find(name);
      if (it == stage_ms.end()) continue;
      stages[std::string(name)] = {{"p50", round3(percentile(it->second, 0.5))},
                                   {"p99", round3(percentile(it->second, 0.99))}};
    }
    summary["stages_ms"] = std::move(stages);
  }
  summary["render_ms_median"] = round3(median(render_ms));
  summary["renderer_cpu_ms_max_median"] = round3(median(busiest_cpu_ms));
  summary["renderer_cpu_ms_max_cv"] =
      std::round(coefficientOfVariation(busiest_cpu_ms) * 10000.0) / 10000.0;
  summary["busiest_triangles_median"] =
      static_cast<uint64_t>(std::round(median(busiest_triangles)));
  summary["bytes_per_frame"] = static_cast<uint64_t>(median(bytes_per_frame));
  summary["quality_changes"] = prev_quality ? json(quality_changes) : json(nullptr);
  json levels = json::array();
  for (const auto& [level, totals] : level_triangles) {
    const double m =
        std::accumulate(totals.begin(), totals.end(), 0.0) / static_cast<double>(totals.size());
    const double mx = *std::max_element(totals.begin(), totals.end());
    const auto& bal = level_balance[level];
    levels.push_back({{"level", level},
                      {"renderers", level_renderers[level].size()},
                      {"triangles_drawn_mean", std::round(m)},
                      {"triangles_max_over_mean", m > 0 ? round3(mx / m) : 1.0},
                      {"renderer_balance", round3(*std::max_element(bal.begin(), bal.end()))}});
  }
  summary["levels"] = std::move(levels);
  if (viewers_max > 0) summary["viewers_max"] = viewers_max;

  out.json = json::object();
  out.json["mode"] = std::string(wall::viewModeName(options.mode));
  out.json["frames"] = std::move(frames);
  out.json["summary"] = std::move(summary);
  return out;
}

std::string summaryLine(const nlohmann::json& s) {
  auto num = [&](const char* key) {
    return s.contains(key) && s[key].is_number() ? s[key].get<double>() : 0.0;
  };
  std::string g2p = s.contains("gaze_to_photon_ms_p50") && s["gaze_to_photon_ms_p50"].is_number()
                        ? fmt::format("gaze-to-photon p50 {:.1f} ms / p99 {:.1f} ms",
                                      num("gaze_to_photon_ms_p50"), num("gaze_to_photon_ms_p99"))
                        : std::string("gaze-to-photon n/a (no device)");
  const std::string off_script =
      s.contains("frames_off_script") && s["frames_off_script"].is_number()
          ? fmt::format(" ({} off-script)", s["frames_off_script"].get<uint64_t>())
          : std::string();
  // A real-time run: how often the fovea held the trace's gaze when the frame reached the wall.
  std::string realtime;
  if (s.contains("realtime") && s["realtime"]["in_fovea_share"].is_number()) {
    const auto& r = s["realtime"];
    realtime = fmt::format("; the trace's gaze at the swap in the fovea in {:.1f}% of {} frames",
                           r["in_fovea_share"].get<double>() * 100, r["frames"].get<uint64_t>());
    if (r["gaze_error_deg_p50"].is_number()) {
      realtime +=
          fmt::format(", {:.2f}° / {:.2f}° from the drawn gaze (p50 / p99)",
                      r["gaze_error_deg_p50"].get<double>(), r["gaze_error_deg_p99"].get<double>());
    }
  }
  return fmt::format("{} frames, median frame {:.1f} ms ({:.1f} fps), {}, {} degraded{}{}",
                     s.value("frames", 0), num("frame_ms_median"), num("fps"), g2p,
                     s.value("frames_degraded", 0), off_script, realtime);
}

std::string stagesLine(const nlohmann::json& s) {
  if (!s.contains("stages_ms") || !s["stages_ms"].is_object() || s["stages_ms"].empty()) return {};
  std::string out = "where the time goes, p50 / p99 ms:";
  for (std::string_view name : kStageNames) {
    const std::string key(name);
    if (!s["stages_ms"].contains(key)) continue;
    const auto& st = s["stages_ms"][key];
    out += fmt::format(" {} {:.1f}/{:.1f}", name, st.value("p50", 0.0), st.value("p99", 0.0));
  }
  return out;
}

}  // namespace metawall::launch

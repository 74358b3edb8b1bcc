// stats.json of a launcher run (the README's "stats.json"): every compositor's per-frame stats
// lines (daemons/compositord/frame_stats_log.h: each a v1::FrameStats, proto/metawall/v1/
// frame_stats.proto, in protobuf's JSON mapping) merged into one record per frame, and a summary.
// Pure: the caller reads the files.
//
// Per frame (field names as docs/ARCHITECTURE.md gives them):
//   number            the frame number
//   gaze_px           [x, y] wall pixels, from the frame's fragments (null when none came); with
//                     several viewers (the lines' viewers), viewer 0's
//   viewports         each level's viewport rectangle in wall pixels: from the renderers'
//                     fragments (origin and scale; size = scale x the tile, or the whole wall in
//                     fullres), else (no fragment of that level reached any compositor) from the
//                     pyramid laid out around gaze_px (wall::layoutPyramid); with several
//                     viewers, viewer 0's (from its renderers alone)
//   frame_ms          the master's swap (release_time_us) minus the previous frame's; null for
//                     the first frame and after a frame the master did not present
//   composite_ms      the slowest compositor's compositing time
//   gaze_to_photon_ms the latest compositor's present time minus the moment the frame's gaze
//                     packet took effect: its arrival at stated, or the frame's grant if that
//                     came later — a frame-locked packet sent ahead of its frame waits at stated
//                     until then (null without a device)
//   packet_to_photon_ms present time minus the packet's arrival at stated, waiting included
//                     (the compositors' gaze_to_photon_us; equals gaze_to_photon_ms for live input)
//   degraded          true when any compositor says so (or a compositor's line is missing)
//   missing_renderers union over compositors
//   renderers         per renderer that sent anything: id, level, triangles_drawn, render_ms,
//                     cpu_ms (its process's CPU time for the frame, every thread), and
//                     bytes_sent = its fragment bytes summed over compositors, pixels = its
//                     drawn pixels summed over compositors (renderer pixels; left out for lines
//                     without them); and where its
//                     lines say them, partition_triangles and band_triangles (the triangles of
//                     its partition pass and of its seam-band pass, which triangles_drawn sums;
//                     like it, the max over compositors), left out for lines without them;
//                     viewer, the viewer whose pyramid it drew, where its lines say one
//   pixels_drawn      the renderers' drawn pixels summed (renderer pixels; left out when no
//                     line says them)
//   renderer_cpu_ms_max the busiest renderer's cpu_ms: the frame's time on a wall with a node
//                     per renderer, drawing only (null without renderers)
//   compositors       how many compositors reported the frame
//   lod               "cluster" or "exact", the master's line's "lod"
//   tau_px            [t0, t1, ...] the master's line's tau in pixels per level, level 0 first
//   quality           the governor's step of the frame (0 = full quality), the master's line's
//                     "quality_step"
//                     These three are the master's alone (it governs the frame) and each is left
//                     out, not defaulted, when the master's line lacks it (older lines, a frame
//                     the master did not present, an empty tau_px).
//   state_frame       HandheldPacket.frame of the state the frame was drawn with (the smallest
//                     over compositors; left out when no line says it)
//   true_gaze_px      real-time runs (StatsMergeOptions::trace): [x, y] wall pixels, where the
//                     trace's gaze was at the frame's swap (the latest compositor's present
//                     time): its newest row by then; left out before the trace began
//   gaze_error_deg    real-time runs: the angle, at the viewer, between the gaze the frame was
//                     drawn for (gaze_px) and true_gaze_px (wall::gazeAngleDeg)
//   true_gaze_in_fovea real-time runs: true_gaze_px lies inside the level-0 viewport less its
//                     seam band (border_band_px on each side): the viewer saw full detail
//   stages_ms         where the frame's time went, ms: along its critical renderer (the one
//                     whose fragment reached the compositor that presented last the latest;
//                     critical_renderer is its id), each stage from one point to the next:
//                       to_stated  the device's send (on stated's clock, by stated's estimate
//                                  of the device's) to stated's arrival
//                       at_stated  arrival to the latch of the frame's snapshot (a frame-locked
//                                  packet waits here for its frame)
//                       to_render  latch to the renderer starting to draw
//                       render     drawing, until the GPU finished
//                       readback   reading the pixels back
//                       encode     encoding the fragments and handing them to the streams
//                       transfer   to the compositor having the whole fragment
//                       composite  to the frame composited (waiting for the frame before it
//                                  included)
//                       release    to the master's swap release reaching that compositor
//                                  (the barrier: every compositor composited the frame, and
//                                  the frame before it was released)
//                       scanout    to the photons: the sinks showed (or wrote) the frame
//                     They add up to the send-to-photon time. A stage whose end points one of
//                     the lines lacks (no device, no snapshot, older lines) is left out, and so
//                     is stages_ms for a frame without the renderers' times.
//   off_script        frame-locked runs, where state_frame is known: true when it is not the
//                     script's frame for this frame (frame N expects N, or the script's last
//                     frame after it; StatsMergeOptions::script_frames); such a frame is
//                     degraded too. Left out for a frame not judged
//   viewers           several viewers (WallFile.max_viewers above 1; left out when the lines
//                     carry none, as with max_viewers 1): the frame's viewers as the master's
//                     line names them (else another compositor's), viewer index = position,
//                     each {device (null without one), gaze_px [x, y] (null when not finite),
//                     served (its gaze drawn at full detail), viewports (one per level that a
//                     renderer of this viewer drew, level ascending, shaped as the frame's
//                     viewports), renderers (the ids of the frame's renderers of this viewer,
//                     ascending; a renderer that names no viewer counts as viewer 0's)}
// Summary: frames, frames_degraded (off-script frames included), frames_off_script (null when
// no frame was judged: not frame-locked, or lines without state_frame), frame_ms_median / _mean /
// _p99 / _cv (standard deviation over mean), fps (1000 / median), composite_ms_median,
// gaze_to_photon_ms_p50 / _p99 (nearest rank), packet_to_photon_ms_p50 / _p99, render_ms_median
// (per frame, the slowest renderer), renderer_cpu_ms_max_median / _cv (of the frames'
// renderer_cpu_ms_max), busiest_triangles_median (of the frame's largest triangles_drawn of one
// renderer: what bounds a geometry-bound node's frame), bytes_per_frame (median of the frame's
// bytes over all renderers), quality_changes (frames whose quality differs from the last earlier
// frame that has one; null when no frame has a quality), and per level: renderers,
// triangles_drawn_mean (the level's triangles per frame, mean over frames) and
// triangles_max_over_mean (max over frames of that total, over its mean: 1.0 is perfectly flat),
// renderer_balance (max over frames of the busiest renderer of the level over the level's mean per
// renderer), stages_ms: {stage: {p50, p99}} over the frames that have the stage. Real-time runs
// add realtime: frames (those with a true gaze), in_fovea_share (of
// those, the share with true_gaze_in_fovea), gaze_error_deg_p50 / _p99 (the trace is viewer
// 0's). Runs of several viewers add viewers_max: the most viewers any frame had (left out when
// no frame had viewers).
#pragma once

#include <array>
#include <cstdint>
#include <string>
#include <string_view>
#include <vector>

#include <nlohmann/json.hpp>

#include "metawall/core/result.h"
#include "metawall/wall/frame_view.h"
#include "metawall/wall/geometry.h"

namespace metawall::launch {

// The stages of stages_ms, in the order the gaze passes them.
inline constexpr std::array<std::string_view, 10> kStageNames = {
    "to_stated", "at_stated", "to_render", "render",  "readback",
    "encode",    "transfer",  "composite", "release", "scanout"};

struct StatsMergeOptions {
  wall::ViewMode mode = wall::ViewMode::kFoveated;  // stats.json "mode": its viewModeName
  wall::WallGeometry geometry;
  std::vector<int> scales;  // the wall's level scales (wall::levelScales)
  uint32_t master = 0;      // the compositor whose swaps time the frames
  // A frame-locked run (every launcher run is one): each frame whose state_frame is known is
  // judged against the script. Frame N expects min(N, script_frames), as the handheld sends its
  // last frame's packet for every frame after it (handheld/ path.h): script_frames is the frame
  // the handheld's path ends on (a gaze script's rows, the orbit's --frames). 0: not known; then
  // frame N expects N, and past the newest state_frame of the run only frames without a
  // frame-locked state (0) are judged, as the path may have ended there (a short script in a
  // longer run). That misses only a run's last frames when every one of them showed an older
  // frame's state (stated away until the end).
  bool frame_locked = true;
  uint64_t script_frames = 0;
  // A run played in real time (metawall-launch --realtime): the gaze trace the handheld played
  // (its rows' times, seconds from its start, and gazes, normalized) and the wall-clock instant
  // of its time 0 (microseconds since the Unix epoch). Each frame then records where the trace's
  // gaze was at its swap; empty: not such a run.
  struct TraceRow {
    double t_s = 0, x = 0.5, y = 0.5;
  };
  std::vector<TraceRow> trace;
  uint64_t trace_start_us = 0;
  int border_band_px = 0;  // the wall's seam band, which the fovea's usable part leaves out
};

// What one compositor wrote: its id and its stats lines, in file order.
struct CompositorStats {
  uint32_t compositor = 0;
  std::vector<std::string> lines;
};

struct MergedStats {
  nlohmann::json json;           // {"mode":..., "frames":[...], "summary":{...}}
  size_t skipped_lines = 0;      // lines that were not a stats object (a cut last line)
  std::vector<uint64_t> frames;  // the frame numbers, ascending
};

// Merges the compositors' lines, each read with JsonStringToMessage (unknown fields ignored). A
// line that is not a FrameStats message or has no frame number is skipped and counted (a compositor
// killed mid-write leaves at most a partial last line); a frame that appears twice for one
// compositor (a restarted compositor) keeps the later line.
MergedStats mergeStats(const StatsMergeOptions& options, const std::vector<CompositorStats>& input);

// Percentile of `values` by nearest rank (p in (0, 1]); 0 for no values. Sorts a copy.
double percentile(std::vector<double> values, double p);
// Median (mean of the middle two for an even count); 0 for no values.
double median(std::vector<double> values);
// Population coefficient of variation (standard deviation over mean); 0 for no values.
double coefficientOfVariation(const std::vector<double>& values);

// "120 frames, median frame 41.2 ms (24.3 fps), gaze-to-photon p50 63.0 ms / p99 88.1 ms,
// 2 degraded" from a merged summary; "..., 2 degraded (1 off-script)" where the summary has
// frames_off_script.
std::string summaryLine(const nlohmann::json& summary);
// "where the time goes, p50 / p99 ms: to_stated 0.1/0.3 at_stated 2.0/9.1 ..." from a merged
// summary's stages_ms; empty without them.
std::string stagesLine(const nlohmann::json& summary);

}  // namespace metawall::launch

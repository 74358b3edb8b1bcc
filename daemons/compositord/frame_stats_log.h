// FrameStatsLog: the per-frame stats of one compositor as JSON lines, for the launcher's
// stats.json (the README's "stats.json"). Each line is a v1::FrameStats message
// (proto/metawall/v1/frame_stats.proto) in protobuf's JSON mapping. One line per presented frame,
// appended and flushed as the frame is presented, so that a reader (or a killed run) sees only
// whole lines; the file is truncated when opened, so one run writes one file.
#pragma once

#include <cstdint>
#include <cstdio>
#include <optional>
#include <string>
#include <vector>

#include "metawall/core/result.h"
#include "metawall/v1/frame_stats.pb.h"

namespace metawall::compositord {

// What one compositor knows of one frame once it is presented.
struct FrameStats {
  struct Renderer {
    uint32_t id = 0;
    uint32_t level = 0;
    uint32_t render_us = 0;
    uint64_t triangles_drawn = 0;
    uint64_t bytes = 0;  // serialized fragment bytes this compositor got from it
    // Its viewport (Fragment fields 4-6): origin in wall pixels and scale s; the size is s x the
    // tile size (foveated) or the whole wall (fullres).
    int32_t viewport_x = 0;
    int32_t viewport_y = 0;
    uint32_t scale = 1;
    uint32_t cpu_us = 0;           // its CPU time for the frame (Fragment field 18)
    uint64_t band_triangles = 0;   // of triangles_drawn, the seam band's pass (Fragment field 19)
    v1::FrameTimes times;          // its fragment's path (Fragment field 24)
    uint64_t arrival_time_us = 0;  // this compositor's wall clock when its fragment was whole
    // Several viewers: the viewer whose pyramid it drew (Fragment.viewer); none with one viewer.
    std::optional<uint32_t> viewer;
    uint64_t pixels = 0;  // the drawn pixels of its fragment (its runs' pixels)
  };
  uint64_t frame = 0;
  uint32_t compositor = 0;
  bool degraded = false;
  std::vector<uint32_t> missing_renderers;  // ascending
  // The master's line only: compositors the swap barrier released the frame without, ascending.
  std::vector<uint32_t> missing_compositors;
  double composite_ms = 0;
  uint64_t bytes_in = 0;  // fragment bytes of this frame
  // SwapRelease receipt time minus the master's release time (both wall clock), µs; the master's
  // own is about 0. Compositors' skews side by side give the spread of one frame's swap.
  int64_t skew_us = 0;
  uint64_t release_time_us = 0;  // master's clock at release
  double present_ms = 0;         // time the sinks took
  // This compositor's wall clock (µs since the Unix epoch) once the sinks presented the frame.
  uint64_t present_time_us = 0;
  // Its wall clock once it had composited the frame.
  uint64_t composite_done_time_us = 0;
  // Its wall clock when the frame was granted (the master) or the grant arrived (the others);
  // 0 when unknown. A frame-locked packet queued at stated ahead of its frame takes effect only
  // from the grant on (the launcher's gaze-to-photon for such runs, tools/launch stats_merge.h).
  uint64_t grant_time_us = 0;
  // The frame's gaze in wall pixels, from the fragment with the newest gaze_arrival_time_us
  // (Fragment fields 15-17); has_gaze is false when no fragment arrived.
  bool has_gaze = false;
  double gaze_x_px = 0, gaze_y_px = 0;
  // When stated accepted the gaze device's packet of this frame (stated's wall clock), the
  // newest among the frame's fragments; 0 when no fragment names one (no device).
  uint64_t gaze_arrival_time_us = 0;
  // HandheldPacket.frame of the state the frame was drawn with (Fragment.state_frame), the
  // smallest among its fragments; has_state_frame is false when no fragment arrived.
  bool has_state_frame = false;
  uint64_t state_frame = 0;
  std::vector<Renderer> renderers;  // that sent a fragment, ascending id
  // The LOD the frame was drawn with, from its fragments: the cluster cut (else the exact LOD),
  // the governor's quality step, and tau per level (index = level; 0 for a level none sent).
  bool cluster_lod = false;
  uint32_t quality_step = 0;
  std::vector<double> tau_px;
  // Several viewers: the frame's viewers as its fragments name them (Fragment.viewers); empty with
  // one viewer. The frame's gaze is then viewer 0's.
  std::vector<v1::FrameViewer> viewers;
};

// Gaze-to-photon latency: present_time_us - gaze_arrival_time_us of `stats`, µs (negative only
// when the two hosts' clocks disagree); nullopt when gaze_arrival_time_us is 0. The line's
// gaze_to_photon_us, and each renderer's partition_triangles (triangles_drawn less the band's),
// are derived from the fields above when it is formatted.
std::optional<int64_t> gazeToPhotonUs(const FrameStats& stats);

// The message of one line. Counts and byte sizes saturate at the message's 32 bits; times keep
// theirs. Doubles are rounded as the lines always had them (composite_ms and present_ms to 1 µs,
// gaze_px to 0.1 px, tau_px to 4 significant digits), so the merged stats.json reads the same.
// gaze_px is empty without has_gaze; gaze_to_photon_us is unset without a value.
v1::FrameStats toProto(const FrameStats& stats);

// One line's text, no newline: toProto(stats) in protobuf's JSON mapping with the proto's field
// names and every field printed (64-bit integers as strings, non-finite doubles as "NaN" or
// "Infinity"; an unset gaze_to_photon_us, and state_frame without has_state_frame, are left out):
// {"frame":"3","compositor":0,"degraded":true,"missing_renderers":[2],"composite_ms":0.41,
//  "bytes_in":12345,"skew_us":"12","release_time_us":"...","present_ms":1.2,...,
//  "gaze_px":[96,72],...,"gaze_to_photon_us":"5123","lod":"cluster","quality_step":0,
//  "tau_px":[0.5,0.62,0.41],"renderers":[{"id":0,"level":0,...,"band_triangles":0}],
//  "state_frame":"3"}
std::string formatFrameStats(const FrameStats& stats);

class FrameStatsLog {
 public:
  // Creates or truncates `path`. Errors name the file.
  static core::Result<FrameStatsLog> open(const std::string& path);
  FrameStatsLog(FrameStatsLog&& other) noexcept;
  FrameStatsLog& operator=(FrameStatsLog&& other) noexcept;
  ~FrameStatsLog();

  // Appends one line and flushes it.
  core::Status append(const FrameStats& stats);

 private:
  FrameStatsLog(std::FILE* file, std::string path) : file_(file), path_(std::move(path)) {}
  std::FILE* file_ = nullptr;
  std::string path_;
};

}  // namespace metawall::compositord

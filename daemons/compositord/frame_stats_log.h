// FrameStatsLog: the per-frame stats of one compositor as JSON lines, for the launcher's
// stats.json (DESIGN.md "metawall-launch"). One line per presented frame, appended and flushed as
// the frame is presented, so that a reader (or a killed run) sees only whole lines; the file is
// truncated when opened, so one run writes one file.
#pragma once

#include <cstdint>
#include <cstdio>
#include <string>
#include <vector>

#include "metawall/core/result.h"

namespace metawall::compositord {

// What one compositor knows of one frame once it is presented.
struct FrameStats {
  struct Renderer {
    uint32_t id = 0;
    uint32_t level = 0;
    uint32_t render_us = 0;
    uint64_t triangles_drawn = 0;
    uint64_t bytes = 0;  // serialized fragment bytes this compositor got from it
  };
  uint64_t frame = 0;
  uint32_t compositor = 0;
  bool degraded = false;
  std::vector<uint32_t> missing_renderers;  // ascending
  double composite_ms = 0;
  uint64_t bytes_in = 0;  // fragment bytes of this frame
  // SwapRelease receipt time minus the master's release time (both wall clock), µs; the master's
  // own is about 0. Compositors' skews side by side give the spread of one frame's swap.
  int64_t skew_us = 0;
  uint64_t release_time_us = 0;     // master's clock at release
  double present_ms = 0;            // time the sinks took
  std::vector<Renderer> renderers;  // that sent a fragment, ascending id
};

// One JSON object, no newline:
// {"frame":3,"compositor":0,"degraded":true,"missing_renderers":[2],"composite_ms":0.41,
//  "bytes_in":12345,"skew_us":12,"release_time_us":...,"present_ms":1.2,
//  "renderers":[{"id":0,"level":0,"render_us":0,"triangles_drawn":0,"bytes":6000}]}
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

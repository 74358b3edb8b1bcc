#include "frame_stats_log.h"

#include <algorithm>
#include <cerrno>
#include <cmath>
#include <cstring>
#include <utility>

#include <fmt/format.h>

namespace metawall::compositord {

std::optional<int64_t> FrameStats::gazeToPhotonUs() const {
  if (gaze_arrival_time_us == 0) return std::nullopt;
  return static_cast<int64_t>(present_time_us) - static_cast<int64_t>(gaze_arrival_time_us);
}

std::string formatFrameStats(const FrameStats& s) {
  // A float from the network may be NaN or infinite, which JSON cannot hold.
  auto number = [](double v) {
    return std::isfinite(v) ? fmt::format("{:.1f}", v) : std::string("null");
  };
  const auto g2p = s.gazeToPhotonUs();
  std::vector<std::string> taus;
  for (double t : s.tau_px) taus.push_back(std::isfinite(t) ? fmt::format("{:.4g}", t) : "null");
  std::string out = fmt::format(
      "{{\"frame\":{},\"compositor\":{},\"degraded\":{},\"missing_renderers\":[{}],"
      "\"composite_ms\":{:.3f},\"bytes_in\":{},\"skew_us\":{},\"release_time_us\":{},"
      "\"present_ms\":{:.3f},\"present_time_us\":{},\"grant_time_us\":{},\"gaze_px\":{},"
      "\"gaze_arrival_time_us\":{},\"gaze_to_photon_us\":{},\"lod\":\"{}\",\"quality_step\":{},"
      "\"tau_px\":[{}],\"renderers\":[",
      s.frame, s.compositor, s.degraded ? "true" : "false", fmt::join(s.missing_renderers, ","),
      s.composite_ms, s.bytes_in, s.skew_us, s.release_time_us, s.present_ms, s.present_time_us,
      s.grant_time_us,
      s.has_gaze ? fmt::format("[{},{}]", number(s.gaze_x_px), number(s.gaze_y_px))
                 : std::string("null"),
      s.gaze_arrival_time_us, g2p ? std::to_string(*g2p) : std::string("null"),
      s.cluster_lod ? "cluster" : "exact", s.quality_step, fmt::join(taus, ","));
  for (size_t i = 0; i < s.renderers.size(); ++i) {
    const auto& r = s.renderers[i];
    out += fmt::format(
        "{}{{\"id\":{},\"level\":{},\"render_us\":{},\"triangles_drawn\":{},\"bytes\":{},"
        "\"viewport_x\":{},\"viewport_y\":{},\"scale\":{},\"cpu_us\":{},"
        "\"partition_triangles\":{},\"band_triangles\":{}}}",
        i == 0 ? "" : ",", r.id, r.level, r.render_us, r.triangles_drawn, r.bytes, r.viewport_x,
        r.viewport_y, r.scale, r.cpu_us,
        r.triangles_drawn - std::min(r.band_triangles, r.triangles_drawn), r.band_triangles);
  }
  out += "]}";
  return out;
}

core::Result<FrameStatsLog> FrameStatsLog::open(const std::string& path) {
  std::FILE* file = std::fopen(path.c_str(), "w");
  if (file == nullptr) {
    return core::Error(fmt::format("{}: cannot create: {}", path, std::strerror(errno)));
  }
  return FrameStatsLog(file, path);
}

FrameStatsLog::FrameStatsLog(FrameStatsLog&& other) noexcept
    : file_(std::exchange(other.file_, nullptr)), path_(std::move(other.path_)) {}

FrameStatsLog& FrameStatsLog::operator=(FrameStatsLog&& other) noexcept {
  if (this != &other) {
    if (file_ != nullptr) std::fclose(file_);
    file_ = std::exchange(other.file_, nullptr);
    path_ = std::move(other.path_);
  }
  return *this;
}

FrameStatsLog::~FrameStatsLog() {
  if (file_ != nullptr) std::fclose(file_);
}

core::Status FrameStatsLog::append(const FrameStats& stats) {
  std::string line = formatFrameStats(stats);
  line += '\n';
  if (std::fwrite(line.data(), 1, line.size(), file_) != line.size() || std::fflush(file_) != 0) {
    return core::Error(fmt::format("{}: write failed: {}", path_, std::strerror(errno)));
  }
  return {};
}

}  // namespace metawall::compositord

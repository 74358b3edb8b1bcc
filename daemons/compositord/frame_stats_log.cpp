#include "frame_stats_log.h"

#include <algorithm>
#include <cerrno>
#include <cmath>
#include <cstdlib>
#include <cstring>
#include <string_view>
#include <utility>

#include <fmt/format.h>
#include <google/protobuf/util/json_util.h>

namespace metawall::compositord {

namespace {

uint32_t saturate32(uint64_t v) {
  return static_cast<uint32_t>(std::min<uint64_t>(v, UINT32_MAX));
}

// The value a line printed with `format` had, so that rounding stays what it was when the lines
// were written by hand. A non-finite value is kept as it is.
double rounded(double v, std::string_view format) {
  if (!std::isfinite(v)) return v;
  return std::strtod(fmt::format(fmt::runtime(format), v).c_str(), nullptr);
}

}  // namespace

std::optional<int64_t> gazeToPhotonUs(const FrameStats& s) {
  if (s.gaze_arrival_time_us == 0) return std::nullopt;
  return static_cast<int64_t>(s.present_time_us) - static_cast<int64_t>(s.gaze_arrival_time_us);
}

v1::FrameStats toProto(const FrameStats& s) {
  v1::FrameStats m;
  m.set_frame(s.frame);
  m.set_compositor(s.compositor);
  m.set_degraded(s.degraded);
  for (uint32_t r : s.missing_renderers) m.add_missing_renderers(r);
  for (uint32_t c : s.missing_compositors) m.add_missing_compositors(c);
  m.set_composite_ms(rounded(s.composite_ms, "{:.3f}"));
  m.set_bytes_in(saturate32(s.bytes_in));
  m.set_skew_us(s.skew_us);
  m.set_release_time_us(s.release_time_us);
  m.set_present_ms(rounded(s.present_ms, "{:.3f}"));
  m.set_present_time_us(s.present_time_us);
  m.set_grant_time_us(s.grant_time_us);
  m.set_composite_done_time_us(s.composite_done_time_us);
  if (s.has_gaze) {
    m.add_gaze_px(rounded(s.gaze_x_px, "{:.1f}"));
    m.add_gaze_px(rounded(s.gaze_y_px, "{:.1f}"));
  }
  m.set_gaze_arrival_time_us(s.gaze_arrival_time_us);
  if (const auto g2p = gazeToPhotonUs(s)) m.set_gaze_to_photon_us(*g2p);
  m.set_lod(s.cluster_lod ? "cluster" : "exact");
  m.set_quality_step(s.quality_step);
  if (s.has_state_frame) m.set_state_frame(s.state_frame);
  for (double t : s.tau_px) m.add_tau_px(rounded(t, "{:.4g}"));
  for (const auto& r : s.renderers) {
    auto* out = m.add_renderers();
    out->set_id(r.id);
    out->set_level(r.level);
    out->set_render_us(r.render_us);
    out->set_triangles_drawn(saturate32(r.triangles_drawn));
    out->set_bytes(saturate32(r.bytes));
    out->set_viewport_x(r.viewport_x);
    out->set_viewport_y(r.viewport_y);
    out->set_scale(r.scale);
    out->set_cpu_us(r.cpu_us);
    // triangles_drawn sums the two passes; a band count above it (a bad fragment) leaves none.
    out->set_partition_triangles(
        saturate32(r.triangles_drawn - std::min(r.band_triangles, r.triangles_drawn)));
    out->set_band_triangles(saturate32(r.band_triangles));
    *out->mutable_times() = r.times;
    out->set_arrival_time_us(r.arrival_time_us);
    if (r.viewer) out->set_viewer(*r.viewer);
    out->set_pixels(saturate32(r.pixels));
  }
  m.mutable_viewers()->Assign(s.viewers.begin(), s.viewers.end());
  return m;
}

std::string formatFrameStats(const FrameStats& s) {
  google::protobuf::util::JsonPrintOptions options;
  options.preserve_proto_field_names = true;
  options.always_print_primitive_fields = true;
  std::string out;
  // Printing a message we built cannot fail (no Any, no unknown enum values); an empty line
  // would be skipped by every reader, as a cut line is.
  if (!google::protobuf::util::MessageToJsonString(toProto(s), &out, options).ok()) out.clear();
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

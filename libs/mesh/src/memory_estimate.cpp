#include "metawall/mesh/memory_estimate.h"

#include <algorithm>
#include <cctype>
#include <cmath>
#include <limits>

#include <fmt/format.h>

#include "metawall/core/text.h"

namespace metawall::mesh {
namespace {

using core::Error;
using core::Result;
using core::Status;

constexpr uint64_t kSaturated = std::numeric_limits<uint64_t>::max();

uint64_t mul(uint64_t a, uint64_t b) {
  uint64_t r = 0;
  return __builtin_mul_overflow(a, b, &r) ? kSaturated : r;
}

uint64_t add(uint64_t a, uint64_t b) {
  uint64_t r = 0;
  return __builtin_add_overflow(a, b, &r) ? kSaturated : r;
}

// 1234567 -> "1,234,567": counts in messages are read by people.
std::string withCommas(uint64_t value) {
  const std::string digits = std::to_string(value);
  std::string out;
  for (size_t i = 0; i < digits.size(); ++i) {
    if (i > 0 && (digits.size() - i) % 3 == 0) out += ',';
    out += digits[i];
  }
  return out;
}

std::string parts(const MemoryEstimate& e) {
  if (e.sample_bytes == 0 && e.extraction_bytes == 0) {
    return fmt::format("the LOD build of {} triangles", withCommas(e.triangles));
  }
  return fmt::format(
      "{} of samples as 32-bit floats and {} to extract a surface of about {} triangles, then {} "
      "for the LOD build",
      formatBytes(e.sample_bytes), formatBytes(e.extraction_bytes), withCommas(e.triangles),
      formatBytes(e.lod_bytes));
}

}  // namespace

uint64_t MemoryEstimate::peakBytes() const {
  return std::max(add(sample_bytes, extraction_bytes), lod_bytes);
}

MemoryEstimate estimateVolumeMemory(glm::ivec3 dims, unsigned threads) {
  const uint64_t nx = static_cast<uint64_t>(std::max(dims.x, 1));
  const uint64_t ny = static_cast<uint64_t>(std::max(dims.y, 1));
  const uint64_t nz = static_cast<uint64_t>(std::max(dims.z, 1));
  const uint64_t samples = mul(mul(nx, ny), nz);
  const uint64_t cells = mul(mul(nx - 1, ny - 1), nz - 1);
  const uint64_t faces = add(add(mul(nx, ny), mul(ny, nz)), mul(nz, nx));
  MemoryEstimate e;
  e.sample_bytes = mul(samples, kVolumeBytesPerSample);
  e.triangles =
      std::min(mul(faces, kSurfaceTrianglesPerFaceSample), mul(cells, kMaxTrianglesPerCell));
  e.extraction_bytes =
      add(mul(mul(std::max(threads, 1u), mul(nx, ny)), kExtractionScratchBytesPerSliceSample),
          mul(e.triangles, kExtractionBytesPerTriangle));
  e.lod_bytes = mul(e.triangles, kLodBuildBytesPerTriangle);
  return e;
}

MemoryEstimate estimateMeshMemory(uint64_t triangles) {
  MemoryEstimate e;
  e.triangles = triangles;
  e.lod_bytes = mul(triangles, kLodBuildBytesPerTriangle);
  return e;
}

Status checkMemory(std::string_view what, const MemoryEstimate& estimate,
                   const MemoryLimits& limits) {
  const uint64_t peak = estimate.peakBytes();
  if (limits.available_bytes && peak > *limits.available_bytes) {
    return Error(fmt::format("{}: needs about {} ({}), more than the {} available (MemAvailable)",
                             what, formatBytes(peak), parts(estimate),
                             formatBytes(*limits.available_bytes)));
  }
  if (limits.cap_bytes > 0 && peak > limits.cap_bytes) {
    std::string available;
    if (limits.available_bytes) {
      available = fmt::format(" ({} available)", formatBytes(*limits.available_bytes));
    }
    return Error(fmt::format("{}: needs about {} ({}), more than the {} of {}{}{}", what,
                             formatBytes(peak), parts(estimate), formatBytes(limits.cap_bytes),
                             limits.cap_name, available, limits.cap_hint));
  }
  return {};
}

std::optional<uint64_t> parseMemAvailable(std::string_view meminfo) {
  constexpr std::string_view kKey = "MemAvailable:";
  size_t at = 0;
  while (at < meminfo.size()) {
    const size_t end = std::min(meminfo.find('\n', at), meminfo.size());
    const std::string_view line = meminfo.substr(at, end - at);
    at = end + 1;
    if (!line.starts_with(kKey)) continue;
    const auto words = core::splitWords(line.substr(kKey.size()));
    if (words.size() != 2 || words[1] != "kB") return std::nullopt;
    const auto kb = core::parseInt<uint64_t>(words[0]);
    if (!kb || *kb > (kSaturated >> 10)) return std::nullopt;
    return *kb << 10;
  }
  return std::nullopt;
}

std::string formatBytes(uint64_t bytes) {
  constexpr double kKiB = 1024.0;
  const double b = static_cast<double>(bytes);
  if (b >= kKiB * kKiB * kKiB * kKiB)
    return fmt::format("{:.1f} TiB", b / (kKiB * kKiB * kKiB * kKiB));
  if (b >= kKiB * kKiB * kKiB) return fmt::format("{:.1f} GiB", b / (kKiB * kKiB * kKiB));
  if (b >= kKiB * kKiB) return fmt::format("{:.1f} MiB", b / (kKiB * kKiB));
  if (b >= kKiB) return fmt::format("{:.1f} KiB", b / kKiB);
  return fmt::format("{} B", bytes);
}

Result<uint64_t> parseByteSize(std::string_view text) {
  const std::string_view t = core::trim(text);
  size_t unit_at = 0;
  while (unit_at < t.size() &&
         (std::isdigit(static_cast<unsigned char>(t[unit_at])) != 0 || t[unit_at] == '.')) {
    ++unit_at;
  }
  const std::string unit = core::lowerAscii(t.substr(unit_at));
  double scale = 1.0;
  if (!unit.empty()) {
    const std::string_view suffix = std::string_view(unit).substr(1);
    const size_t power = std::string_view("kmgt").find(unit[0]);
    if (power == std::string_view::npos || !(suffix.empty() || suffix == "b" || suffix == "ib")) {
      return Error(fmt::format("'{}' is not a size (bytes, or a number with K, M, G or T)", text));
    }
    scale = std::pow(1024.0, static_cast<double>(power + 1));
  }
  const auto number = core::parseDouble(t.substr(0, unit_at));
  if (!number || !std::isfinite(*number) || *number < 0) {
    return Error(fmt::format("'{}' is not a size (bytes, or a number with K, M, G or T)", text));
  }
  const double bytes = std::floor(*number * scale);
  // 2^64 is the first double that does not fit.
  if (bytes >= 18446744073709551616.0) return Error(fmt::format("'{}' is too large", text));
  return static_cast<uint64_t>(bytes);
}

}  // namespace metawall::mesh

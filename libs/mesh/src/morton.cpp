#include "metawall/mesh/morton.h"

#include <array>
#include <cmath>
#include <cstddef>
#include <limits>
#include <utility>

#include <glm/common.hpp>

namespace metawall::mesh {
namespace {

constexpr uint32_t kAxisMax = (1u << kMortonBitsPerAxis) - 1;

// Spreads the low 21 bits of v so that bit i lands on bit 3·i.
uint64_t spreadBits3(uint32_t v) {
  uint64_t x = v & kAxisMax;
  x = (x | x << 32) & 0x001f00000000ffffull;
  x = (x | x << 16) & 0x001f0000ff0000ffull;
  x = (x | x << 8) & 0x100f00f00f00f00full;
  x = (x | x << 4) & 0x10c30c30c30c30c3ull;
  x = (x | x << 2) & 0x1249249249249249ull;
  return x;
}

// Maps v in [lo, hi] to [0, kAxisMax]. Doubles so that neither hi − lo nor the quotient overflow
// for any pair of finite floats; every non-finite or degenerate case lands on 0 or kAxisMax
// instead of reaching an undefined float-to-integer conversion.
uint32_t quantize(float v, float lo, float hi) {
  const double extent = static_cast<double>(hi) - static_cast<double>(lo);
  if (!(extent > 0.0)) return 0;  // degenerate, inverted or NaN bounds
  const double t = (static_cast<double>(v) - static_cast<double>(lo)) / extent;
  if (!(t > 0.0)) return 0;  // below the bounds, or NaN
  if (t >= 1.0) return kAxisMax;
  return static_cast<uint32_t>(t * kAxisMax);
}

bool isFinite(glm::vec3 p) { return std::isfinite(p.x) && std::isfinite(p.y) && std::isfinite(p.z); }

}  // namespace

uint64_t mortonCode3(glm::vec3 p, const Bounds& b) {
  return spreadBits3(quantize(p.x, b.min.x, b.max.x)) |
         spreadBits3(quantize(p.y, b.min.y, b.max.y)) << 1 |
         spreadBits3(quantize(p.z, b.min.z, b.max.z)) << 2;
}

std::vector<uint32_t> mortonOrderTriangles(const TriangleMesh& mesh) {
  const size_t triangle_count = mesh.triangleCount();
  const size_t vertex_count = mesh.positions.size();
  const uint32_t* indices = mesh.indices.data();
  const glm::vec3* positions = mesh.positions.data();

  // The centroid of triangle t, or false when it has none (bad index, non-finite corner).
  auto centroid = [&](size_t t, glm::vec3& c) {
    const uint32_t a = indices[3 * t], b = indices[3 * t + 1], d = indices[3 * t + 2];
    if (a >= vertex_count || b >= vertex_count || d >= vertex_count) return false;
    c = (positions[a] + positions[b] + positions[d]) * (1.0f / 3.0f);
    return isFinite(c);
  };

  // Pass 1: bounds of the centroids. Recomputing each centroid in pass 2 is cheaper than storing
  // 12 bytes per triangle.
  constexpr float kInf = std::numeric_limits<float>::infinity();
  Bounds bounds{glm::vec3(kInf), glm::vec3(-kInf)};
  for (size_t t = 0; t < triangle_count; ++t) {
    glm::vec3 c;
    if (!centroid(t, c)) continue;
    bounds.min = glm::min(bounds.min, c);
    bounds.max = glm::max(bounds.max, c);
  }

  // Pass 2: keys, and the digit histograms of the radix sort in the same sweep.
  constexpr int kDigitBits = 11;
  constexpr int kPasses = (3 * kMortonBitsPerAxis + kDigitBits - 1) / kDigitBits;  // 6
  constexpr size_t kBuckets = size_t{1} << kDigitBits;
  std::vector<std::array<size_t, kBuckets>> histograms(kPasses);
  for (auto& h : histograms) h.fill(0);

  std::vector<uint64_t> keys(triangle_count), keys_tmp(triangle_count);
  std::vector<uint32_t> order(triangle_count), order_tmp(triangle_count);
  for (size_t t = 0; t < triangle_count; ++t) {
    glm::vec3 c;
    const uint64_t key = centroid(t, c) ? mortonCode3(c, bounds) : 0;
    keys[t] = key;
    order[t] = static_cast<uint32_t>(t);
    for (int p = 0; p < kPasses; ++p) ++histograms[p][(key >> (p * kDigitBits)) & (kBuckets - 1)];
  }

  // LSD radix sort: each pass is stable and the initial order is by index, so equal codes stay
  // ordered by triangle index. A pass whose digit is the same for every key is skipped.
  for (int p = 0; p < kPasses; ++p) {
    auto& histogram = histograms[p];
    bool trivial = false;
    for (size_t count : histogram) {
      if (count == triangle_count) trivial = true;
    }
    if (trivial || triangle_count == 0) continue;
    size_t offset = 0;
    for (size_t& count : histogram) offset += std::exchange(count, offset);
    const int shift = p * kDigitBits;
    for (size_t i = 0; i < triangle_count; ++i) {
      const uint64_t key = keys[i];
      const size_t at = histogram[(key >> shift) & (kBuckets - 1)]++;
      keys_tmp[at] = key;
      order_tmp[at] = order[i];
    }
    keys.swap(keys_tmp);
    order.swap(order_tmp);
  }
  return order;
}

}  // namespace metawall::mesh

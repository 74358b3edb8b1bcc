#include "metawall/mesh/morton.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <cstddef>
#include <limits>
#include <memory>
#include <utility>

#include <glm/common.hpp>

#include "metawall/core/parallel_for.h"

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

bool isFinite(glm::vec3 p) {
  return std::isfinite(p.x) && std::isfinite(p.y) && std::isfinite(p.z);
}

// Radix sort of the 63-bit codes: 6 passes of 11 bits.
constexpr int kDigitBits = 11;
constexpr int kPasses = (3 * kMortonBitsPerAxis + kDigitBits - 1) / kDigitBits;
constexpr size_t kBuckets = size_t{1} << kDigitBits;

size_t digit(uint64_t key, int pass) {
  return (key >> (pass * kDigitBits)) & (kBuckets - 1);
}

// Below this many triangles, starting threads costs more than it saves.
constexpr size_t kParallelThreshold = size_t{1} << 18;
constexpr unsigned kMaxThreads = 8;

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

  // Each sweep below is split into `threads` contiguous ranges; the result does not depend on
  // the split. Small meshes stay on the calling thread.
  const unsigned threads =
      triangle_count < kParallelThreshold ? 1u : std::min(core::hardwareThreads(), kMaxThreads);
  auto range = [&](unsigned t) {
    return std::pair<size_t, size_t>{triangle_count * t / threads,
                                     triangle_count * (t + 1) / threads};
  };

  // Sweep 1: bounds of the centroids. Recomputing each centroid in sweep 2 is cheaper than
  // storing 12 bytes per triangle.
  constexpr float kInf = std::numeric_limits<float>::infinity();
  std::vector<Bounds> partial(threads, Bounds{glm::vec3(kInf), glm::vec3(-kInf)});
  core::parallelFor(threads, threads, [&](unsigned t) {
    Bounds b = partial[t];
    for (auto [i, end] = range(t); i < end; ++i) {
      glm::vec3 c;
      if (!centroid(i, c)) continue;
      b.min = glm::min(b.min, c);
      b.max = glm::max(b.max, c);
    }
    partial[t] = b;
  });
  Bounds bounds = partial[0];
  for (const Bounds& b : partial) {
    bounds.min = glm::min(bounds.min, b.min);
    bounds.max = glm::max(bounds.max, b.max);
  }

  // Sweep 2: keys, and the histograms of every digit over all keys (to skip passes whose digit
  // is the same for every key, common for flat or elongated models).
  auto keys = std::make_unique_for_overwrite<uint64_t[]>(triangle_count);
  auto keys_tmp = std::make_unique_for_overwrite<uint64_t[]>(triangle_count);
  std::vector<uint32_t> order(triangle_count), order_tmp(triangle_count);
  std::vector<std::array<std::array<size_t, kBuckets>, kPasses>> digit_counts(threads);
  core::parallelFor(threads, threads, [&](unsigned t) {
    auto& counts = digit_counts[t];
    for (auto& c : counts) c.fill(0);
    for (auto [i, end] = range(t); i < end; ++i) {
      glm::vec3 c;
      const uint64_t key = centroid(i, c) ? mortonCode3(c, bounds) : 0;
      keys[i] = key;
      order[i] = static_cast<uint32_t>(i);
      for (int p = 0; p < kPasses; ++p) ++counts[p][digit(key, p)];
    }
  });

  // LSD radix sort. Every pass is stable and the initial order is by index, so equal codes stay
  // ordered by triangle index. In a pass, range t of the array scatters into the slots that
  // follow all smaller digits and, for its own digit, all lower ranges: the same stable result
  // as one thread would produce.
  std::vector<std::array<size_t, kBuckets>> offsets(threads);
  for (int p = 0; p < kPasses; ++p) {
    bool trivial = triangle_count == 0;
    for (size_t d = 0; d < kBuckets && !trivial; ++d) {
      size_t total = 0;
      for (unsigned t = 0; t < threads; ++t) total += digit_counts[t][p][d];
      trivial = total == triangle_count;
    }
    if (trivial) continue;

    core::parallelFor(threads, threads, [&](unsigned t) {  // this pass's digit counts per range
      offsets[t].fill(0);
      for (auto [i, end] = range(t); i < end; ++i) ++offsets[t][digit(keys[i], p)];
    });
    size_t next = 0;
    for (size_t d = 0; d < kBuckets; ++d) {
      for (unsigned t = 0; t < threads; ++t) next += std::exchange(offsets[t][d], next);
    }
    core::parallelFor(threads, threads, [&](unsigned t) {
      auto& at = offsets[t];
      for (auto [i, end] = range(t); i < end; ++i) {
        const uint64_t key = keys[i];
        const size_t slot = at[digit(key, p)]++;
        keys_tmp[slot] = key;
        order_tmp[slot] = order[i];
      }
    });
    keys.swap(keys_tmp);
    order.swap(order_tmp);
  }
  return order;
}

}  // namespace metawall::mesh

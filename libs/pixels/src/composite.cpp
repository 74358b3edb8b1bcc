#include "metawall/pixels/composite.h"

#include <algorithm>
#include <atomic>
#include <cassert>
#include <cstring>
#include <vector>

#include "composite_kernels.h"
#include "metawall/core/int_math.h"

namespace metawall::pixels {

using core::ceilDiv;
using core::floorDiv;
namespace detail {

void zRowScalar(const unsigned char* src_rgba, const unsigned char* src_depth, uint32_t* dst_rgba,
                uint32_t* dst_depth, size_t n) {
  for (size_t i = 0; i < n; ++i) {
    uint32_t d;
    std::memcpy(&d, src_depth + 4 * i, 4);
    if (d < dst_depth[i]) {  // strictly nearer; on a tie the tile keeps the earlier pixel
      dst_depth[i] = d;
      std::memcpy(&dst_rgba[i], src_rgba + 4 * i, 4);
    }
  }
}

}  // namespace detail

namespace {

bool cpuHas(Kernel kernel) {
#ifdef METAWALL_PIXELS_X86
  __builtin_cpu_init();
  switch (kernel) {
    case Kernel::kAuto:
    case Kernel::kScalar:
      return true;
    case Kernel::kSse41:
      return __builtin_cpu_supports("sse4.1");
    case Kernel::kAvx2:
      return __builtin_cpu_supports("avx2");
  }
  return false;
#else
  return kernel == Kernel::kAuto || kernel == Kernel::kScalar;
#endif
}

Kernel resolve(Kernel kernel) {
  if (kernel != Kernel::kAuto) return kernel;
  if (cpuHas(Kernel::kAvx2)) return Kernel::kAvx2;
  if (cpuHas(Kernel::kSse41)) return Kernel::kSse41;
  return Kernel::kScalar;
}

detail::ZRowFn rowFunction(Kernel kernel) {
  switch (kernel) {
#ifdef METAWALL_PIXELS_X86
    case Kernel::kSse41:
      return detail::zRowSse41;
    case Kernel::kAvx2:
      return detail::zRowAvx2;
#endif
    default:
      return detail::zRowScalar;
  }
}

struct KernelChoice {
  std::atomic<Kernel> kernel;
  std::atomic<detail::ZRowFn> row;
};

KernelChoice& choice() {
  static KernelChoice c{resolve(Kernel::kAuto), rowFunction(resolve(Kernel::kAuto))};
  return c;
}

// One thread's row buffer for s > 1: the replicated colour and depth of one clipped source run.
// Grows to the widest run clipped to a tile (at most the tile width) and then stays.
struct RowScratch {
  std::vector<uint32_t> rgba;
  std::vector<uint32_t> depth;
};

// Writes `len` wall pixels of a run of scale s, starting `offset` wall pixels into its footprint:
// wall pixel k comes from source pixel (offset + k) / s.
void replicate(const unsigned char* src_rgba, const unsigned char* src_depth, int s, size_t offset,
               size_t len, uint32_t* rgba, uint32_t* depth) {
  size_t p = offset / static_cast<size_t>(s);
  size_t copies = static_cast<size_t>(s) - offset % static_cast<size_t>(s);
  size_t out = 0;
  while (out < len) {
    uint32_t c, d;
    std::memcpy(&c, src_rgba + 4 * p, 4);
    std::memcpy(&d, src_depth + 4 * p, 4);
    const size_t m = std::min(copies, len - out);
    for (size_t j = 0; j < m; ++j) {
      rgba[out + j] = c;
      depth[out + j] = d;
    }
    out += m;
    ++p;
    copies = static_cast<size_t>(s);
  }
}

}  // namespace

bool kernelSupported(Kernel kernel) {
  return cpuHas(kernel);
}

bool setKernel(Kernel kernel) {
  if (!cpuHas(kernel)) return false;
  const Kernel k = resolve(kernel);
  choice().kernel.store(k);
  choice().row.store(rowFunction(k));
  return true;
}

Kernel activeKernel() {
  return choice().kernel.load();
}

const char* kernelName(Kernel kernel) {
  switch (kernel) {
    case Kernel::kAuto:
      return "auto";
    case Kernel::kScalar:
      return "scalar";
    case Kernel::kSse41:
      return "sse4.1";
    case Kernel::kAvx2:
      return "avx2";
  }
  return "?";
}

void compositeFragment(const v1::Fragment& fragment, const wall::Rect& tile_rect, TileBuffer& tile,
                       int row_begin, int row_end) {
  assert(tile.width() == tile_rect.width && tile.height() == tile_rect.height);
  assert(0 <= row_begin && row_begin <= row_end && row_end <= tile.height());
  if (row_begin >= row_end || fragment.runs_size() == 0) return;

  // Validated fragments keep every coordinate below within ±2^25 (kMaxViewportOffset,
  // kMaxScale · kMaxViewportSize), so int arithmetic cannot overflow.
  const int s = static_cast<int>(fragment.scale());
  const int vx = fragment.viewport_x();
  const int vy = fragment.viewport_y();
  const int wx0 = tile_rect.x, wx1 = tile_rect.right();
  const int wy0 = tile_rect.y + row_begin, wy1 = tile_rect.y + row_end;

  // Quick reject: the fragment rectangle's footprint misses these columns.
  const int fx0 = vx + s * static_cast<int>(fragment.x());
  const int fx1 = fx0 + s * static_cast<int>(fragment.width());
  if (fx1 <= wx0 || fx0 >= wx1) return;

  // Source rows whose footprint meets wall rows [wy0, wy1); runs are sorted by row.
  const int64_t sy0 = floorDiv(int64_t{wy0} - vy, s);
  const int64_t sy1 = ceilDiv(int64_t{wy1} - vy, s);
  const auto& runs = fragment.runs();
  auto it = std::partition_point(runs.begin(), runs.end(), [sy0](const v1::Run& run) {
    return static_cast<int64_t>(run.y()) < sy0;
  });

  const detail::ZRowFn zrow = choice().row.load(std::memory_order_relaxed);
  thread_local RowScratch scratch;
  // Z-tests wall columns [a, b) of tile row r from source pixels starting at column a; with
  // clips, only the parts of [a, b) outside every clip that covers the row.
  const auto& clips = fragment.clips();
  thread_local std::vector<std::pair<int, int>> cut;
  const auto ztest = [&](const unsigned char* rgba, const unsigned char* depth, int r, int a,
                         int b) {
    const auto z = [&](int from, int to) {
      const size_t col = static_cast<size_t>(from - wx0);
      const size_t skip = 4 * static_cast<size_t>(from - a);
      zrow(rgba + skip, depth + skip, tile.rgbaRow(r) + col, tile.depthRow(r) + col,
           static_cast<size_t>(to - from));
    };
    if (clips.empty()) return z(a, b);
    const int wy = tile_rect.y + r;
    cut.clear();
    for (const v1::WallRect& c : clips) {
      if (wy < c.y() || wy >= c.y() + c.height()) continue;
      const int c0 = std::max(a, c.x()), c1 = std::min(b, c.x() + c.width());
      if (c0 < c1) cut.emplace_back(c0, c1);
    }
    std::sort(cut.begin(), cut.end());
    int from = a;
    for (const auto& [c0, c1] : cut) {
      if (c0 > from) z(from, c0);
      from = std::max(from, c1);
    }
    if (from < b) z(from, b);
  };
  for (; it != runs.end() && static_cast<int64_t>(it->y()) < sy1; ++it) {
    const v1::Run& run = *it;
    const int n = static_cast<int>(run.rgba().size() / 4);
    const int cx0 = vx + s * static_cast<int>(run.x());
    const int a = std::max(cx0, wx0);
    const int b = std::min(cx0 + s * n, wx1);
    if (a >= b) continue;
    const int ry = vy + s * static_cast<int>(run.y());
    const int r0 = std::max(ry, wy0) - tile_rect.y;
    const int r1 = std::min(ry + s, wy1) - tile_rect.y;
    const auto* src_rgba = reinterpret_cast<const unsigned char*>(run.rgba().data());
    const auto* src_depth = reinterpret_cast<const unsigned char*>(run.depth().data());
    const size_t len = static_cast<size_t>(b - a);
    if (s == 1) {
      const size_t off = 4 * static_cast<size_t>(a - cx0);
      ztest(src_rgba + off, src_depth + off, r0, a, b);
      continue;
    }
    // Replicate horizontally once per source row, then z-test the same buffer into each of the
    // (up to) s wall rows it covers.
    if (scratch.rgba.size() < len) {
      scratch.rgba.resize(std::max<size_t>(len, static_cast<size_t>(tile.width())));
      scratch.depth.resize(scratch.rgba.size());
    }
    replicate(src_rgba, src_depth, s, static_cast<size_t>(a - cx0), len, scratch.rgba.data(),
              scratch.depth.data());
    const auto* rep_rgba = reinterpret_cast<const unsigned char*>(scratch.rgba.data());
    const auto* rep_depth = reinterpret_cast<const unsigned char*>(scratch.depth.data());
    for (int r = r0; r < r1; ++r) ztest(rep_rgba, rep_depth, r, a, b);
  }
}

}  // namespace metawall::pixels

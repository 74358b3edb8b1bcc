#include "metawall/pixels/fragment_codec.h"

#include <algorithm>
#include <cassert>
#include <cstring>
#include <string>

#include <fmt/format.h>

#include "metawall/core/int_math.h"

namespace metawall::pixels {
namespace {

using core::ceilDiv;
using core::floorDiv;

}  // namespace

wall::Rect fragmentRectFor(const ViewportPlacement& placement, int w, int h,
                           const wall::Rect& tile) {
  assert(w >= 0 && w <= kMaxViewportSize && h >= 0 && h <= kMaxViewportSize);
  assert(placement.scale >= 1 && placement.scale <= static_cast<int>(kMaxScale));
  if (tile.empty() || w == 0 || h == 0) return {};
  const int64_t s = placement.scale;
  // Renderer pixel i covers [ox + s·i, ox + s·(i+1)); it meets [tx, tx + tw) exactly when
  // floor((tx − ox) / s) <= i < ceil((tx + tw − ox) / s).
  const int64_t x0 = std::max<int64_t>(0, floorDiv(int64_t{tile.x} - placement.x, s));
  const int64_t x1 = std::min<int64_t>(w, ceilDiv(int64_t{tile.x} + tile.width - placement.x, s));
  const int64_t y0 = std::max<int64_t>(0, floorDiv(int64_t{tile.y} - placement.y, s));
  const int64_t y1 = std::min<int64_t>(h, ceilDiv(int64_t{tile.y} + tile.height - placement.y, s));
  if (x1 <= x0 || y1 <= y0) return {};
  return {static_cast<int>(x0), static_cast<int>(y0), static_cast<int>(x1 - x0),
          static_cast<int>(y1 - y0)};
}

size_t FragmentEncoder::encode(const ViewportImage& image, const ViewportPlacement& placement,
                               std::span<const wall::Rect> tiles, v1::Fragment& out,
                               bool all_vacant) {
  // Clear() keeps the Run messages and their byte strings allocated; add_runs() and assign()
  // below reuse them, so a steady stream of similar frames allocates nothing.
  out.Clear();
  out.set_scale(static_cast<uint32_t>(placement.scale));
  out.set_viewport_x(placement.x);
  out.set_viewport_y(placement.y);

  const int w = image.width();
  const int h = image.height();
  rects_.clear();
  wall::Rect box;
  for (const wall::Rect& tile : tiles) {
    const wall::Rect r = fragmentRectFor(placement, w, h, tile);
    if (r.empty()) continue;
    if (rects_.empty()) {
      box = r;
    } else {
      const int x0 = std::min(box.x, r.x), y0 = std::min(box.y, r.y);
      const int x1 = std::max(box.right(), r.right()), y1 = std::max(box.bottom(), r.bottom());
      box = {x0, y0, x1 - x0, y1 - y0};
    }
    rects_.push_back(r);
  }
  if (rects_.empty()) {
    out.set_empty(true);
    return 0;
  }
  out.set_x(static_cast<uint32_t>(box.x));
  out.set_y(static_cast<uint32_t>(box.y));
  out.set_width(static_cast<uint32_t>(box.width));
  out.set_height(static_cast<uint32_t>(box.height));
  // Only the image's drawn box can hold pixels that are not vacant.
  const PixelBox& drawn = image.drawnBox();
  if (all_vacant || drawn.empty()) {
    out.set_empty(true);
    return 0;
  }

  const uint32_t* rgba = image.rgba().data();
  const uint32_t* depth = image.depth().data();
  size_t pixels = 0;
  for (int y = std::max(box.y, drawn.y0); y < std::min(box.bottom(), drawn.y1); ++y) {
    // The columns of this row that land on some tile: the union of the tiles' column ranges,
    // within the drawn box.
    spans_.clear();
    for (const wall::Rect& r : rects_) {
      const int x0 = std::max(r.x, drawn.x0), x1 = std::min(r.right(), drawn.x1);
      if (y >= r.y && y < r.bottom() && x0 < x1) spans_.push_back({x0, x1});
    }
    if (spans_.empty()) continue;
    std::sort(spans_.begin(), spans_.end(),
              [](const Span& a, const Span& b) { return a.begin < b.begin; });
    size_t merged = 0;
    for (size_t i = 1; i < spans_.size(); ++i) {
      if (spans_[i].begin <= spans_[merged].end) {
        spans_[merged].end = std::max(spans_[merged].end, spans_[i].end);
      } else {
        spans_[++merged] = spans_[i];
      }
    }
    spans_.resize(merged + 1);

    const size_t row = static_cast<size_t>(y) * static_cast<size_t>(w);
    const uint32_t* d = depth + row;
    for (const Span& span : spans_) {
      int x = span.begin;
      while (x < span.end) {
        // Vacant: never drawn, or stencilled out (far depth either way).
        while (x < span.end && d[x] >= kFarDepth) ++x;
        const int start = x;
        while (x < span.end && d[x] < kFarDepth) ++x;
        if (x == start) continue;
        const size_t n = static_cast<size_t>(x - start);
        v1::Run* run = out.add_runs();
        run->set_y(static_cast<uint32_t>(y));
        run->set_x(static_cast<uint32_t>(start));
        run->mutable_rgba()->assign(reinterpret_cast<const char*>(rgba + row + start), 4 * n);
        run->mutable_depth()->assign(reinterpret_cast<const char*>(d + start), 4 * n);
        pixels += n;
      }
    }
  }
  out.set_empty(pixels == 0);
  return pixels;
}

namespace {

// Index of the first little-endian uint32 in `bytes` (4·n bytes) above kFarDepth, or n if none.
size_t firstDepthAboveFar(const std::string& bytes) {
  const size_t n = bytes.size() / 4;
  const auto* p = reinterpret_cast<const unsigned char*>(bytes.data());
  // The high byte of every value must be 0: OR them all first (vectorizes), search only on
  // failure.
  unsigned char high = 0;
  for (size_t i = 0; i < n; ++i) high |= p[4 * i + 3];
  if (high == 0) return n;
  for (size_t i = 0; i < n; ++i) {
    if (p[4 * i + 3] != 0) return i;
  }
  return n;
}

uint32_t depthAt(const std::string& bytes, size_t i) {
  uint32_t v;
  std::memcpy(&v, bytes.data() + 4 * i, 4);
  return v;
}

}  // namespace

core::Status validateFragment(const v1::Fragment& f, const FragmentLimits& limits) {
  if (limits.viewport_width < 1 || limits.viewport_width > kMaxViewportSize ||
      limits.viewport_height < 1 || limits.viewport_height > kMaxViewportSize) {
    return core::Error(fmt::format("fragment limits: viewport {}x{} is not within 1..{}",
                                   limits.viewport_width, limits.viewport_height,
                                   kMaxViewportSize));
  }
  if (limits.max_scale < 1 || limits.max_scale > kMaxScale) {
    return core::Error(fmt::format("fragment limits: max_scale {} is not within 1..{}",
                                   limits.max_scale, kMaxScale));
  }
  if (f.scale() < 1 || f.scale() > limits.max_scale) {
    return core::Error(fmt::format("scale {} is not within 1..{}", f.scale(), limits.max_scale));
  }
  if (f.viewport_x() < -kMaxViewportOffset || f.viewport_x() > kMaxViewportOffset ||
      f.viewport_y() < -kMaxViewportOffset || f.viewport_y() > kMaxViewportOffset) {
    return core::Error(fmt::format("viewport origin ({}, {}) is beyond ±{} wall pixels",
                                   f.viewport_x(), f.viewport_y(), kMaxViewportOffset));
  }
  const uint64_t vw = static_cast<uint64_t>(limits.viewport_width);
  const uint64_t vh = static_cast<uint64_t>(limits.viewport_height);
  const uint64_t rx0 = f.x(), ry0 = f.y();
  const uint64_t rx1 = rx0 + f.width(), ry1 = ry0 + f.height();
  if (rx1 > vw) {
    return core::Error(
        fmt::format("fragment columns [{}, {}) past the viewport width {}", rx0, rx1, vw));
  }
  if (ry1 > vh) {
    return core::Error(
        fmt::format("fragment rows [{}, {}) past the viewport height {}", ry0, ry1, vh));
  }
  if (f.empty() && f.runs_size() > 0) {
    return core::Error(fmt::format("fragment marked empty carries {} runs", f.runs_size()));
  }
  if (f.clips_size() > kMaxFragmentClips) {
    return core::Error(
        fmt::format("{} clip rectangles, at most {}", f.clips_size(), kMaxFragmentClips));
  }
  for (int i = 0; i < f.clips_size(); ++i) {
    const v1::WallRect& c = f.clips(i);
    const int64_t x1 = int64_t{c.x()} + c.width(), y1 = int64_t{c.y()} + c.height();
    if (c.width() < 0 || c.height() < 0 || c.x() < -kMaxViewportOffset ||
        c.y() < -kMaxViewportOffset || x1 > kMaxViewportOffset || y1 > kMaxViewportOffset) {
      return core::Error(fmt::format("clip {} ({}, {}) {}x{} is not within ±{} wall pixels", i,
                                     c.x(), c.y(), c.width(), c.height(), kMaxViewportOffset));
    }
  }

  uint64_t prev_y = 0, prev_end = 0;  // row and one past the last column of the previous run
  for (int i = 0; i < f.runs_size(); ++i) {
    const v1::Run& run = f.runs(i);
    const uint64_t y = run.y(), x = run.x();
    if (y >= vh) {
      return core::Error(fmt::format("run {} at y={} past the viewport height {}", i, y, vh));
    }
    if (y < ry0 || y >= ry1) {
      return core::Error(
          fmt::format("run {} at y={} outside the fragment rows [{}, {})", i, y, ry0, ry1));
    }
    if (run.rgba().size() % 4 != 0) {
      return core::Error(fmt::format("run {} at y={} has {} rgba bytes, not a multiple of 4", i, y,
                                     run.rgba().size()));
    }
    const uint64_t n = run.rgba().size() / 4;
    if (n == 0) return core::Error(fmt::format("run {} at y={} has no pixels", i, y));
    if (run.depth().size() != run.rgba().size()) {
      return core::Error(
          fmt::format("run {} at y={} has {} pixels of rgba but {} depth bytes (want {})", i, y, n,
                      run.depth().size(), 4 * n));
    }
    if (x < rx0 || x + n > rx1) {
      return core::Error(
          fmt::format("run {} at y={} covers columns [{}, {}) outside the fragment "
                      "columns [{}, {})",
                      i, y, x, x + n, rx0, rx1));
    }
    if (i > 0 && (y < prev_y || (y == prev_y && x < prev_end))) {
      return core::Error(fmt::format(
          "run {} at y={} x={} overlaps or precedes run {} (runs must be in row-major order "
          "without overlap)",
          i, y, x, i - 1));
    }
    const size_t bad = firstDepthAboveFar(run.depth());
    if (bad < n) {
      return core::Error(
          fmt::format("run {} at y={} has depth {:#x} at x={}, past the far "
                      "value {:#x}",
                      i, y, depthAt(run.depth(), bad), x + bad, kFarDepth));
    }
    prev_y = y;
    prev_end = x + n;
  }
  return {};
}

}  // namespace metawall::pixels

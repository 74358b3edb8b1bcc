// Helpers shared by the tests of libs/pixels: random valid fragments, a per-pixel reference
// composite written straight from the definition, and tile comparison.
#pragma once

#include <gtest/gtest.h>

#include <cstdint>
#include <cstring>
#include <random>
#include <string>
#include <vector>

#include "metawall/pixels/composite.h"
#include "metawall/pixels/fragment_codec.h"
#include "metawall/pixels/image.h"

namespace metawall::pixels::testing {

inline void appendU32(std::string& bytes, uint32_t v) {
  char b[4];
  std::memcpy(b, &v, 4);
  bytes.append(b, 4);
}

inline uint32_t u32At(const std::string& bytes, size_t i) {
  uint32_t v;
  std::memcpy(&v, bytes.data() + 4 * i, 4);
  return v;
}

// Appends a run of the given colours and depths at renderer row y, column x.
inline void addRun(v1::Fragment& f, uint32_t y, uint32_t x, const std::vector<uint32_t>& rgba,
                   const std::vector<uint32_t>& depth) {
  v1::Run* run = f.add_runs();
  run->set_y(y);
  run->set_x(x);
  for (uint32_t c : rgba) appendU32(*run->mutable_rgba(), c);
  for (uint32_t d : depth) appendU32(*run->mutable_depth(), d);
}

// A random depth drawn from few values, so that ties with the tile and between fragments are
// common; includes 0 and kFarDepth itself.
inline uint32_t randomDepth(std::mt19937& rng) {
  static constexpr uint32_t kValues[] = {0,     1,        100,      5000,     5001,
                                         70000, 0x7FFFFF, 0xFFFFFE, kFarDepth};
  return kValues[rng() % (sizeof kValues / sizeof kValues[0])];
}

// A valid fragment of a w × h viewport at `placement` over the renderer rectangle `rect`, with a
// mix of rows: none, one full row, 1-pixel runs and random runs with random gaps.
inline v1::Fragment randomFragment(std::mt19937& rng, const ViewportPlacement& placement,
                                   const wall::Rect& rect) {
  v1::Fragment f;
  f.set_scale(static_cast<uint32_t>(placement.scale));
  f.set_viewport_x(placement.x);
  f.set_viewport_y(placement.y);
  f.set_x(static_cast<uint32_t>(rect.x));
  f.set_y(static_cast<uint32_t>(rect.y));
  f.set_width(static_cast<uint32_t>(rect.width));
  f.set_height(static_cast<uint32_t>(rect.height));
  std::vector<uint32_t> rgba, depth;
  for (int y = rect.y; y < rect.bottom(); ++y) {
    const unsigned kind = rng() % 5;
    if (kind == 0) continue;  // a row with no runs
    int x = rect.x;
    while (x < rect.right()) {
      int gap = 0, len = 0;
      if (kind == 1) {
        len = rect.right() - x;  // the full row
      } else if (kind == 2) {
        gap = static_cast<int>(rng() % 3);
        len = 1;  // 1-pixel runs
      } else {
        gap = static_cast<int>(rng() % 4);
        len = 1 + static_cast<int>(rng() % 12);
      }
      x += gap;
      len = std::min(len, rect.right() - x);
      if (len <= 0) break;
      rgba.clear();
      depth.clear();
      for (int i = 0; i < len; ++i) {
        rgba.push_back(static_cast<uint32_t>(rng()));
        depth.push_back(randomDepth(rng));
      }
      addRun(f, static_cast<uint32_t>(y), static_cast<uint32_t>(x), rgba, depth);
      x += len;
    }
  }
  f.set_empty(f.runs_size() == 0);
  return f;
}

// A tile with random colours and random depths (<= kFarDepth), so that both outcomes of the
// z-test occur.
inline TileBuffer randomTile(std::mt19937& rng, int w, int h) {
  TileBuffer tile(w, h);
  for (auto& c : tile.rgba()) c = static_cast<uint32_t>(rng());
  for (auto& d : tile.depth()) d = randomDepth(rng);
  return tile;
}

// Adds a clip rectangle (Fragment.clips) at wall pixels (x, y), w × h.
inline void addClip(v1::Fragment& f, int x, int y, int w, int h) {
  v1::WallRect* c = f.add_clips();
  c->set_x(x);
  c->set_y(y);
  c->set_width(w);
  c->set_height(h);
}

// compositeFragment written from its definition, one wall pixel at a time.
inline void referenceComposite(const v1::Fragment& f, const wall::Rect& tile_rect, TileBuffer& tile,
                               int row_begin, int row_end) {
  const int s = static_cast<int>(f.scale());
  for (const v1::Run& run : f.runs()) {
    const size_t n = run.rgba().size() / 4;
    for (size_t i = 0; i < n; ++i) {
      const uint32_t c = u32At(run.rgba(), i), d = u32At(run.depth(), i);
      for (int dy = 0; dy < s; ++dy) {
        for (int dx = 0; dx < s; ++dx) {
          const int wx = f.viewport_x() + s * static_cast<int>(run.x() + i) + dx;
          const int wy = f.viewport_y() + s * static_cast<int>(run.y()) + dy;
          const int tx = wx - tile_rect.x, ty = wy - tile_rect.y;
          if (tx < 0 || tx >= tile_rect.width || ty < row_begin || ty >= row_end) continue;
          bool clipped = false;
          for (const v1::WallRect& r : f.clips()) {
            clipped = clipped || (wx >= r.x() && wx < r.x() + r.width() && wy >= r.y() &&
                                  wy < r.y() + r.height());
          }
          if (clipped) continue;
          if (d < tile.depthRow(ty)[tx]) {
            tile.depthRow(ty)[tx] = d;
            tile.rgbaRow(ty)[tx] = c;
          }
        }
      }
    }
  }
}

// Byte-identical colour and depth; on failure names the first differing pixel.
inline ::testing::AssertionResult sameTile(const TileBuffer& a, const TileBuffer& b) {
  if (a.width() != b.width() || a.height() != b.height()) {
    return ::testing::AssertionFailure() << "sizes differ";
  }
  for (int y = 0; y < a.height(); ++y) {
    for (int x = 0; x < a.width(); ++x) {
      if (a.rgbaAt(x, y) != b.rgbaAt(x, y) || a.depthAt(x, y) != b.depthAt(x, y)) {
        return ::testing::AssertionFailure()
               << "pixel (" << x << ", " << y << "): rgba " << std::hex << a.rgbaAt(x, y) << " vs "
               << b.rgbaAt(x, y) << ", depth " << a.depthAt(x, y) << " vs " << b.depthAt(x, y);
      }
    }
  }
  return ::testing::AssertionSuccess();
}

}  // namespace metawall::pixels::testing

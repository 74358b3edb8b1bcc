#include "metawall/scanout/image_scale.h"

#include <algorithm>
#include <cassert>
#include <cmath>

namespace metawall::scanout {
namespace {

// Source columns (rows) [begin[i], begin[i + 1]) go to output column (row) i: those whose
// centres lie in the output pixel's footprint, at least one each.
std::vector<int> footprints(int size, int out) {
  std::vector<int> begin(static_cast<size_t>(out) + 1);
  for (int i = 0; i <= out; ++i) {
    begin[static_cast<size_t>(i)] =
        static_cast<int>((static_cast<int64_t>(i) * size + out / 2) / out);
  }
  for (int i = 1; i <= out; ++i) {
    auto& b = begin[static_cast<size_t>(i)];
    b = std::clamp(b, begin[static_cast<size_t>(i) - 1] + 1, size - (out - i));
  }
  return begin;
}

}  // namespace

std::pair<int, int> fitWithin(int width, int height, int max_width, int max_height) {
  assert(width >= 1 && height >= 1 && max_width >= 1 && max_height >= 1);
  const double scale = std::min(
      {1.0, static_cast<double>(max_width) / width, static_cast<double>(max_height) / height});
  const int w = std::clamp(static_cast<int>(std::lround(width * scale)), 1, max_width);
  const int h = std::clamp(static_cast<int>(std::lround(height * scale)), 1, max_height);
  return {std::min(w, width), std::min(h, height)};
}

std::vector<uint8_t> downscaleBox(std::span<const uint8_t> src, int width, int height,
                                  size_t stride, int out_width, int out_height) {
  assert(out_width >= 1 && out_width <= width && out_height >= 1 && out_height <= height);
  const std::vector<int> xs = footprints(width, out_width);
  const std::vector<int> ys = footprints(height, out_height);
  std::vector<uint8_t> out(static_cast<size_t>(out_width) * static_cast<size_t>(out_height) * 4);
  std::vector<uint32_t> sums(static_cast<size_t>(out_width) * 4);
  for (int oy = 0; oy < out_height; ++oy) {
    std::fill(sums.begin(), sums.end(), 0u);
    const int y0 = ys[static_cast<size_t>(oy)], y1 = ys[static_cast<size_t>(oy) + 1];
    for (int y = y0; y < y1; ++y) {
      const uint8_t* row = src.data() + static_cast<size_t>(y) * stride;
      for (int ox = 0; ox < out_width; ++ox) {
        uint32_t* s = &sums[static_cast<size_t>(ox) * 4];
        for (int x = xs[static_cast<size_t>(ox)]; x < xs[static_cast<size_t>(ox) + 1]; ++x) {
          const uint8_t* p = row + static_cast<size_t>(x) * 4;
          s[0] += p[0];
          s[1] += p[1];
          s[2] += p[2];
          s[3] += p[3];
        }
      }
    }
    uint8_t* dst = out.data() + static_cast<size_t>(oy) * static_cast<size_t>(out_width) * 4;
    for (int ox = 0; ox < out_width; ++ox) {
      const uint32_t n = static_cast<uint32_t>(
          (xs[static_cast<size_t>(ox) + 1] - xs[static_cast<size_t>(ox)]) * (y1 - y0));
      for (int c = 0; c < 4; ++c) {
        dst[static_cast<size_t>(ox) * 4 + static_cast<size_t>(c)] = static_cast<uint8_t>(
            (sums[static_cast<size_t>(ox) * 4 + static_cast<size_t>(c)] + n / 2) / n);
      }
    }
  }
  return out;
}

}  // namespace metawall::scanout

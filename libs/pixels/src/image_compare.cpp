#include "metawall/pixels/image_compare.h"

#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <limits>

#include <fmt/format.h>

namespace metawall::pixels {
namespace {

// SSIM window and stride: the 8 x 8 sliding window of Wang et al.'s own implementation notes,
// moved by half a window so that a ring a few windows wide still gets many samples.
constexpr int kWindow = 8;
constexpr int kStride = 4;
constexpr double kC1 = (0.01 * 255) * (0.01 * 255);
constexpr double kC2 = (0.03 * 255) * (0.03 * 255);

bool inside(const wall::Rect& r, int x, int y) {
  return x >= r.x && x < r.right() && y >= r.y && y < r.bottom();
}

double luma(const uint8_t* p) {
  return 0.299 * p[0] + 0.587 * p[1] + 0.114 * p[2];
}

}  // namespace

core::Result<ImageComparison> compareImages(const RgbaView& a, const RgbaView& b,
                                            const CompareRegion& region) {
  if (a.width != b.width || a.height != b.height || a.width < 0 || a.height < 0) {
    return core::Error(fmt::format("cannot compare a {}x{} image with a {}x{} one", a.width,
                                   a.height, b.width, b.height));
  }
  const size_t need = 4 * static_cast<size_t>(a.width) * static_cast<size_t>(a.height);
  if (a.rgba.size() < need || b.rgba.size() < need) {
    return core::Error(fmt::format("a {}x{} image needs {} bytes; got {} and {}", a.width, a.height,
                                   need, a.rgba.size(), b.rgba.size()));
  }
  const wall::Rect outer = wall::intersect(region.outer, wall::Rect{0, 0, a.width, a.height});
  const wall::Rect& hole = region.hole;
  const size_t stride = 4 * static_cast<size_t>(a.width);
  auto at = [&](const RgbaView& v, int x, int y) {
    return v.rgba.data() + static_cast<size_t>(y) * stride + 4 * static_cast<size_t>(x);
  };

  ImageComparison c;
  double sum_sq = 0;
  for (int y = outer.y; y < outer.bottom(); ++y) {
    for (int x = outer.x; x < outer.right(); ++x) {
      if (!hole.empty() && inside(hole, x, y)) continue;
      const uint8_t* pa = at(a, x, y);
      const uint8_t* pb = at(b, x, y);
      bool differs = false;
      for (int ch = 0; ch < 3; ++ch) {
        const int d = std::abs(int{pa[ch]} - int{pb[ch]});
        differs = differs || d != 0;
        c.max_channel_difference = std::max(c.max_channel_difference, d);
        sum_sq += static_cast<double>(d) * d;
      }
      ++c.pixels;
      if (differs) ++c.differing;
    }
  }
  c.mse = c.pixels > 0 ? sum_sq / (3.0 * static_cast<double>(c.pixels)) : 0;
  c.psnr_db = c.mse > 0 ? 10.0 * std::log10(255.0 * 255.0 / c.mse)
                        : std::numeric_limits<double>::infinity();

  double ssim_sum = 0;
  for (int wy = outer.y; wy + kWindow <= outer.bottom(); wy += kStride) {
    for (int wx = outer.x; wx + kWindow <= outer.right(); wx += kStride) {
      const wall::Rect window{wx, wy, kWindow, kWindow};
      if (!hole.empty() && !wall::intersect(window, hole).empty()) continue;
      double sa = 0, sb = 0, saa = 0, sbb = 0, sab = 0;
      for (int y = wy; y < wy + kWindow; ++y) {
        for (int x = wx; x < wx + kWindow; ++x) {
          const double la = luma(at(a, x, y));
          const double lb = luma(at(b, x, y));
          sa += la;
          sb += lb;
          saa += la * la;
          sbb += lb * lb;
          sab += la * lb;
        }
      }
      constexpr double n = kWindow * kWindow;
      const double ma = sa / n, mb = sb / n;
      const double va = std::max(0.0, saa / n - ma * ma);
      const double vb = std::max(0.0, sbb / n - mb * mb);
      const double cov = sab / n - ma * mb;
      ssim_sum +=
          ((2 * ma * mb + kC1) * (2 * cov + kC2)) / ((ma * ma + mb * mb + kC1) * (va + vb + kC2));
      ++c.ssim_windows;
    }
  }
  if (c.ssim_windows > 0) {
    c.ssim = ssim_sum / static_cast<double>(c.ssim_windows);
  } else {
    c.ssim = c.differing == 0 ? 1.0 : 0.0;
  }
  return c;
}

}  // namespace metawall::pixels

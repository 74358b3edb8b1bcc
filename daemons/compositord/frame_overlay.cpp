#include "frame_overlay.h"

#include <algorithm>
#include <climits>
#include <cstdint>
#include <tuple>

#include <fmt/format.h>

#include "metawall/scanout/png_io.h"

namespace metawall::compositord {

std::vector<pixels::OverlayViewport> overlayViewports(const FrameStats& stats, int viewport_width,
                                                      int viewport_height) {
  // x + width stays an int.
  const auto clamp = [](int64_t v) {
    constexpr int64_t kLimit = INT_MAX / 4;
    return static_cast<int>(std::clamp(v, -kLimit, kLimit));
  };
  std::vector<pixels::OverlayViewport> out;
  for (const auto& r : stats.renderers) {
    const int64_t scale = r.scale;
    pixels::OverlayViewport v;
    v.level = r.level;
    v.rect = {clamp(r.viewport_x), clamp(r.viewport_y), clamp(scale * viewport_width),
              clamp(scale * viewport_height)};
    out.push_back(v);
  }
  const auto key = [](const pixels::OverlayViewport& v) {
    return std::tuple(v.level, v.rect.y, v.rect.x, v.rect.height, v.rect.width);
  };
  std::sort(out.begin(), out.end(), [&](const auto& a, const auto& b) { return key(a) < key(b); });
  out.erase(std::unique(out.begin(), out.end(),
                        [&](const auto& a, const auto& b) { return key(a) == key(b); }),
            out.end());
  return out;
}

core::Result<bool> OverlayImageFile::poll() {
  std::error_code ec;
  const auto mtime = std::filesystem::last_write_time(path_, ec);
  if (ec || (seen_ && *seen_ == mtime)) return false;
  seen_ = mtime;
  auto png = scanout::readPng(path_);
  if (!png) return png.error().context("--overlay-image");
  if (int64_t{png->width} * png->height > kMaxPixels) {
    return core::Error(fmt::format("--overlay-image {}: {}x{} pixels, at most {} in all",
                                   path_.string(), png->width, png->height, kMaxPixels));
  }
  width_ = png->width;
  height_ = png->height;
  pixels_.resize(static_cast<size_t>(width_) * static_cast<size_t>(height_));
  for (int y = 0; y < height_; ++y) {
    for (int x = 0; x < width_; ++x) {
      pixels_[static_cast<size_t>(y) * static_cast<size_t>(width_) + static_cast<size_t>(x)] =
          png->pixel(x, y);
    }
  }
  return true;
}

pixels::OverlayImage OverlayImageFile::image(int x_px, int y_px) const {
  return {x_px, y_px, width_, height_, pixels_};
}

}  // namespace metawall::compositord

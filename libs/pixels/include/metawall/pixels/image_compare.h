// Image comparison for checks of the composited wall: how close a
// foveated frame is to the full-resolution, full-LOD frame of the same view, pixel for pixel
// inside the fovea and as PSNR / SSIM in each ring of the pyramid. Pure: no I/O, no allocation
// beyond the returned values.
#pragma once

#include <cstddef>
#include <cstdint>
#include <span>

#include "metawall/core/result.h"
#include "metawall/wall/geometry.h"

namespace metawall::pixels {

// A borrowed RGBA8 image: bytes R, G, B, A per pixel, row-major, top row first, rows 4·width
// bytes apart (scanout::Image's layout). The caller keeps `rgba` alive while the view is used.
struct RgbaView {
  int width = 0, height = 0;
  std::span<const uint8_t> rgba;  // at least 4·width·height bytes
};

// The pixels compared: `outer` less `hole` (an empty hole: all of `outer`). A ring of the
// foveated pyramid is level k's viewport less level k-1's.
struct CompareRegion {
  wall::Rect outer;
  wall::Rect hole;
};

struct ImageComparison {
  size_t pixels = 0;     // pixels in the region (outer ∩ image, less the hole)
  size_t differing = 0;  // pixels whose R, G or B differ (A is ignored: scanout drops it)
  // Largest absolute difference of one channel over the region, 0..255.
  int max_channel_difference = 0;
  // Mean squared error over R, G and B of every pixel of the region, and the PSNR it gives,
  // 10·log10(255² / mse) dB; +infinity when the images are equal there (mse == 0).
  double mse = 0;
  double psnr_db = 0;
  // Mean SSIM (Wang, Bovik, Sheikh, Simoncelli 2004) of the luma (BT.601: 0.299 R + 0.587 G +
  // 0.114 B) over 8 x 8 windows placed every 4 pixels, uniform weights, C1 = (0.01·255)²,
  // C2 = (0.03·255)²; only windows that lie wholly in `outer` and miss `hole` count. 1 means
  // structurally identical. `ssim_windows` is how many windows counted; with none (a region
  // thinner than 8 pixels everywhere) `ssim` is 1 if the region's pixels are equal, else 0.
  double ssim = 1;
  size_t ssim_windows = 0;
};

// Compares `a` and `b` (same size) over `region`, clipped to the image. An error, naming both
// sizes, when the sizes differ or a buffer is shorter than 4·width·height bytes.
core::Result<ImageComparison> compareImages(const RgbaView& a, const RgbaView& b,
                                            const CompareRegion& region);

}  // namespace metawall::pixels

#include "metawall/pixels/image.h"

#include <algorithm>
#include <cassert>

namespace metawall::pixels {

TileBuffer::TileBuffer(int width, int height) {
  resize(width, height);
  clear(packRgba(0, 0, 0, 255));
}

void TileBuffer::resize(int width, int height) {
  assert(width >= 0 && height >= 0);
  width_ = width;
  height_ = height;
  rgba_.resize(pixelCount());
  depth_.resize(pixelCount());
}

void TileBuffer::clear(uint32_t background_rgba) {
  clearRows(0, height_, background_rgba);
}

void TileBuffer::clearRows(int row_begin, int row_end, uint32_t background_rgba) {
  assert(0 <= row_begin && row_begin <= row_end && row_end <= height_);
  const size_t begin = static_cast<size_t>(row_begin) * static_cast<size_t>(width_);
  const size_t end = static_cast<size_t>(row_end) * static_cast<size_t>(width_);
  std::fill(rgba_.begin() + static_cast<ptrdiff_t>(begin),
            rgba_.begin() + static_cast<ptrdiff_t>(end), background_rgba);
  std::fill(depth_.begin() + static_cast<ptrdiff_t>(begin),
            depth_.begin() + static_cast<ptrdiff_t>(end), kFarDepth);
}

ViewportImage::ViewportImage(int width, int height) {
  resize(width, height);
  clear();
}

void ViewportImage::resize(int width, int height) {
  assert(width >= 0 && height >= 0);
  width_ = width;
  height_ = height;
  rgba_.resize(pixelCount());
  depth_.resize(pixelCount());
}

void ViewportImage::clear() {
  std::fill(rgba_.begin(), rgba_.end(), 0u);
  std::fill(depth_.begin(), depth_.end(), kFarDepth);
}

}  // namespace metawall::pixels

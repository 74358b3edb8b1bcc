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
  if (width == width_ && height == height_) return;
  width_ = width;
  height_ = height;
  rgba_.resize(pixelCount());
  depth_.resize(pixelCount());
  drawn_ = whole();
}

void ViewportImage::clear() {
  if (drawn_ == whole()) {
    std::fill(rgba_.begin(), rgba_.end(), 0u);
    std::fill(depth_.begin(), depth_.end(), kFarDepth);
  } else if (!drawn_.empty()) {
    const auto n = static_cast<size_t>(drawn_.x1 - drawn_.x0);
    for (int y = drawn_.y0; y < drawn_.y1; ++y) {
      const size_t at = index(drawn_.x0, y);
      std::fill_n(rgba_.begin() + static_cast<std::ptrdiff_t>(at), n, 0u);
      std::fill_n(depth_.begin() + static_cast<std::ptrdiff_t>(at), n, kFarDepth);
    }
  }
  drawn_ = {};
}

void ViewportImage::grow(const PixelBox& box) {
  const PixelBox b{std::max(box.x0, 0), std::max(box.y0, 0), std::min(box.x1, width_),
                   std::min(box.y1, height_)};
  if (b.empty()) return;
  if (drawn_.empty()) {
    drawn_ = b;
  } else {
    drawn_ = {std::min(drawn_.x0, b.x0), std::min(drawn_.y0, b.y0), std::max(drawn_.x1, b.x1),
              std::max(drawn_.y1, b.y1)};
  }
}

ViewportImage::Arrays ViewportImage::drawInto(const PixelBox& box) {
  grow(box);
  return {{rgba_.data(), pixelCount()}, {depth_.data(), pixelCount()}};
}

}  // namespace metawall::pixels

// Pixel buffers of the compositing path (docs/ARCHITECTURE.md data flow steps 5–7): the readback of
// one renderer's viewport, and the colour and depth of one display tile.
//
// Both hold one RGBA8 colour and one depth value per pixel, row-major, top row first, no padding
// between rows (stride = width). Colour is a uint32 whose bytes in memory are R, G, B, A (this
// library supports only little-endian hosts, where that is the value r | g<<8 | b<<16 | a<<24:
// see packRgba), exactly the byte order of glReadPixels(GL_RGBA, GL_UNSIGNED_BYTE) and of the
// wire's Run.rgba. Depth is window depth as a 24-bit unsigned normalized value in a uint32
// (0 = near plane, kFarDepth = far plane or nothing drawn); smaller is nearer.
//
// Threads: a buffer is a plain value; any number of threads may read it, and threads may write
// disjoint rows concurrently, but nothing here synchronizes.
#pragma once

#include <bit>
#include <cstddef>
#include <cstdint>
#include <span>
#include <vector>

namespace metawall::pixels {

static_assert(std::endian::native == std::endian::little,
              "pixel and wire layouts assume a little-endian host");

// The far depth value: a cleared tile holds it, and a viewport pixel holding it (or more) is
// vacant, i.e. nothing was drawn there.
inline constexpr uint32_t kFarDepth = 0xFFFFFF;

// The colour value whose memory bytes are r, g, b, a.
constexpr uint32_t packRgba(uint8_t r, uint8_t g, uint8_t b, uint8_t a = 255) {
  return uint32_t{r} | uint32_t{g} << 8 | uint32_t{b} << 16 | uint32_t{a} << 24;
}

// One display tile's composited image: w × h colour and depth, owned. A compositor keeps one per
// tile it scans out and reuses it every frame: clear() and the compositing functions never
// allocate; only construction and resize() to a larger size do.
class TileBuffer {
 public:
  TileBuffer() = default;
  // Precondition: width, height >= 0. Colour and depth start cleared to black / kFarDepth.
  TileBuffer(int width, int height);

  // Changes the size; contents become unspecified (call clear()). Allocates only when the new
  // pixel count exceeds every earlier one.
  void resize(int width, int height);

  // Every pixel: colour = background_rgba, depth = kFarDepth. So a pixel no fragment covers, or
  // covers only with vacant pixels, shows the background (docs/ARCHITECTURE.md step 7).
  void clear(uint32_t background_rgba);
  // Same as clear() for rows [row_begin, row_end) only; 0 <= row_begin <= row_end <= height().
  void clearRows(int row_begin, int row_end, uint32_t background_rgba);

  int width() const { return width_; }
  int height() const { return height_; }

  // width() × height() values, row-major. Writers must keep every depth value <= kFarDepth.
  std::span<uint32_t> rgba() { return {rgba_.data(), pixelCount()}; }
  std::span<const uint32_t> rgba() const { return {rgba_.data(), pixelCount()}; }
  std::span<uint32_t> depth() { return {depth_.data(), pixelCount()}; }
  std::span<const uint32_t> depth() const { return {depth_.data(), pixelCount()}; }
  // The colour as 4·width()·height() bytes R, G, B, A, ready for a PNG writer or a scan-out copy.
  std::span<const std::byte> rgbaBytes() const { return std::as_bytes(rgba()); }

  // Row y (0 <= y < height()): width() values.
  uint32_t* rgbaRow(int y) { return rgba_.data() + static_cast<size_t>(y) * width_; }
  uint32_t* depthRow(int y) { return depth_.data() + static_cast<size_t>(y) * width_; }
  const uint32_t* rgbaRow(int y) const { return rgba_.data() + static_cast<size_t>(y) * width_; }
  const uint32_t* depthRow(int y) const { return depth_.data() + static_cast<size_t>(y) * width_; }

  // Pixel (x, y), 0 <= x < width(), 0 <= y < height().
  uint32_t rgbaAt(int x, int y) const { return rgbaRow(y)[x]; }
  uint32_t depthAt(int x, int y) const { return depthRow(y)[x]; }

 private:
  size_t pixelCount() const { return static_cast<size_t>(width_) * static_cast<size_t>(height_); }

  int width_ = 0, height_ = 0;
  std::vector<uint32_t> rgba_;
  std::vector<uint32_t> depth_;
};

// One renderer's readback (docs/ARCHITECTURE.md step 5): w × h colour and depth, owned. Every
// renderer draws exactly one tile's pixel count, w × h, whatever its scale.
//
// A pixel is vacant — not sent, so the tile's background or another renderer shows there — when
// its depth is >= kFarDepth: never drawn, which includes pixels stencilled out because a finer
// level covers them (their depth stays cleared). The renderer reuses one image per frame:
// resize() allocates only when the pixel count grows.
// A rectangle of an image's pixels: columns [x0, x1), rows [y0, y1).
struct PixelBox {
  int x0 = 0, y0 = 0, x1 = 0, y1 = 0;
  bool empty() const { return x1 <= x0 || y1 <= y0; }
  friend bool operator==(const PixelBox&, const PixelBox&) = default;
};

// The image also keeps its drawn box: a rectangle outside which every pixel is vacant. Only the
// box is cleared by clear() and scanned by the fragment encoder, so a renderer whose share
// covers a corner of its viewport pays for that corner, not for the viewport. Writes through
// set() grow the box; the mutable rgba() and depth() make it the whole image (they may write
// anywhere); drawInto() grows it by a box the caller writes inside.
class ViewportImage {
 public:
  ViewportImage() = default;
  // Precondition: width, height >= 0. Starts all vacant (depth kFarDepth).
  ViewportImage(int width, int height);

  // Changes the size; a new size leaves the contents unspecified (the drawn box is then the
  // whole image), the same size keeps them.
  void resize(int width, int height);
  // Sets every pixel's colour to 0 and depth to kFarDepth (writing the drawn box only); the
  // drawn box becomes empty.
  void clear();

  int width() const { return width_; }
  int height() const { return height_; }

  // width() × height() values, row-major (colour bytes R, G, B, A; depth 24-bit in a uint32).
  // The mutable spans make the drawn box the whole image.
  std::span<uint32_t> rgba() {
    drawn_ = whole();
    return {rgba_.data(), pixelCount()};
  }
  std::span<const uint32_t> rgba() const { return {rgba_.data(), pixelCount()}; }
  std::span<uint32_t> depth() {
    drawn_ = whole();
    return {depth_.data(), pixelCount()};
  }
  std::span<const uint32_t> depth() const { return {depth_.data(), pixelCount()}; }

  // Grows the drawn box to hold `box` (clipped to the image) and returns the colour and depth
  // arrays (as rgba() and depth() do) for the caller to write inside `box` only.
  struct Arrays {
    std::span<uint32_t> rgba, depth;
  };
  Arrays drawInto(const PixelBox& box);

  // Every pixel outside it is vacant (it may hold vacant pixels too). Empty: all vacant.
  const PixelBox& drawnBox() const { return drawn_; }

  // Pixel (x, y), 0 <= x < width(), 0 <= y < height().
  void set(int x, int y, uint32_t rgba, uint32_t depth) {
    rgba_[index(x, y)] = rgba;
    depth_[index(x, y)] = depth;
    grow({x, y, x + 1, y + 1});
  }
  bool vacant(int x, int y) const { return depth_[index(x, y)] >= kFarDepth; }

 private:
  size_t pixelCount() const { return static_cast<size_t>(width_) * static_cast<size_t>(height_); }
  size_t index(int x, int y) const {
    return static_cast<size_t>(y) * static_cast<size_t>(width_) + static_cast<size_t>(x);
  }
  PixelBox whole() const { return {0, 0, width_, height_}; }
  void grow(const PixelBox& box);

  int width_ = 0, height_ = 0;
  std::vector<uint32_t> rgba_;
  std::vector<uint32_t> depth_;
  PixelBox drawn_;
};

}  // namespace metawall::pixels

// Scaling a picture down for a miniature (the thumbnail sink): the size that fits a box with the
// aspect kept, and a box filter that averages every source pixel into the output pixel it falls
// in.
//
// Pure; reentrant.
#pragma once

#include <cstddef>
#include <cstdint>
#include <span>
#include <utility>
#include <vector>

namespace metawall::scanout {

// The size of a `width × height` picture scaled down, aspect kept, to fit within
// `max_width × max_height`; never scaled up; each side at least 1. Preconditions: every argument
// >= 1.
std::pair<int, int> fitWithin(int width, int height, int max_width, int max_height);

// `src` (RGBA8, `width × height`, rows `stride` bytes apart, stride >= 4·width) scaled to
// `out_width × out_height` (each 1..width / 1..height): every output pixel is the rounded mean of
// the source pixels whose centres fall in its footprint, channel by channel (alpha too). Returns
// 4·out_width·out_height bytes, rows 4·out_width apart. Preconditions as stated; src.size() >=
// stride·(height − 1) + 4·width.
std::vector<uint8_t> downscaleBox(std::span<const uint8_t> src, int width, int height,
                                  size_t stride, int out_width, int out_height);

}  // namespace metawall::scanout

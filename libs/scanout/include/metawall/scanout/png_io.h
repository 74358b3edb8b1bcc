// PNG files of tiles and wall frames (docs/ARCHITECTURE.md step 8, `metawall-launch`'s DIR/tiles/
// and DIR/wall/): an atomic writer, so that a reader polling a directory never sees half a file,
// and a reader that turns any PNG into RGBA8, for tests and tools.
//
// Threads: both functions are reentrant; they share no state. Two writers of the same path in the
// same process at once are a bug (their temporary files would collide).
#pragma once

#include <cstddef>
#include <cstdint>
#include <filesystem>
#include <span>
#include <vector>

#include "metawall/core/result.h"

namespace metawall::scanout {

// An owned RGBA8 image: width × height pixels, bytes R, G, B, A, row-major, top row first, no
// padding between rows (stride = 4·width bytes).
struct Image {
  int width = 0, height = 0;
  std::vector<uint8_t> rgba;  // 4·width·height bytes

  // The colour of pixel (x, y) as a uint32 whose memory bytes are R, G, B, A (the layout of
  // pixels::packRgba). 0 <= x < width, 0 <= y < height.
  uint32_t pixel(int x, int y) const;
};

struct PngWriteOptions {
  // Writes an RGB PNG, dropping every pixel's A byte: what a display shows, a quarter smaller.
  // Otherwise an RGBA PNG keeps A as given.
  bool drop_alpha = false;
  // zlib level 0–9. 1 is several times faster than libpng's default 6 and about 10% larger on
  // rendered frames; sinks write a PNG per tile per frame, so speed wins.
  int compression_level = 1;
};

// Writes `width × height` pixels of RGBA8 (`rgba`, rows `stride` bytes apart, stride >= 4·width,
// rgba.size() >= stride·(height − 1) + 4·width) as the PNG file `path`. The file is encoded in
// memory and written with core::writeFileAtomic: to `path.tmp-PID` (PID of this process) first,
// which is then renamed onto `path`, so `path` either does not exist, holds its old content, or
// holds the complete new file; it never holds part of one. On failure the temporary file is
// removed and the Error names the file, e.g. "out/x.png.tmp-42: cannot create: No such file or
// directory". The parent directory must exist. No fsync: the guarantee is against readers and
// crashes of this process, not power loss.
core::Status writePngAtomic(const std::filesystem::path& path, int width, int height,
                            std::span<const uint8_t> rgba, size_t stride,
                            const PngWriteOptions& options = {});

// Reads the PNG file `path`, whatever its colour type and bit depth, as RGBA8 (grey and palette
// expanded, 16-bit reduced, missing alpha = 255). Errors name the file and say what is wrong:
// "x.png: not a PNG file (bad signature, 35 bytes)", "x.png: truncated PNG: no IEND chunk in its
// 181 bytes", "x.png: truncated or corrupt PNG: <libpng's reason>",
// "x.png: cannot open: No such file or directory". A file cut anywhere, even in its final IEND
// chunk, is refused.
core::Result<Image> readPng(const std::filesystem::path& path);

}  // namespace metawall::scanout

// The Metabuffer's z-composite in software (docs/ARCHITECTURE.md data flow step 7): a compositor
// keeps, per tile pixel, the fragment pixel with the smallest depth, replicating each fragment
// pixel s × s times (pixel replication is how the Metabuffer magnifies a coarse level).
//
// Ties. A fragment pixel replaces the tile's pixel only when its depth is strictly less than the
// tile's, so on equal depth the pixel composited earlier stays. Compositors composite a frame's
// fragments in renderer-id order, which makes every tile deterministic whatever order the
// fragments arrived in.
//
// Kernels. The same arithmetic runs in a scalar reference path and in SSE4.1 and AVX2 paths, chosen
// at run time from what the CPU supports (the binary runs on any x86-64); all give byte-identical
// tiles. setKernel() overrides the choice for tests and benchmarks.
#pragma once

#include <cstdint>

#include "metawall/pixels/image.h"
#include "metawall/v1/stream.pb.h"
#include "metawall/wall/geometry.h"

namespace metawall::pixels {

enum class Kernel {
  kAuto,    // the fastest this CPU supports: kAvx2, else kSse41, else kScalar
  kScalar,  // the reference: one pixel at a time
  kSse41,   // 4 pixels per step
  kAvx2,    // 8 pixels per step
};

// True when this CPU (and build) can run `kernel`; kAuto and kScalar always can.
bool kernelSupported(Kernel kernel);
// Makes compositeFragment use `kernel` from now on, process-wide; returns false and changes
// nothing when !kernelSupported(kernel). Call it while no thread composites (tests, benchmarks).
bool setKernel(Kernel kernel);
// The kernel compositeFragment uses now; never kAuto.
Kernel activeKernel();
// "scalar", "sse4.1", "avx2" or "auto".
const char* kernelName(Kernel kernel);

// Composites `fragment` into rows [row_begin, row_end) of `tile`, the tile that lies at
// `tile_rect` on the wall plane: every run pixel covers its s × s footprint (see
// fragment_codec.h), clipped to the tile, to those rows and away from the fragment's clips
// (Fragment.clips: no wall pixel inside one is touched), and replaces a tile pixel's colour and
// depth where its depth is strictly less than the tile's. Rows outside [row_begin, row_end) and
// the fragment are neither read nor written, so threads may composite disjoint row ranges of one
// tile at once (each thread keeps its own scratch, which grows once to the tile width and is
// reused). Allocates nothing in steady state.
//
// Preconditions (asserted; they are bugs, not bad input): validateFragment(fragment, ...) was ok;
// tile.width() == tile_rect.width and tile.height() == tile_rect.height;
// 0 <= row_begin <= row_end <= tile.height().
void compositeFragment(const v1::Fragment& fragment, const wall::Rect& tile_rect, TileBuffer& tile,
                       int row_begin, int row_end);

// All rows: compositeFragment(fragment, tile_rect, tile, 0, tile.height()).
inline void compositeFragment(const v1::Fragment& fragment, const wall::Rect& tile_rect,
                              TileBuffer& tile) {
  compositeFragment(fragment, tile_rect, tile, 0, tile.height());
}

}  // namespace metawall::pixels

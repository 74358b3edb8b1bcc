// Row kernels of compositeFragment (internal). Each z-tests n source pixels against n tile pixels
// and, where the source depth is strictly less, copies the source colour and depth into the tile.
// Sources are byte pointers with no alignment promised (they point into protobuf byte strings):
// 4·n bytes of colour and 4·n bytes of little-endian uint32 depth. Tile rows are uint32 arrays.
// All kernels give identical results; they differ only in speed.
#pragma once

#include <cstddef>
#include <cstdint>

namespace metawall::pixels::detail {

using ZRowFn = void (*)(const unsigned char* src_rgba, const unsigned char* src_depth,
                        uint32_t* dst_rgba, uint32_t* dst_depth, size_t n);

void zRowScalar(const unsigned char* src_rgba, const unsigned char* src_depth, uint32_t* dst_rgba,
                uint32_t* dst_depth, size_t n);

#if defined(__x86_64__) || defined(__i386__)
#define METAWALL_PIXELS_X86 1
// Compiled for their instruction sets with __attribute__((target)); call them only when
// __builtin_cpu_supports says the CPU has it.
void zRowSse41(const unsigned char* src_rgba, const unsigned char* src_depth, uint32_t* dst_rgba,
               uint32_t* dst_depth, size_t n);
void zRowAvx2(const unsigned char* src_rgba, const unsigned char* src_depth, uint32_t* dst_rgba,
              uint32_t* dst_depth, size_t n);
#endif

}  // namespace metawall::pixels::detail

// SSE4.1 and AVX2 row kernels. This file is compiled for baseline x86-64; only these functions
// are compiled for their instruction sets (__attribute__((target))), so the binary still runs on
// any x86-64 and composite.cpp picks one with __builtin_cpu_supports.
//
// Depth: new = min(src, dst) as unsigned 32-bit; the tile keeps its pixel exactly where
// new == dst (dst <= src), which is "replace where src < dst, ties keep the tile" without any
// assumption on the range of the values.
#include "composite_kernels.h"

#ifdef METAWALL_PIXELS_X86

#include <immintrin.h>

namespace metawall::pixels::detail {

__attribute__((target("sse4.1"))) void zRowSse41(const unsigned char* src_rgba,
                                                 const unsigned char* src_depth, uint32_t* dst_rgba,
                                                 uint32_t* dst_depth, size_t n) {
  size_t i = 0;
  for (; i + 4 <= n; i += 4) {
    const __m128i sd = _mm_loadu_si128(reinterpret_cast<const __m128i*>(src_depth + 4 * i));
    const __m128i dd = _mm_loadu_si128(reinterpret_cast<const __m128i*>(dst_depth + i));
    const __m128i sc = _mm_loadu_si128(reinterpret_cast<const __m128i*>(src_rgba + 4 * i));
    const __m128i dc = _mm_loadu_si128(reinterpret_cast<const __m128i*>(dst_rgba + i));
    const __m128i nd = _mm_min_epu32(sd, dd);
    const __m128i keep = _mm_cmpeq_epi32(nd, dd);
    _mm_storeu_si128(reinterpret_cast<__m128i*>(dst_depth + i), nd);
    _mm_storeu_si128(reinterpret_cast<__m128i*>(dst_rgba + i), _mm_blendv_epi8(sc, dc, keep));
  }
  if (i < n) zRowScalar(src_rgba + 4 * i, src_depth + 4 * i, dst_rgba + i, dst_depth + i, n - i);
}

__attribute__((target("avx2"))) void zRowAvx2(const unsigned char* src_rgba,
                                              const unsigned char* src_depth, uint32_t* dst_rgba,
                                              uint32_t* dst_depth, size_t n) {
  size_t i = 0;
  for (; i + 8 <= n; i += 8) {
    const __m256i sd = _mm256_loadu_si256(reinterpret_cast<const __m256i*>(src_depth + 4 * i));
    const __m256i dd = _mm256_loadu_si256(reinterpret_cast<const __m256i*>(dst_depth + i));
    const __m256i sc = _mm256_loadu_si256(reinterpret_cast<const __m256i*>(src_rgba + 4 * i));
    const __m256i dc = _mm256_loadu_si256(reinterpret_cast<const __m256i*>(dst_rgba + i));
    const __m256i nd = _mm256_min_epu32(sd, dd);
    const __m256i keep = _mm256_cmpeq_epi32(nd, dd);
    _mm256_storeu_si256(reinterpret_cast<__m256i*>(dst_depth + i), nd);
    _mm256_storeu_si256(reinterpret_cast<__m256i*>(dst_rgba + i), _mm256_blendv_epi8(sc, dc, keep));
  }
  if (i < n) {
    // The last 1..7 pixels with masked loads and stores: lanes past n are neither read (no fault,
    // no over-read of the protobuf string) nor written.
    const __m256i lane = _mm256_setr_epi32(0, 1, 2, 3, 4, 5, 6, 7);
    const __m256i mask = _mm256_cmpgt_epi32(_mm256_set1_epi32(static_cast<int>(n - i)), lane);
    const __m256i sd = _mm256_maskload_epi32(reinterpret_cast<const int*>(src_depth + 4 * i), mask);
    const __m256i dd = _mm256_maskload_epi32(reinterpret_cast<const int*>(dst_depth + i), mask);
    const __m256i sc = _mm256_maskload_epi32(reinterpret_cast<const int*>(src_rgba + 4 * i), mask);
    const __m256i dc = _mm256_maskload_epi32(reinterpret_cast<const int*>(dst_rgba + i), mask);
    const __m256i nd = _mm256_min_epu32(sd, dd);
    const __m256i keep = _mm256_cmpeq_epi32(nd, dd);
    _mm256_maskstore_epi32(reinterpret_cast<int*>(dst_depth + i), mask, nd);
    _mm256_maskstore_epi32(reinterpret_cast<int*>(dst_rgba + i), mask,
                           _mm256_blendv_epi8(sc, dc, keep));
  }
}

}  // namespace metawall::pixels::detail

#endif  // METAWALL_PIXELS_X86

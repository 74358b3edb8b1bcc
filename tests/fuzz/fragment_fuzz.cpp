// libFuzzer target for the compositor's network input: bytes are parsed as a v1::Fragment, checked
// by validateFragment, and an accepted fragment is composited into a small tile with the scalar
// kernel and with the fastest one. No input may crash, read outside a buffer (ASan), hit undefined
// behaviour (UBSan), or make the kernels disagree. Link metawall_pixels. Seeds: serialized
// fragments of a 64 × 48 viewport (scale 1..4) whose footprint meets the tile below.
#include <cstddef>
#include <cstdint>
#include <cstdlib>
#include <cstring>

#include "metawall/pixels/composite.h"
#include "metawall/pixels/fragment_codec.h"
#include "metawall/pixels/image.h"

namespace {

using metawall::pixels::TileBuffer;

constexpr metawall::pixels::FragmentLimits kLimits{64, 48};
// A tile of the same size as the viewport, one tile in from the wall's corner.
constexpr metawall::wall::Rect kTileRect{64, 48, 64, 48};

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  metawall::v1::Fragment fragment;
  if (!fragment.ParseFromArray(data, static_cast<int>(size))) return 0;
  if (!metawall::pixels::validateFragment(fragment, kLimits).ok()) return 0;

  static TileBuffer scalar(kTileRect.width, kTileRect.height);
  static TileBuffer fast(kTileRect.width, kTileRect.height);
  scalar.clear(0);
  fast.clear(0);
  metawall::pixels::setKernel(metawall::pixels::Kernel::kScalar);
  metawall::pixels::compositeFragment(fragment, kTileRect, scalar);
  metawall::pixels::setKernel(metawall::pixels::Kernel::kAuto);
  metawall::pixels::compositeFragment(fragment, kTileRect, fast, 0, kTileRect.height);
  if (std::memcmp(scalar.rgba().data(), fast.rgba().data(), scalar.rgba().size_bytes()) != 0 ||
      std::memcmp(scalar.depth().data(), fast.depth().data(), scalar.depth().size_bytes()) != 0) {
    std::abort();  // the kernels must agree byte for byte
  }
  return 0;
}

// libFuzzer target for parsePartition: no input may crash it, read outside the buffer (ASan) or
// hit undefined behaviour (UBSan). Build with -fsanitize=fuzzer,address,undefined and link
// metawall_mesh. Seed corpus: any file written by writePartitionFile.
#include <cstddef>
#include <cstdint>
#include <cstring>
#include <span>
#include <vector>

#include "metawall/mesh/partition_file.h"

namespace {

// parsePartition requires the alignment mmap gives; libFuzzer's data pointer has none promised.
struct alignas(metawall::mesh::kPartitionAlignment) Block {
  std::byte bytes[metawall::mesh::kPartitionAlignment];
};

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  std::vector<Block> buffer((size + sizeof(Block) - 1) / sizeof(Block));
  if (size > 0) std::memcpy(buffer.data(), data, size);
  const std::span<const std::byte> bytes(reinterpret_cast<const std::byte*>(buffer.data()), size);

  const auto view = metawall::mesh::parsePartition(bytes);
  if (!view.ok()) return 0;

  // An accepted view must be safe to use as the renderer does: touch every element and follow
  // every index and cluster range.
  const metawall::mesh::PartitionView& v = *view;
  volatile float sink = 0.0f;
  for (uint32_t index : v.indices) sink = sink + v.positions[index].x + v.normals[index].y;
  if (!v.colors.empty()) {
    for (uint32_t index : v.indices) sink = sink + static_cast<float>(v.colors[index] & 0xff);
  }
  for (const auto& c : v.clusters) {
    for (uint64_t t = c.first_triangle; t < uint64_t{c.first_triangle} + c.triangle_count; ++t) {
      sink = sink + static_cast<float>(v.indices[3 * t]);
    }
    sink = sink + c.sphere_radius;
  }
  return 0;
}

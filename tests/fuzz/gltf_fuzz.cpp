// Fuzz target: the glTF reader (tinygltf behind our checks) must refuse any bytes with an error,
// never crash, abort or hang. The bytes are read as .glb when they start with "glTF", else as
// .gltf JSON; from memory, so no buffer URI reaches the file system.
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <string_view>

#include "metawall/mesh/gltf_reader.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  auto mesh = metawall::mesh::readGltfMemory(
      std::string_view(reinterpret_cast<const char*>(data), size), "fuzz.gltf");
  if (mesh) {
    if (mesh->indices.empty() || mesh->indices.size() % 3 != 0) __builtin_trap();
    for (uint32_t i : mesh->indices) {
      if (i >= mesh->positions.size()) __builtin_trap();  // the reader promised valid indices
    }
    for (const auto& p : mesh->positions) {
      if (!std::isfinite(p.x) || !std::isfinite(p.y) || !std::isfinite(p.z)) __builtin_trap();
    }
  }
  return 0;
}

// Fuzz target: the mesh readers (OpenMesh behind our checks) must refuse any bytes with an error.
// The first byte picks the extension, since OpenMesh chooses its reader by file name.
#include <unistd.h>

#include <cstddef>
#include <cstdint>
#include <cstdio>
#include <string>

#include "metawall/mesh/mesh_io.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  if (size < 1) return 0;
  static const char* kExt[] = {".off", ".ply", ".obj", ".stl"};
  const std::string path =
      "/tmp/metawall-mesh-fuzz-" + std::to_string(getpid()) + kExt[data[0] % 4];
  FILE* f = std::fopen(path.c_str(), "wb");
  if (f == nullptr) return 0;
  std::fwrite(data + 1, 1, size - 1, f);
  std::fclose(f);
  auto mesh = metawall::mesh::readMeshFile(path);
  if (mesh) {
    for (uint32_t i : mesh->indices) {
      if (i >= mesh->positions.size()) __builtin_trap();  // the reader promised valid indices
    }
  }
  std::remove(path.c_str());
  return 0;
}

// Fuzz target: wall-file parsing and validation must refuse any input with an error, never crash.
#include <cstddef>
#include <cstdint>
#include <string_view>

#include "metawall/wall/wall_file.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const std::string_view text(reinterpret_cast<const char*>(data), size);
  auto wall = metawall::wall::parseWallFile(text, "fuzz.textproto");
  if (wall) {
    // A wall that validates must be usable by everything downstream.
    (void)metawall::wall::levelScales(*wall);
    (void)metawall::wall::wallFingerprint(*wall);
  }
  return 0;
}

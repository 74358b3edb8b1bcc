// What the launcher's integration tests share: whether the stack is built, and a file's text.
#pragma once

#include <filesystem>
#include <fstream>
#include <iterator>
#include <string>

#include "run_program.h"

namespace metawall::testing {

inline bool haveStack() {
  for (const char* b : {"metawall-stated", "metawall-renderd", "metawall-handheld"}) {
    if (!std::filesystem::exists(binPath(b))) return false;
  }
  return true;
}

#define REQUIRE_STACK()                                                                      \
  if (!::metawall::testing::haveStack())                                                     \
  GTEST_SKIP() << "metawall-stated, metawall-renderd or metawall-handheld is not built yet " \
                  "(build/bin)"

inline std::string fileText(const std::filesystem::path& path) {
  std::ifstream in(path, std::ios::binary);
  return std::string((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
}

}  // namespace metawall::testing

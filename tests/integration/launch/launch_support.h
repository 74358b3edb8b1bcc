// What the launcher's integration tests share: whether the stack is built, a file's text, and a
// tiny data set of the demo wall.
#pragma once

#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <iterator>
#include <string>

#include "run_program.h"
#include "temp_dir.h"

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

// A tiny data set of the demo wall (20,000 triangles), made once per test suite.
class DemoDataSetTest : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    data_ = new TempDir();
    auto r = runProgram({binPath("metawall-prep"), "--wall",
                         std::string(METAWALL_SOURCE_DIR) + "/deploy/walls/demo-3x3.textproto",
                         "--out", (data_->path() / "data").string(), "--synthetic", "skeleton",
                         "--triangles", "20000", "--quiet"},
                        120);
    prep_ok_ = r.exit_code == 0;
    prep_err_ = r.err;
  }
  static void TearDownTestSuite() {
    delete data_;
    data_ = nullptr;
  }
  void SetUp() override { ASSERT_TRUE(prep_ok_) << prep_err_; }
  static std::filesystem::path dataset() { return data_->path() / "data"; }

 private:
  static inline TempDir* data_ = nullptr;
  static inline bool prep_ok_ = false;
  static inline std::string prep_err_;
};

}  // namespace metawall::testing

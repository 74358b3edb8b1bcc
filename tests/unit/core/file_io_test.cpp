#include "metawall/core/file_io.h"

#include <gtest/gtest.h>
#include <sys/stat.h>
#include <unistd.h>

#include <filesystem>
#include <fstream>
#include <iterator>
#include <string>
#include <vector>

#include <fmt/format.h>

#include "temp_dir.h"

namespace metawall::core {
namespace {

namespace fs = std::filesystem;

std::string readAll(const fs::path& path) {
  std::ifstream in(path, std::ios::binary);
  return {std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>()};
}

std::vector<std::string> listDir(const fs::path& dir) {
  std::vector<std::string> names;
  for (const auto& e : fs::directory_iterator(dir)) names.push_back(e.path().filename().string());
  return names;
}

TEST(FileIo, WritesAndReplacesLeavingOnlyTheFile) {
  testing::TempDir dir;
  const fs::path path = dir / "ports";
  ASSERT_TRUE(writeFileAtomic(path, "udp=1\n"));
  EXPECT_EQ(readAll(path), "udp=1\n");
  const std::string binary("a\0b\xff", 4);
  ASSERT_TRUE(writeFileAtomic(path, binary, FileSync::kFsync));
  EXPECT_EQ(readAll(path), binary);
  ASSERT_TRUE(writeFileAtomic(path, ""));
  EXPECT_EQ(readAll(path), "");
  EXPECT_EQ(listDir(dir.path()), std::vector<std::string>{"ports"});
}

TEST(FileIo, MissingDirectoryNamesTheTemporaryFileAndWhy) {
  testing::TempDir dir;
  const fs::path path = dir / "missing" / "ports";
  const Status s = writeFileAtomic(path, "x");
  ASSERT_FALSE(s);
  EXPECT_EQ(s.error().message(), fmt::format("{}.tmp-{}: cannot create: No such file or directory",
                                             path.string(), ::getpid()));
  EXPECT_TRUE(listDir(dir.path()).empty());
}

TEST(FileIo, FailedRenameRemovesTheTemporaryFileAndKeepsTheTarget) {
  testing::TempDir dir;
  // A non-empty directory in the way: rename(2) cannot replace it with a file.
  const fs::path path = dir / "taken";
  fs::create_directories(path / "inside");
  const Status s = writeFileAtomic(path, "x");
  ASSERT_FALSE(s);
  EXPECT_EQ(s.error().message().rfind(fmt::format("{}: cannot rename {}.tmp-{} onto it: ",
                                                  path.string(), path.string(), ::getpid()),
                                      0),
            0u)
      << s.error().message();
  EXPECT_EQ(listDir(dir.path()), std::vector<std::string>{"taken"});
  EXPECT_TRUE(fs::is_directory(path / "inside"));
}

TEST(FileIo, WriteErrorsSayWhy) {
  // A full disk: the temporary name is made a link to /dev/full, which open(2) follows and
  // which refuses every write with ENOSPC.
  testing::TempDir dir;
  const fs::path path = dir / "full";
  const fs::path tmp = fmt::format("{}.tmp-{}", path.string(), ::getpid());
  fs::create_symlink("/dev/full", tmp);
  const Status s = writeFileAtomic(path, "x");
  ASSERT_FALSE(s);
  EXPECT_EQ(s.error().message(),
            fmt::format("{}: cannot write: No space left on device", tmp.string()));
  EXPECT_FALSE(fs::exists(path));
  EXPECT_FALSE(fs::is_symlink(tmp));  // the temporary name was removed
}

}  // namespace
}  // namespace metawall::core

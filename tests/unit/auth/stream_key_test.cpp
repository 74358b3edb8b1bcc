#include "metawall/auth/stream_key.h"

#include <gtest/gtest.h>
#include <stdlib.h>
#include <sys/stat.h>

#include <filesystem>

#include "temp_dir.h"

namespace metawall::auth {
namespace {

using testing::TempDir;
using testing::writeFile;

std::string privateFile(const std::string& path, std::string_view text) {
  writeFile(path, text);
  ::chmod(path.c_str(), 0600);
  return path;
}

TEST(StreamKey, AWrittenKeyIsPrivateAndLoadsBack) {
  TempDir dir;
  const auto path = dir / "stream.key";
  auto key = writeNewStreamKey(path);
  ASSERT_TRUE(key) << key.error().message();
  struct stat st {};
  ASSERT_EQ(::stat(path.c_str(), &st), 0);
  EXPECT_EQ(st.st_mode & 0777, 0600u);
  EXPECT_EQ(std::filesystem::file_size(path), 65u);  // 64 hex digits and a newline
  auto loaded = loadStreamKey(path);
  ASSERT_TRUE(loaded) << loaded.error().message();
  const std::string data = "transcript";
  EXPECT_EQ(loaded->hmac().compute(std::as_bytes(std::span(data))),
            key->hmac().compute(std::as_bytes(std::span(data))));
  // Two fresh keys differ.
  auto other = writeNewStreamKey(dir / "other.key");
  ASSERT_TRUE(other);
  EXPECT_NE(other->hmac().compute(std::as_bytes(std::span(data))),
            key->hmac().compute(std::as_bytes(std::span(data))));
}

TEST(StreamKey, BadFilesAreNamedWithWhatIsWrong) {
  TempDir dir;
  const std::string hex64(64, 'a');
  const std::string loose = writeFile(dir.file("loose.key"), hex64);
  ::chmod(loose.c_str(), 0644);
  auto r = loadStreamKey(loose);
  ASSERT_FALSE(r);
  EXPECT_EQ(r.error().message(), loose + ": mode 0644 lets others read it; chmod 600 it");

  r = loadStreamKey(privateFile(dir.file("short.key"), "abcd\n"));
  ASSERT_FALSE(r);
  EXPECT_EQ(r.error().message(), dir.file("short.key") + ": expected 64 hex digits, got 4");

  r = loadStreamKey(privateFile(dir.file("nothex.key"), std::string(63, 'a') + "g"));
  ASSERT_FALSE(r);
  EXPECT_EQ(r.error().message(), dir.file("nothex.key") + ": not hex at digit 63");

  r = loadStreamKey(dir.file("missing.key"));
  ASSERT_FALSE(r);
  EXPECT_NE(r.error().message().find("missing.key: cannot read the stream key"), std::string::npos);

  EXPECT_TRUE(loadStreamKey(privateFile(dir.file("ok.key"), "  " + std::string(64, 'F') + "\r\n")));
}

TEST(StreamKey, TheFlagWinsOverTheCredentialAndNeitherMeansNone) {
  TempDir dir;
  ::unsetenv("CREDENTIALS_DIRECTORY");
  EXPECT_FALSE(resolveStreamKeyPath(""));
  auto none = loadRequiredStreamKey("", "metawall-renderd", "--stream-key FILE");
  ASSERT_FALSE(none);
  EXPECT_NE(none.error().message().find(
                "metawall-renderd needs the wall's stream key: give --stream-key FILE, or"),
            std::string::npos);
  ::setenv("CREDENTIALS_DIRECTORY", dir.path().c_str(), 1);
  EXPECT_FALSE(resolveStreamKeyPath(""));  // the directory holds no stream-key yet
  privateFile(dir.file("stream-key"), std::string(64, '1'));
  EXPECT_EQ(resolveStreamKeyPath(""), dir / "stream-key");
  EXPECT_EQ(resolveStreamKeyPath("/etc/x.key"), std::filesystem::path("/etc/x.key"));
  EXPECT_TRUE(loadRequiredStreamKey("", "metawall-renderd", "--stream-key FILE"));
  ::unsetenv("CREDENTIALS_DIRECTORY");
}

TEST(StreamKey, NoncesAreFresh) {
  EXPECT_NE(randomNonce(), randomNonce());
}

}  // namespace
}  // namespace metawall::auth

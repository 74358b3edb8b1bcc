#include "metawall/core/log.h"

#include <fcntl.h>
#include <gtest/gtest.h>
#include <sys/stat.h>
#include <unistd.h>

#include <cstdlib>
#include <fstream>
#include <iterator>
#include <optional>
#include <string>

#include <fmt/format.h>

#include "temp_dir.h"

namespace metawall::core {
namespace {

TEST(JournalStream, MatchesOnlyTheSameDeviceAndInode) {
  EXPECT_TRUE(journalStream("8:1234", 8, 1234));
  EXPECT_FALSE(journalStream("8:1234", 8, 1235));
  EXPECT_FALSE(journalStream("8:1234", 9, 1234));
  EXPECT_FALSE(journalStream(nullptr, 8, 1234));
}

TEST(JournalStream, RejectsMalformedValues) {
  for (const char* bad :
       {"", ":", "8", "8:", ":1234", "8:1234x", "x8:1234", "8:-1234", "8 :1234", "8:1234:5"}) {
    EXPECT_FALSE(journalStream(bad, 8, 1234)) << "'" << bad << "'";
  }
}

TEST(JournalPrefix, UsesSyslogPriorities) {
  EXPECT_EQ(journalPrefix(LogLevel::kDebug), "<7>");
  EXPECT_EQ(journalPrefix(LogLevel::kInfo), "<6>");
  EXPECT_EQ(journalPrefix(LogLevel::kWarn), "<4>");
  EXPECT_EQ(journalPrefix(LogLevel::kError), "<3>");
}

TEST(FormatLogLine, KeepsThePlainFormatOffTheJournal) {
  EXPECT_EQ(formatLogLine(LogLevel::kWarn, 1.5, "metawall-stated", "late", false),
            "     1.500 metawall-stated warn: late\n");
  EXPECT_EQ(formatLogLine(LogLevel::kError, 12.25, "p", "x", true), "<3>    12.250 p error: x\n");
}

// Points fd 2 at a file for the test's lifetime, so that what logLine writes can be read back,
// and restores stderr, $JOURNAL_STREAM and the logging state afterwards.
class CapturedStderr : public ::testing::Test {
 protected:
  void SetUp() override {
    if (const char* v = std::getenv("JOURNAL_STREAM")) saved_env_ = v;
    path_ = (dir_.path() / "stderr").string();
    saved_fd_ = ::dup(STDERR_FILENO);
    ASSERT_GE(saved_fd_, 0);
    const int fd = ::open(path_.c_str(), O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC, 0600);
    ASSERT_GE(fd, 0);
    ASSERT_EQ(::dup2(fd, STDERR_FILENO), STDERR_FILENO);
    ::close(fd);
    struct stat st {};
    ASSERT_EQ(::fstat(STDERR_FILENO, &st), 0);
    self_ = fmt::format("{}:{}", static_cast<unsigned long long>(st.st_dev),
                        static_cast<unsigned long long>(st.st_ino));
    other_ = fmt::format("{}:{}", static_cast<unsigned long long>(st.st_dev),
                         static_cast<unsigned long long>(st.st_ino) + 1);
  }

  void TearDown() override {
    if (saved_fd_ >= 0) {
      ::dup2(saved_fd_, STDERR_FILENO);
      ::close(saved_fd_);
    }
    if (saved_env_) {
      ::setenv("JOURNAL_STREAM", saved_env_->c_str(), 1);
    } else {
      ::unsetenv("JOURNAL_STREAM");
    }
    initLogging("metawall_core_tests");
  }

  // Sets $JOURNAL_STREAM (or unsets it), re-reads it through initLogging and logs one warning.
  std::string logWarningWith(const std::optional<std::string>& journal_stream) {
    if (journal_stream) {
      ::setenv("JOURNAL_STREAM", journal_stream->c_str(), 1);
    } else {
      ::unsetenv("JOURNAL_STREAM");
    }
    initLogging("log-test");
    if (::ftruncate(STDERR_FILENO, 0) != 0) ADD_FAILURE() << "ftruncate";
    ::lseek(STDERR_FILENO, 0, SEEK_SET);
    logLine(LogLevel::kWarn, "disk nearly full");
    std::ifstream in(path_, std::ios::binary);
    return {std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>()};
  }

  metawall::testing::TempDir dir_;
  std::string path_;
  std::string self_;
  std::string other_;
  int saved_fd_ = -1;
  std::optional<std::string> saved_env_;
};

TEST_F(CapturedStderr, PrefixesPriorityWhenStderrIsTheJournal) {
  const std::string line = logWarningWith(self_);
  EXPECT_EQ(line.rfind("<4>", 0), 0u) << line;
  EXPECT_NE(line.find(" log-test warn: disk nearly full\n"), std::string::npos) << line;
}

TEST_F(CapturedStderr, PlainWhenJournalStreamNamesAnotherFile) {
  const std::string line = logWarningWith(other_);
  EXPECT_EQ(line.find('<'), std::string::npos) << line;
  EXPECT_NE(line.find(" log-test warn: disk nearly full\n"), std::string::npos) << line;
}

TEST_F(CapturedStderr, PlainWithoutJournalStream) {
  const std::string line = logWarningWith(std::nullopt);
  EXPECT_EQ(line.find('<'), std::string::npos) << line;
  EXPECT_NE(line.find(" log-test warn: disk nearly full\n"), std::string::npos) << line;
}

}  // namespace
}  // namespace metawall::core

#include "metawall/daemon/command_line.h"

#include <gtest/gtest.h>

#include "metawall/core/exit_codes.h"

namespace metawall::daemon {
namespace {

std::optional<int> parse(std::vector<std::string> args, int* n = nullptr) {
  CLI::App app{"test"};
  app.set_version_flag("--version", "test 1");
  int value = 0;
  app.add_option("--n", value)->required();
  std::vector<char*> argv;
  args.insert(args.begin(), "prog");
  for (auto& a : args) argv.push_back(a.data());
  auto code = parseCommandLine(app, static_cast<int>(argv.size()), argv.data());
  if (n != nullptr) *n = value;
  return code;
}

TEST(CommandLine, GoesOnAfterAGoodCommandLine) {
  int n = 0;
  EXPECT_EQ(parse({"--n", "4"}, &n), std::nullopt);
  EXPECT_EQ(n, 4);
}

TEST(CommandLine, HelpAndVersionExitZero) {
  ::testing::internal::CaptureStdout();
  EXPECT_EQ(parse({"--help"}), 0);
  EXPECT_EQ(parse({"--version"}), 0);
  EXPECT_NE(::testing::internal::GetCapturedStdout().find("test 1"), std::string::npos);
}

TEST(CommandLine, ABadCommandLineIsTheUsageCode) {
  ::testing::internal::CaptureStderr();
  EXPECT_EQ(parse({}), core::kExitUsage);
  EXPECT_EQ(parse({"--n", "x"}), core::kExitUsage);
  EXPECT_EQ(parse({"--n", "1", "--bogus"}), core::kExitUsage);
  EXPECT_NE(::testing::internal::GetCapturedStderr().find("--bogus"), std::string::npos);
}

TEST(CommandLine, SetupFailureNamesTheProgramAndIsTheSetupCode) {
  ::testing::internal::CaptureStderr();
  EXPECT_EQ(setupFailed("metawall-x", core::Error("no such wall")), core::kExitSetup);
  EXPECT_EQ(::testing::internal::GetCapturedStderr(), "metawall-x: no such wall\n");
}

}  // namespace
}  // namespace metawall::daemon

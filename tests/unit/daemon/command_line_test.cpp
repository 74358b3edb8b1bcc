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

// A program with subcommands, as metawall-ctl is: argv[0] names it in the message.
std::optional<int> parseSub(std::vector<std::string> args) {
  CLI::App app{"test"};
  std::string wall;
  app.add_option("--wall", wall);
  app.fallthrough();  // before the subcommands, which take it over when made
  app.add_subcommand("state", "");
  auto* snapshot = app.add_subcommand("snapshot", "");
  int frame = 0;
  snapshot->add_option("N", frame)->required();
  app.require_subcommand(1);
  std::vector<char*> argv;
  args.insert(args.begin(), "/usr/bin/metawall-x");
  for (auto& a : args) argv.push_back(a.data());
  return parseCommandLine(app, static_cast<int>(argv.size()), argv.data());
}

TEST(CommandLine, AMistypedSubcommandOrOptionSaysWhatWasMeant) {
  ::testing::internal::CaptureStderr();
  EXPECT_EQ(parseSub({"stat"}), core::kExitUsage);
  EXPECT_EQ(::testing::internal::GetCapturedStderr(),
            "metawall-x: unknown subcommand 'stat'; did you mean 'state'?\n"
            "Run 'metawall-x --help' for the options.\n");
  ::testing::internal::CaptureStderr();
  EXPECT_EQ(parseSub({"state", "--wal", "w"}), core::kExitUsage);
  EXPECT_EQ(::testing::internal::GetCapturedStderr(),
            "metawall-x: unknown option '--wal'; did you mean '--wall'?\n"
            "Run 'metawall-x state --help' for the options.\n");
  ::testing::internal::CaptureStderr();
  EXPECT_EQ(parseSub({"frobnicate"}), core::kExitUsage);
  EXPECT_EQ(::testing::internal::GetCapturedStderr(),
            "metawall-x: unknown subcommand 'frobnicate' (one of: state, snapshot)\n"
            "Run 'metawall-x --help' for the options.\n");
  // CLI11's own reason where no word is near a known one, in the same style.
  ::testing::internal::CaptureStderr();
  EXPECT_EQ(parseSub({"snapshot"}), core::kExitUsage);
  EXPECT_EQ(::testing::internal::GetCapturedStderr(),
            "metawall-x: N is required\nRun 'metawall-x snapshot --help' for the options.\n");
  EXPECT_EQ(parseSub({"state", "--wall", "w"}), std::nullopt);  // options after the subcommand
}

TEST(CommandLine, UsageFailedIsTheSameStyleAndTheUsageCode) {
  ::testing::internal::CaptureStderr();
  EXPECT_EQ(usageFailed("metawall-x state", "where is stated?"), core::kExitUsage);
  EXPECT_EQ(::testing::internal::GetCapturedStderr(),
            "metawall-x: where is stated?\nRun 'metawall-x state --help' for the options.\n");
}

TEST(CommandLine, SetupFailureNamesTheProgramAndIsTheSetupCode) {
  ::testing::internal::CaptureStderr();
  EXPECT_EQ(setupFailed("metawall-x", core::Error("no such wall")), core::kExitSetup);
  EXPECT_EQ(::testing::internal::GetCapturedStderr(), "metawall-x: no such wall\n");
}

}  // namespace
}  // namespace metawall::daemon

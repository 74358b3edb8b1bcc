// main()'s side of every metawall program: parsing the command line with CLI11 and the exit
// codes of metawall/core/exit_codes.h, so that each program's main() is its options and the
// wiring of its parts.
#pragma once

#include <optional>
#include <string>
#include <string_view>

#include <CLI/CLI.hpp>

#include "metawall/core/result.h"

namespace metawall::daemon {

// Parses argv into `app`. Returns nullopt when the program should go on; otherwise the code
// main() returns: 0 after --help or --version (printed by CLI11), core::kExitUsage after a bad
// command line, with usageMessage() on stderr: CLI11's reason, or, for a word near a known one,
// "unknown subcommand 'stat'; did you mean 'state'?" (likewise for a long option).
std::optional<int> parseCommandLine(CLI::App& app, int argc, char** argv);

// The one style of every program's usage error:
//   metawall-ctl: unknown subcommand 'stat'; did you mean 'state'?
//   Run 'metawall-ctl --help' for the options.
// `command` is the program, or the program and its subcommand ("metawall-ctl snapshot").
std::string usageMessage(std::string_view command, std::string_view error);

// For the checks a program makes after parsing (options that need each other): prints
// usageMessage() on stderr and returns core::kExitUsage.
int usageFailed(std::string_view command, std::string_view error);

// Prints "<program>: <error>" on stderr and returns core::kExitSetup, for the errors a program
// meets before it runs (files, options, sockets, GL).
int setupFailed(std::string_view program, const core::Error& error);

}  // namespace metawall::daemon

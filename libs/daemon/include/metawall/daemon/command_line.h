// main()'s side of every metawall program: parsing the command line with CLI11 and the exit
// codes of metawall/core/exit_codes.h, so that each program's main() is its options and the
// wiring of its parts.
#pragma once

#include <optional>
#include <string_view>

#include <CLI/CLI.hpp>

#include "metawall/core/result.h"

namespace metawall::daemon {

// Parses argv into `app`. Returns nullopt when the program should go on; otherwise the code
// main() returns: 0 after --help or --version (printed by CLI11), core::kExitUsage after a bad
// command line (CLI11's message on stderr).
std::optional<int> parseCommandLine(CLI::App& app, int argc, char** argv);

// Prints "<program>: <error>" on stderr and returns core::kExitSetup, for the errors a program
// meets before it runs (files, options, sockets, GL).
int setupFailed(std::string_view program, const core::Error& error);

}  // namespace metawall::daemon

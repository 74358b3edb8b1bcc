#include "metawall/daemon/command_line.h"

#include <cstdio>

#include <fmt/format.h>

#include "metawall/core/exit_codes.h"

namespace metawall::daemon {

std::optional<int> parseCommandLine(CLI::App& app, int argc, char** argv) {
  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    // CLI11 prints help/version (code 0) or the usage error and returns its own code; ours is
    // the same for every program.
    return app.exit(e) == 0 ? 0 : core::kExitUsage;
  }
  return std::nullopt;
}

int setupFailed(std::string_view program, const core::Error& error) {
  fmt::print(stderr, "{}: {}\n", program, error.message());
  return core::kExitSetup;
}

}  // namespace metawall::daemon

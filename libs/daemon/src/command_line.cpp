#include "metawall/daemon/command_line.h"

#include <cstdio>
#include <filesystem>
#include <string>
#include <vector>

#include <fmt/format.h>

#include "metawall/core/exit_codes.h"
#include "metawall/core/text.h"

namespace metawall::daemon {
namespace {

// The subcommand the parse reached (the deepest one given), else the program itself.
CLI::App& innermost(CLI::App& app) {
  CLI::App* at = &app;
  for (;;) {
    const auto given = at->get_subcommands();
    if (given.empty()) return *at;
    at = given.front();
  }
}

// A hint for the first word CLI11 could not place: a mistyped subcommand ("stat": did you mean
// 'state'?) or a mistyped long option ("--wal": did you mean '--wall'?). Empty when none is near.
std::string didYouMean(CLI::App& app) {
  CLI::App& at = innermost(app);
  std::vector<std::string> names;
  for (const CLI::App* sub : at.get_subcommands([](CLI::App*) { return true; })) {
    // every subcommand, given or not
    names.push_back(sub->get_name());
  }
  std::vector<std::string> options;
  for (const CLI::App* a = &at; a != nullptr; a = a->get_parent()) {
    for (const CLI::Option* o : a->get_options()) {
      for (const std::string& l : o->get_lnames()) options.push_back("--" + l);
    }
  }
  for (const std::string& word : app.remaining(true)) {
    const bool option = word.starts_with("--");
    const std::string bare = option ? word.substr(0, word.find('=')) : word;
    const auto& pool = option ? options : names;
    if (pool.empty()) continue;
    const std::vector<std::string_view> candidates(pool.begin(), pool.end());
    // An exact match is a known word in the wrong place: CLI11's own reason says it better.
    if (auto near = core::closestMatch(bare, candidates); near && *near != bare) {
      return fmt::format("{} '{}'; did you mean '{}'?",
                         option ? "unknown option" : "unknown subcommand", bare, *near);
    }
    if (!option) {
      return fmt::format("unknown subcommand '{}' (one of: {})", bare, fmt::join(names, ", "));
    }
  }
  return {};
}

std::string commandName(CLI::App& app, std::string_view program) {
  std::string name(program);
  std::vector<std::string> subs;
  for (const CLI::App* a = &innermost(app); a != &app; a = a->get_parent()) {
    subs.insert(subs.begin(), a->get_name());
  }
  for (const auto& s : subs) name += " " + s;
  return name;
}

}  // namespace

std::optional<int> parseCommandLine(CLI::App& app, int argc, char** argv) {
  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    // --help and --version: CLI11 prints them and the code is 0.
    if (e.get_exit_code() == 0) return app.exit(e);
    // Every other parse error in one style for every program: what is wrong, a hint where a
    // word is near a known one, and where the options are; the code is the usage code.
    const std::string program =
        std::filesystem::path(argc > 0 ? argv[0] : "metawall").filename().string();
    const std::string hint = didYouMean(app);
    std::fputs(usageMessage(commandName(app, program), hint.empty() ? e.what() : hint).c_str(),
               stderr);
    return core::kExitUsage;
  }
  return std::nullopt;
}

std::string usageMessage(std::string_view command, std::string_view error) {
  const std::string program(command.substr(0, command.find(' ')));
  return fmt::format("{}: {}\nRun '{} --help' for the options.\n", program, error, command);
}

int usageFailed(std::string_view command, std::string_view error) {
  std::fputs(usageMessage(command, error).c_str(), stderr);
  return core::kExitUsage;
}

int setupFailed(std::string_view program, const core::Error& error) {
  fmt::print(stderr, "{}: {}\n", program, error.message());
  return core::kExitSetup;
}

}  // namespace metawall::daemon

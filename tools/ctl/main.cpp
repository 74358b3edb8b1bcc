// metawall-ctl: a small tool around stated's query endpoint (libs/state QueryClient).
//
//   metawall-ctl --query ADDR state         the current snapshot as JSON
//   metawall-ctl --query ADDR snapshot N    the snapshot latched for frame N (latches it if new)
//   metawall-ctl --query ADDR stats         stated's counters as JSON
//
// ADDR is "tcp:HOST:PORT", "HOST:PORT" or "unix:PATH". JSON is protobuf's JSON printer's, field
// names as in snapshot.proto (preserving_proto_field_names), so scripts read the schema's names.
#include <cstdio>
#include <string>

#include <fmt/format.h>
#include <google/protobuf/util/json_util.h>
#include <CLI/CLI.hpp>

#include "metawall/core/exit_codes.h"
#include "metawall/core/log.h"
#include "metawall/daemon/command_line.h"
#include "metawall/state/query_client.h"

using metawall::core::kExitFailure;

namespace {

int printJson(const google::protobuf::Message& message) {
  std::string json;
  google::protobuf::util::JsonPrintOptions options;
  options.add_whitespace = true;
  options.preserve_proto_field_names = true;
  options.always_print_primitive_fields = true;
  if (const auto status = google::protobuf::util::MessageToJsonString(message, &json, options);
      !status.ok()) {
    fmt::print(stderr, "metawall-ctl: cannot print JSON: {}\n", status.ToString());
    return kExitFailure;
  }
  fmt::print("{}", json);
  if (json.empty() || json.back() != '\n') fmt::print("\n");
  return 0;
}

}  // namespace

int main(int argc, char** argv) {
  metawall::core::initLogging("metawall-ctl");
  CLI::App app{"metawall-ctl: query metawall-stated (state, snapshot N, stats) and print JSON."};
  app.set_version_flag("--version", std::string("metawall-ctl ") + METAWALL_VERSION);
  std::string address;
  int timeout_ms = 2000;
  app.add_option("--query", address, "stated's query endpoint: tcp:HOST:PORT or unix:PATH")
      ->required();
  app.add_option("--timeout-ms", timeout_ms, "connect and answer timeout")
      ->capture_default_str()
      ->check(CLI::PositiveNumber);
  app.require_subcommand(1);
  app.add_subcommand("state", "print the current snapshot as JSON");
  auto* snapshot = app.add_subcommand("snapshot", "print the snapshot latched for frame N");
  uint64_t frame = 0;
  snapshot->add_option("N", frame, "frame number, >= 1")->required()->check(CLI::PositiveNumber);
  app.add_subcommand("stats", "print stated's counters as JSON");
  if (auto code = metawall::daemon::parseCommandLine(app, argc, argv)) return *code;

  auto client = metawall::state::QueryClient::connect(address, timeout_ms);
  if (!client) {
    fmt::print(stderr, "metawall-ctl: {}\n", client.error().message());
    return kExitFailure;
  }
  const std::string command = app.get_subcommands().front()->get_name();
  if (command == "stats") {
    auto stats = client->stats();
    if (!stats) {
      fmt::print(stderr, "metawall-ctl: {}\n", stats.error().message());
      return kExitFailure;
    }
    return printJson(*stats);
  }
  auto result = command == "state" ? client->current() : client->snapshot(frame);
  if (!result) {
    fmt::print(stderr, "metawall-ctl: {}\n", result.error().message());
    return kExitFailure;
  }
  return printJson(*result);
}

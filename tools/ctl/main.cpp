// metawall-ctl: a small tool around stated's query endpoint (libs/state QueryClient).
//
//   metawall-ctl --query ADDR state         the current snapshot as JSON
//   metawall-ctl --query ADDR snapshot N    the snapshot latched for frame N, else the current
//                                           state; latches nothing (a tool must not steer what
//                                           the renderers see)
//   metawall-ctl --query ADDR stats         stated's counters as JSON
//   metawall-ctl stream-key FILE [--force]  writes a fresh stream key for a wall
//
// ADDR is "tcp:HOST:PORT", "HOST:PORT" or "unix:PATH". Where stated requires the wall's stream key,
// give it with --stream-key FILE (or the systemd credential stream-key) and the wall file with
// --wall FILE: the handshake names the wall's fingerprint, and ctl says it is a tool (role TOOL).
// JSON is protobuf's JSON printer's, field names as in snapshot.proto
// (preserving_proto_field_names), so scripts read the schema's names.
#include <cstdio>
#include <filesystem>
#include <optional>
#include <string>

#include <fmt/format.h>
#include <google/protobuf/util/json_util.h>
#include <CLI/CLI.hpp>

#include "metawall/auth/stream_key.h"
#include "metawall/core/exit_codes.h"
#include "metawall/core/log.h"
#include "metawall/daemon/command_line.h"
#include "metawall/state/query_client.h"
#include "metawall/wall/wall_file.h"

using metawall::core::kExitFailure;
using metawall::core::kExitUsage;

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

int failed(const metawall::core::Error& error) {
  fmt::print(stderr, "metawall-ctl: {}\n", error.message());
  return kExitFailure;
}

// `metawall-ctl stream-key FILE`: a fresh key, never over an existing file unless `force`.
int writeStreamKey(const std::string& path, bool force) {
  std::error_code ec;
  if (!force && std::filesystem::exists(path, ec)) {
    fmt::print(stderr,
               "metawall-ctl: {} exists; every daemon of its wall holds that key, so it is "
               "kept (give --force to replace it)\n",
               path);
    return kExitFailure;
  }
  if (auto key = metawall::auth::writeNewStreamKey(path); !key) return failed(key.error());
  fmt::print("wrote a new stream key to {} (mode 0600)\n", path);
  return 0;
}

}  // namespace

int main(int argc, char** argv) {
  metawall::core::initLogging("metawall-ctl");
  CLI::App app{
      "metawall-ctl: query metawall-stated (state, snapshot N, stats) and print JSON, or write a "
      "wall's stream key (stream-key FILE)."};
  app.set_version_flag("--version", std::string("metawall-ctl ") + METAWALL_VERSION);
  std::string address;
  std::string stream_key_path;
  std::string wall_path;
  int timeout_ms = 2000;
  app.add_option("--query", address,
                 "stated's query endpoint: tcp:HOST:PORT or unix:PATH (state, snapshot, stats)");
  app.add_option("--stream-key", stream_key_path,
                 "the wall's stream key, for a stated that requires it (default: the systemd "
                 "credential stream-key, if any); needs --wall")
      ->check(CLI::ExistingFile);
  app.add_option("--wall", wall_path, "the wall file, whose fingerprint the handshake names")
      ->check(CLI::ExistingFile);
  app.add_option("--timeout-ms", timeout_ms, "connect and answer timeout")
      ->capture_default_str()
      ->check(CLI::PositiveNumber);
  app.require_subcommand(1);
  app.add_subcommand("state", "print the current snapshot as JSON");
  auto* snapshot = app.add_subcommand(
      "snapshot",
      "print the snapshot latched for frame N, else the current state (frame 0); reads without "
      "latching, so it never changes what the renderers see");
  uint64_t frame = 0;
  snapshot->add_option("N", frame, "frame number, >= 1")->required()->check(CLI::PositiveNumber);
  app.add_subcommand("stats", "print stated's counters as JSON");
  auto* stream_key = app.add_subcommand(
      "stream-key", "write a fresh stream key (64 hex digits, mode 0600) to FILE for a wall");
  std::string key_out;
  bool force = false;
  stream_key->add_option("FILE", key_out, "where to write it")->required();
  stream_key->add_flag("--force", force, "replace an existing file");
  if (auto code = metawall::daemon::parseCommandLine(app, argc, argv)) return *code;

  const std::string command = app.get_subcommands().front()->get_name();
  if (command == "stream-key") return writeStreamKey(key_out, force);
  if (address.empty()) {
    fmt::print(stderr, "metawall-ctl: {} needs --query ADDR (stated's query endpoint)\n", command);
    return kExitUsage;
  }

  // The stream key, where one is given or configured, and with it the wall's fingerprint.
  std::optional<metawall::auth::StreamKey> key;
  std::optional<metawall::state::QueryAuth> auth;
  if (const auto path = metawall::auth::resolveStreamKeyPath(stream_key_path)) {
    if (wall_path.empty()) {
      fmt::print(stderr,
                 "metawall-ctl: the stream key needs --wall FILE: the handshake names the wall's "
                 "fingerprint\n");
      return kExitUsage;
    }
    auto loaded = metawall::auth::loadStreamKey(*path);
    if (!loaded) return failed(loaded.error());
    key.emplace(std::move(*loaded));
    auto wall = metawall::wall::loadWallFile(wall_path);
    if (!wall) return failed(wall.error());
    auth = metawall::state::QueryAuth{
        &*key, {metawall::v1::Hello::TOOL, 0}, metawall::wall::wallFingerprint(*wall)};
  }

  auto client = metawall::state::QueryClient::connect(address, timeout_ms, auth);
  if (!client) return failed(client.error());
  if (command == "stats") {
    auto stats = client->stats();
    if (!stats) return failed(stats.error());
    return printJson(*stats);
  }
  auto result = command == "state" ? client->current() : client->peek(frame);
  if (!result) return failed(result.error());
  return printJson(*result);
}

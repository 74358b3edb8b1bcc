// metawall-ctl: a small tool around stated's query endpoint (libs/state QueryClient).
//
//   metawall-ctl [--wall FILE | --stated ADDR] state        the current snapshot as JSON, with
//                                                           the devices driving the gaze, the
//                                                           orientation and the head
//   metawall-ctl [--wall FILE | --stated ADDR] snapshot N   the snapshot latched for frame N, else
//                                                           the current state; latches nothing (a
//                                                           tool must not steer what the
//                                                           renderers see)
//   metawall-ctl [--wall FILE | --stated ADDR] stats        stated's counters as JSON
//   metawall-ctl stream-key FILE [--force]                  writes a fresh stream key for a wall
//
// stated's address comes from --stated (tcp:HOST:PORT, HOST:PORT or unix:PATH), else from the
// wall file's stated.query: --wall FILE, else the wall a node's units install
// (/etc/metawall/wall.textproto) where there is one. Where stated requires the wall's stream
// key, ctl proves it (role TOOL, the handshake naming the wall's fingerprint): --stream-key FILE,
// else the systemd credential stream-key, else the stream.key beside the wall file. Options go
// before or after the subcommand. JSON: libs/state message_json.h (numbers as numbers, times as
// ISO 8601 beside the raw microseconds).
#include <cstdio>
#include <filesystem>
#include <optional>
#include <string>

#include <fmt/format.h>
#include <CLI/CLI.hpp>

#include "metawall/auth/stream_key.h"
#include "metawall/core/exit_codes.h"
#include "metawall/core/log.h"
#include "metawall/daemon/command_line.h"
#include "metawall/state/message_json.h"
#include "metawall/state/query_client.h"
#include "metawall/wall/roles.h"
#include "metawall/wall/wall_file.h"

using metawall::core::kExitFailure;

namespace {

// Where a node's units install the wall file (metawall-launch units --config-dir's default).
constexpr const char* kNodeWall = "/etc/metawall/wall.textproto";

int printJson(const google::protobuf::Message& message) {
  fmt::print("{}\n", metawall::state::messageJson(message).dump(2));
  return 0;
}

// A snapshot with who drives what beside it: "drivers": {"gaze": ID, "orientation": ID, "head":
// ID}, null where no device does (libs/wall roles.h, with the wall file's roles where one is
// known, as the renderers pick them).
int printSnapshot(const metawall::v1::Snapshot& snapshot, const metawall::v1::Roles& roles) {
  nlohmann::json json = metawall::state::messageJson(snapshot);
  const auto drivers = metawall::wall::driversOf(snapshot, roles);
  const auto id = [](const metawall::v1::DeviceState* d) {
    return d == nullptr ? nlohmann::json(nullptr) : nlohmann::json(d->device_id());
  };
  json["drivers"] = {{"gaze", id(drivers.gaze)},
                     {"orientation", id(drivers.orientation)},
                     {"head", id(drivers.head)}};
  fmt::print("{}\n", json.dump(2));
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
  app.add_option("--stated,--query", address,
                 "stated's query address: tcp:HOST:PORT, HOST:PORT or unix:PATH (default: the wall "
                 "file's stated.query)");
  app.add_option("--wall", wall_path,
                 std::string("the wall file: where stated is, and the fingerprint the handshake "
                             "names (default: ") +
                     kNodeWall + " where it exists)")
      ->check(CLI::ExistingFile);
  app.add_option("--stream-key", stream_key_path,
                 "the wall's stream key, for a stated that requires it (default: the systemd "
                 "credential stream-key, else stream.key beside the wall file, if any)")
      ->check(CLI::ExistingFile);
  app.add_option("--timeout-ms", timeout_ms, "connect and answer timeout")
      ->capture_default_str()
      ->check(CLI::PositiveNumber);
  // The options may follow the subcommand too (metawall-ctl state --wall FILE); set before the
  // subcommands are made, which take it over then.
  app.fallthrough();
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
  const std::string usage = "metawall-ctl " + command;
  std::error_code ec;
  if (wall_path.empty() && std::filesystem::exists(kNodeWall, ec)) wall_path = kNodeWall;
  std::optional<metawall::v1::WallFile> wall;
  if (!wall_path.empty()) {
    auto loaded = metawall::wall::loadWallFile(wall_path);
    if (!loaded) return failed(loaded.error());
    wall.emplace(std::move(*loaded));
    if (address.empty()) address = wall->stated().query();
  }
  if (address.empty()) {
    return metawall::daemon::usageFailed(
        usage, "where is stated? Give --wall FILE (its stated.query) or --stated ADDR");
  }

  // The stream key, where one is given or configured, and with it the wall's fingerprint.
  std::optional<metawall::auth::StreamKey> key;
  std::optional<metawall::state::QueryAuth> auth;
  auto key_path = metawall::auth::resolveStreamKeyPath(stream_key_path);
  if (!key_path && wall) {
    const auto beside = std::filesystem::path(wall_path).parent_path() / "stream.key";
    if (std::filesystem::exists(beside, ec)) key_path = beside;
  }
  if (key_path) {
    if (!wall) {
      return metawall::daemon::usageFailed(
          usage, "the stream key needs --wall FILE: the handshake names the wall's fingerprint");
    }
    auto loaded = metawall::auth::loadStreamKey(*key_path);
    if (!loaded) return failed(loaded.error());
    key.emplace(std::move(*loaded));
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
  return printSnapshot(*result, wall ? wall->roles() : metawall::v1::Roles::default_instance());
}

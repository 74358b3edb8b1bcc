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
//   metawall-ctl pair --wall FILE [--stream-key FILE] [--device N] [--valid DURATION]
//                [--png FILE] [--png-scale N] [--url BASE]                  a web handheld's page
//                URL with a
//                                                           pairing token, and its QR code
//
// stated's address comes from --stated (tcp:HOST:PORT, HOST:PORT or unix:PATH), else from the
// wall file's stated.query: --wall FILE, else the wall a node's units install
// (/etc/metawall/wall.textproto) where there is one. Where stated requires the wall's stream
// key, ctl proves it (role TOOL, the handshake naming the wall's fingerprint): --stream-key FILE,
// else the systemd credential stream-key, else the stream.key beside the wall file. Options go
// before or after the subcommand. JSON: libs/state message_json.h (numbers as numbers, times as
// ISO 8601 beside the raw microseconds).
#include <unistd.h>

#include <chrono>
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
#include "metawall/wall/viewers.h"
#include "metawall/wall/wall_file.h"
#include "metawall/web/pairing.h"
#include "pair.h"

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
// known, as the renderers pick them), and "viewers": [ID, ...], the devices whose gaze has a
// pyramid (wall/viewers.h, up to the wall's max_viewers; null for the centre without a device).
int printSnapshot(const metawall::v1::Snapshot& snapshot, const metawall::v1::Roles& roles,
                  int max_viewers) {
  nlohmann::json json = metawall::state::messageJson(snapshot);
  const auto drivers = metawall::wall::driversOf(snapshot, roles);
  const auto id = [](const metawall::v1::DeviceState* d) {
    return d == nullptr ? nlohmann::json(nullptr) : nlohmann::json(d->device_id());
  };
  json["drivers"] = {{"gaze", id(drivers.gaze)},
                     {"orientation", id(drivers.orientation)},
                     {"head", id(drivers.head)}};
  json["viewers"] = nlohmann::json::array();
  for (const auto& v : metawall::wall::viewersOf(snapshot, roles, max_viewers)) {
    json["viewers"].push_back(v.device ? nlohmann::json(*v.device) : nlohmann::json(nullptr));
  }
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

struct PairOptions {
  std::optional<uint32_t> device;
  std::string valid = "12h";
  std::string png;
  int png_scale = 8;  // pixels per module of the PNG
  std::string url;
};

// This machine's name, for a page URL whose listen address is a wildcard.
std::string hostName() {
  char name[256] = {};
  if (::gethostname(name, sizeof(name) - 1) != 0 || name[0] == 0) return "localhost";
  return name;
}

// The page's base URL: --url, else the web section's public_url, else "http://" + its listen
// address (webd's default where it has none) with a wildcard host replaced by this machine's name.
std::string pageBase(const metawall::v1::WallFile& wall, const std::string& flag) {
  std::string base = !flag.empty() ? flag : wall.web().public_url();
  if (base.empty()) {
    const std::string listen = wall.web().listen().empty() ? "0.0.0.0:8080" : wall.web().listen();
    auto hp = metawall::core::parseHostPort(listen);
    std::string host = hp ? hp->host : "";
    if (host.empty() || host == "0.0.0.0" || host == "::" || host == "*") host = hostName();
    base = "http://" + metawall::core::formatHostPort(host, hp ? hp->port : 8080);
  }
  while (base.ends_with('/')) base.pop_back();
  return base;
}

// `metawall-ctl pair`: a token for the device asked for, else for the lowest web device that is
// not live in stated's current state (stated asked with `client`; first_device where it cannot
// be asked).
int pair(const metawall::v1::WallFile& wall, const metawall::auth::StreamKey& key,
         const std::string& address, const std::optional<metawall::state::QueryAuth>& auth,
         int timeout_ms, const PairOptions& o) {
  // A wall without a web section: webd's defaults (the loader fills them in where there is one).
  const uint32_t first =
      wall.has_web() ? wall.web().first_device() : metawall::wall::kDefaultWebFirstDevice;
  const uint32_t count =
      wall.has_web() ? wall.web().max_phones() : metawall::wall::kDefaultWebMaxPhones;
  const uint32_t last = first + count - 1;
  const auto valid_s = metawall::ctl::parseDuration(o.valid);
  if (!valid_s) {
    return metawall::daemon::usageFailed(
        "metawall-ctl pair",
        fmt::format("--valid '{}': expected a duration such as 30m, 12h or 7d", o.valid));
  }
  uint32_t device = first;
  if (o.device) {
    if (*o.device < first || *o.device > last) {
      return metawall::daemon::usageFailed(
          "metawall-ctl pair",
          fmt::format("--device {} is not a web handheld device ({}..{})", *o.device, first, last));
    }
    device = *o.device;
  } else {
    auto client = address.empty()
                      ? metawall::core::Result<metawall::state::QueryClient>(
                            metawall::core::Error("the wall file names no stated.query"))
                      : metawall::state::QueryClient::connect(address, timeout_ms, auth);
    auto snapshot =
        client ? client->current() : metawall::core::Result<metawall::v1::Snapshot>(client.error());
    if (!snapshot) {
      fmt::print(stderr,
                 "metawall-ctl pair: cannot ask stated which web devices are live ({}); "
                 "pairing device {}\n",
                 snapshot.error().message(), first);
    } else {
      std::optional<uint32_t> free;
      for (uint32_t d = first; d <= last && !free; ++d) {
        bool live = false;
        for (const auto& s : snapshot->devices()) live = live || (s.device_id() == d && !s.stale());
        if (!live) free = d;
      }
      if (!free) {
        fmt::print(stderr,
                   "metawall-ctl pair: every web device ({}..{}) is live; pairing device {} "
                   "takes it over\n",
                   first, last, first);
      }
      device = free.value_or(first);
    }
  }
  const int64_t now = std::chrono::duration_cast<std::chrono::seconds>(
                          std::chrono::system_clock::now().time_since_epoch())
                          .count();
  const std::string token = metawall::web::makePairingToken(key, device, now + *valid_s);
  const std::string url = pageBase(wall, o.url) + "/#t=" + token;
  auto qr = metawall::ctl::encodeQr(url);
  if (!qr) return failed(qr.error());
  fmt::print("handheld page: {}\n", url);
  fmt::print("device {}, valid until {}\n\n{}", device, metawall::web::formatUtc(now + *valid_s),
             metawall::ctl::qrText(*qr));
  if (!o.png.empty()) {
    if (auto s = metawall::ctl::writeQrPng(*qr, o.png, o.png_scale); !s) return failed(s.error());
    fmt::print("wrote the QR code to {}\n", o.png);
  }
  return 0;
}

}  // namespace

int main(int argc, char** argv) {
  metawall::core::initLogging("metawall-ctl");
  CLI::App app{
      "metawall-ctl: query metawall-stated (state, snapshot N, stats) and print JSON, write a "
      "wall's stream key (stream-key FILE), or pair a phone with the web handheld (pair)."};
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
  auto* pair_command = app.add_subcommand(
      "pair",
      "print the web handheld's page URL with a pairing token for one phone, and its QR code");
  PairOptions pair_options;
  pair_command->add_option("--device", pair_options.device,
                           "the web device to pair (default: the lowest one not live in "
                           "stated's state, else the wall's web.first_device)");
  pair_command
      ->add_option("--valid", pair_options.valid, "how long the token is valid: 30m, 12h, 7d")
      ->capture_default_str();
  pair_command->add_option("--png", pair_options.png,
                           "also write the QR code as a PNG here (atomically), for the wall");
  pair_command->add_option("--png-scale", pair_options.png_scale, "pixels per module of the PNG")
      ->check(CLI::Range(1, 32))
      ->capture_default_str();
  pair_command->add_option("--url", pair_options.url,
                           "the page's base URL (default: the wall's web.public_url, else "
                           "http:// + web.listen, a wildcard host replaced by this host's name)");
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
  if (address.empty() && command != "pair") {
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
  if (command == "pair") {
    if (!wall) {
      return metawall::daemon::usageFailed(
          usage, "pair needs --wall FILE: its web section says which devices phones are");
    }
    if (!key) {
      return metawall::daemon::usageFailed(
          usage, "pair needs the wall's stream key (--stream-key FILE): it signs the token");
    }
    return pair(*wall, *key, address, auth, timeout_ms, pair_options);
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
  return printSnapshot(*result, wall ? wall->roles() : metawall::v1::Roles::default_instance(),
                       wall ? static_cast<int>(wall->max_viewers()) : 1);
}

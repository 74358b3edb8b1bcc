// metawall-stated: the state server (docs/ARCHITECTURE.md data flow steps 1 and 3). It receives
// handheld packets over UDP and USB pointer reports, keeps the newest state per device, and latches
// one snapshot per frame for the renderers. The loop is StatedDaemon; the rules are libs/state's.
//
//   metawall-stated --wall FILE [--udp HOST:PORT] [--query tcp:HOST:PORT] [--query unix:PATH]
//                   [--metrics HOST:PORT] [--keys FILE] [--stale-ms N] [--port-file FILE]
//                   [--rate-limit PPS] [--rate-burst N] [--udp-batch N]
//                   [--stream-key FILE] [--open-queries] [--max-clock-skew-ms N]
//                   [--max-devices N] [--max-pending N] [--max-query-connections N]
//                   [--query-idle-timeout-ms N]
#include <cstdio>
#include <string>
#include <vector>

#include <fmt/format.h>
#include <CLI/CLI.hpp>

#include "metawall/core/exit_codes.h"
#include "metawall/core/log.h"
#include "metawall/daemon/command_line.h"
#include "metawall/net/event_loop.h"
#include "stated_daemon.h"

using metawall::core::kExitFailure;

int main(int argc, char** argv) {
  metawall::core::initLogging("metawall-stated");
  CLI::App app{
      "metawall-stated: receive handheld packets (UDP, HMAC-SHA256 signed when keys are given)\n"
      "and USB pointer reports, keep the newest state per device, and latch one snapshot per\n"
      "frame for the renderers (queries: length-prefixed protobuf on TCP or a UNIX socket)."};
  app.set_version_flag("--version", std::string("metawall-stated ") + METAWALL_VERSION);

  metawall::stated::StatedDaemonOptions o;
  uint32_t stale_ms = 0;
  app.add_option("--wall", o.wall_path, "wall file (protobuf text format)")
      ->required()
      ->check(CLI::ExistingFile);
  app.add_option("--udp", o.udp, "HOST:PORT for handheld packets (default: the wall file's)");
  app.add_option("--query", o.queries,
                 "query endpoint, repeatable: tcp:HOST:PORT or unix:PATH (default: the wall "
                 "file's)");
  // --http: its first name, before every daemon's /metrics address was --metrics.
  app.add_option("--metrics,--http", o.http,
                 "serve /metrics on HOST:PORT (default: the wall file's stated.http); port 0 lets "
                 "the kernel pick");
  app.add_option("--keys", o.keys_path,
                 "device keys file, lines 'DEVICE_ID HEXKEY' (default: the wall file's "
                 "keys_file; none: unsigned packets are accepted)");
  auto* stale_opt = app.add_option("--stale-ms", stale_ms,
                                   "a device is stale after this long without a packet "
                                   "(default: the wall file's stated.stale_after_ms, 2000)");
  app.add_option("--stream-key", o.stream_key_path,
                 "the wall's stream key (a file of 64 hex digits, mode 0600); default: the systemd "
                 "credential stream-key ($CREDENTIALS_DIRECTORY/stream-key). Where stated has a "
                 "key, every query stream must prove it first; without one the query endpoint "
                 "is open")
      ->check(CLI::ExistingFile);
  app.add_flag("--open-queries", o.open_queries,
               "serve queries without the stream key's handshake; the handshake is on by "
               "default where the wall has a key");
  app.add_option("--max-clock-skew-ms", o.max_clock_skew_ms,
                 "with device keys, a packet's send_time_us must be within this of stated's "
                 "clock, else it is dropped as clock_skew; 0 = unchecked")
      ->capture_default_str();
  app.add_option("--max-devices", o.max_devices,
                 "devices tracked at most; a new device then takes the place of the stale device "
                 "seen longest ago, or its packets are dropped as too_many_devices. A snapshot of "
                 "this many devices must fit a query answer (16 MiB: at most 15751)")
      ->capture_default_str()
      ->check(CLI::PositiveNumber);
  app.add_option("--max-pending", o.max_pending,
                 "frame-locked packets kept at most, all devices together (4096 per device, and "
                 "once a frame is latched none over 4096 frames beyond it); beyond it stale "
                 "devices' packets go first, then those furthest ahead")
      ->capture_default_str()
      ->check(CLI::PositiveNumber);
  app.add_option("--max-query-connections", o.max_query_connections,
                 "query streams open at once; a new one then replaces one silent for a second "
                 "or more, or is closed at once")
      ->capture_default_str()
      ->check(CLI::PositiveNumber);
  app.add_option("--query-idle-timeout-ms", o.query_idle_timeout_ms,
                 "close a query stream that sends nothing for this long (renderers ask every "
                 "frame and dial again); 0 = never")
      ->capture_default_str();
  app.add_option("--port-file", o.port_file,
                 "write 'udp=HOST:PORT', 'query=ADDR' (one per address) and 'metrics=HOST:PORT' "
                 "lines here once bound");
  app.add_option("--rate-limit", o.rate_limit.packets_per_second,
                 "packets per second allowed per source address; 0 = no limit")
      ->capture_default_str()
      ->check(CLI::NonNegativeNumber);
  app.add_option("--rate-burst", o.rate_limit.burst, "packets a quiet source may send at once")
      ->capture_default_str()
      ->check(CLI::PositiveNumber);
  app.add_option("--udp-batch", o.udp_batch, "datagrams per recvmmsg call")
      ->capture_default_str()
      ->check(CLI::Range(1, 1024));
  app.add_option("--run-ms", o.run_ms, "exit after this many milliseconds (tests); 0 = never")
      ->capture_default_str();
  if (auto code = metawall::daemon::parseCommandLine(app, argc, argv)) return *code;
  if (stale_opt->count() > 0) {
    if (stale_ms == 0)
      return metawall::daemon::usageFailed("metawall-stated", "--stale-ms must be > 0");
    o.stale_ms = stale_ms;
  }

  metawall::net::EventLoop loop;
  auto daemon = metawall::stated::StatedDaemon::create(loop, std::move(o));
  if (!daemon) return metawall::daemon::setupFailed("metawall-stated", daemon.error());
  if (auto s = (*daemon)->run(); !s) {
    fmt::print(stderr, "metawall-stated: {}\n", s.error().message());
    return kExitFailure;
  }
  return 0;
}

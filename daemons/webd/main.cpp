// metawall-webd: the web handheld. Serves one page (daemons/webd/page/, embedded) over HTTP and
// its WebSocket /ws (subprotocol metawall.v1); a phone that opens the page with a pairing token
// (metawall-ctl pair) becomes a device of its own whose gaze, axes and zoom webd numbers, signs
// and sends to metawall-stated over UDP as a handheld would (docs/ARCHITECTURE.md "Web
// handheld"). The logic is libs/web's; this is the loop around it.
//
//   metawall-webd (--wall FILE | --udp HOST:PORT --query ADDRESS) --stream-key FILE
//                 [--listen HOST:PORT] [--port-file FILE] [--keys FILE] [--first-device N]
//                 [--max-phones N] [--thumbnail FILE] [--metrics HOST:PORT]
//                 [--rate-limit N] [--rate-burst N]
//
// Threads: the main thread runs the daemon shell's loop (signals, /metrics, the watchdog); the
// WebSocket thread runs libwebsockets' own loop (Debian's lws has no libevent integration) and
// owns every session; a poller thread asks stated for its state (stated_poller.h).
#include <atomic>
#include <chrono>
#include <filesystem>
#include <optional>
#include <string>
#include <thread>
#include <vector>

#include <fmt/format.h>
#include <CLI/CLI.hpp>

#include "metawall/auth/stream_key.h"
#include "metawall/core/host_port.h"
#include "metawall/core/log.h"
#include "metawall/daemon/command_line.h"
#include "metawall/daemon/daemon_shell.h"
#include "metawall/net/address.h"
#include "metawall/net/event_loop.h"
#include "metawall/net/metrics.h"
#include "metawall/state/packet_codec.h"
#include "metawall/wall/wall_file.h"
#include "metawall/web/pairing.h"
#include "web_counters.h"
#include "web_server.h"

namespace {

using metawall::core::Error;
namespace net = metawall::net;
namespace webd = metawall::webd;

constexpr const char* kProgram = "metawall-webd";

// The registry's counters follow the WebSocket thread's atomics (net/metrics.h: the registry is
// the loop thread's); synced on a loop timer, and once more before each render would need a hook
// the registry does not have, so /metrics lags by at most the timer's period.
class MetricsSync {
 public:
  MetricsSync(net::MetricsRegistry& r, webd::WebCounters& c) : c_(c) {
    r.gaugeFunction("metawall_webd_phones_connected", "paired phones with an open socket",
                    [this] { return static_cast<double>(c_.phones.load()); });
    r.gaugeFunction("metawall_webd_sockets_open", "WebSockets open, paired or not",
                    [this] { return static_cast<double>(c_.sockets.load()); });
    add(r.counter("metawall_webd_messages_accepted_total",
                  "page messages taken (hello, gaze, axes, zoom, ping)"),
        c.accepted);
    add(r.counter("metawall_webd_packets_sent_total", "HandheldPackets sent to metawall-stated"),
        c.packets_sent);
    add(r.counter("metawall_webd_send_errors_total",
                  "packets the kernel refused to send (dropped, not queued)"),
        c.send_errors);
    add(r.counter("metawall_webd_pairings_total", "hellos accepted (a phone paired)"), c.pairings);
    add(r.counter("metawall_webd_http_requests_total", "HTTP requests (the page and 404s)"),
        c.http_requests);
    add(r.counter("metawall_webd_state_pushes_total", "state messages sent to pages"),
        c.state_pushes);
    add(r.counter("metawall_webd_thumbnails_sent_total", "thumbnails sent to pages"),
        c.thumbnails_sent);
    add(r.counter("metawall_webd_query_failures_total",
                  "queries of stated's state that failed (no connection, no answer)"),
        c.query_failures);
    auto& dropped = r.counterFamily("metawall_webd_messages_dropped_total",
                                    "page messages dropped, by reason", "reason");
    for (size_t i = 0; i < webd::kDroppedNames.size(); ++i) {
      add(dropped.with(webd::kDroppedNames[i]), c.dropped[i]);
    }
    auto& refused =
        r.counterFamily("metawall_webd_pairings_refused_total",
                        "hellos refused (and messages before hello), by reason", "reason");
    for (size_t i = 0; i < webd::kRefusedNames.size(); ++i) {
      add(refused.with(webd::kRefusedNames[i]), c.refused[i]);
    }
    auto& closed = r.counterFamily("metawall_webd_sockets_closed_total",
                                   "WebSockets closed, by reason", "reason");
    for (size_t i = 0; i < webd::kClosedNames.size(); ++i) {
      add(closed.with(webd::kClosedNames[i]), c.closed[i]);
    }
  }
  void sync() {
    for (auto& [counter, source, seen] : links_) {
      const uint64_t now = source->load(std::memory_order_relaxed);
      counter->inc(now - seen);
      seen = now;
    }
  }

 private:
  struct Link {
    net::Counter* counter;
    const webd::WebCounters::Count* source;
    uint64_t seen;
  };
  void add(net::Counter& counter, const webd::WebCounters::Count& source) {
    links_.push_back({&counter, &source, 0});
  }
  webd::WebCounters& c_;
  std::vector<Link> links_;
};

}  // namespace

int main(int argc, char** argv) {
  metawall::core::initLogging(kProgram);
  CLI::App app{
      "metawall-webd: the web handheld. Serves one page and its WebSocket; each phone paired "
      "with a token (metawall-ctl pair) steers the wall as a device of its own."};
  app.set_version_flag("--version", std::string(kProgram) + " " + METAWALL_VERSION);
  std::string wall_path, udp, query, stream_key_path, listen, port_file, keys_path, thumbnail,
      metrics_address;
  std::optional<uint32_t> first_device, max_phones;
  double rate = metawall::web::kDefaultMessagesPerSecond;
  double burst = metawall::web::kDefaultMessageBurst;
  app.add_option("--wall", wall_path,
                 "wall file: stated's UDP and query addresses, the keys file, the web section "
                 "(listen, first_device, max_phones) and the tiles the page draws")
      ->check(CLI::ExistingFile);
  app.add_option("--udp", udp, "stated's UDP ingest, HOST:PORT (default: the wall's stated.udp)");
  app.add_option("--query", query,
                 "stated's query address, tcp:HOST:PORT, HOST:PORT or unix:PATH (default: the "
                 "wall's stated.query)");
  app.add_option("--stream-key", stream_key_path,
                 "the wall's stream key: checks the pairing tokens and proves webd to stated's "
                 "query endpoint (default: the systemd credential stream-key)")
      ->check(CLI::ExistingFile);
  app.add_option("--listen", listen,
                 "HOST:PORT for HTTP and the WebSocket; port 0 lets the kernel pick (default: "
                 "the wall's web.listen, else 0.0.0.0:8080)");
  app.add_option("--port-file", port_file, "write 'listen=HOST:PORT' (and 'metrics=') once bound");
  app.add_option("--keys", keys_path,
                 "keys file (lines 'DEVICE_ID HEXKEY'), one key per web device (default: the "
                 "wall's keys_file; none: packets go unsigned)")
      ->check(CLI::ExistingFile);
  app.add_option("--first-device", first_device,
                 "the first web handheld device id (default: the wall's web.first_device, 100)");
  app.add_option("--max-phones", max_phones,
                 "phones paired at most, devices first .. first + N - 1 (default: the wall's "
                 "web.max_phones, 8)")
      ->check(CLI::Range(1u, metawall::web::kMaxPhones));
  app.add_option("--thumbnail", thumbnail,
                 "a PNG file of the wall (rewritten atomically by a compositor) sent to the pages "
                 "whenever it changes, at most 5 times a second");
  app.add_option("--metrics", metrics_address,
                 "serve /metrics on HOST:PORT; port 0 lets the kernel pick (default: none)");
  app.add_option("--rate-limit", rate, "messages per second a page may send (token bucket)")
      ->capture_default_str()
      ->check(CLI::Range(1.0, 100000.0));
  app.add_option("--rate-burst", burst, "messages a quiet page may send at once")
      ->capture_default_str()
      ->check(CLI::Range(1.0, 100000.0));
  if (auto code = metawall::daemon::parseCommandLine(app, argc, argv)) return *code;
  const auto usage = [](const std::string& message) {
    return metawall::daemon::usageFailed(kProgram, message);
  };
  const auto setupError = [](const Error& error) {
    return metawall::daemon::setupFailed(kProgram, error);
  };

  std::optional<metawall::v1::WallFile> wall;
  webd::ServerOptions options;
  if (!wall_path.empty()) {
    auto loaded = metawall::wall::loadWallFile(wall_path);
    if (!loaded) return setupError(loaded.error());
    wall.emplace(std::move(*loaded));
    if (udp.empty()) udp = wall->stated().udp();
    if (query.empty()) query = wall->stated().query();
    if (listen.empty()) listen = wall->web().listen();
    if (!first_device && wall->has_web()) first_device = wall->web().first_device();
    if (!max_phones && wall->has_web()) max_phones = wall->web().max_phones();
    if (keys_path.empty() && !wall->keys_file().empty()) {
      // A relative keys_file is read beside the wall file, as stated reads it.
      std::filesystem::path file(wall->keys_file());
      if (file.is_relative()) file = std::filesystem::path(wall_path).parent_path() / file;
      keys_path = file.string();
    }
    options.wall = metawall::web::wallLayoutOf(*wall);
    options.roles = wall->roles();
  }
  if (udp.empty() || query.empty()) {
    return usage(
        "where is stated? Give --wall FILE (its stated.udp and stated.query) or --udp HOST:PORT "
        "and --query ADDRESS");
  }
  if (listen.empty()) listen = "0.0.0.0:8080";
  if (!first_device || *first_device == 0) first_device = metawall::wall::kDefaultWebFirstDevice;
  if (!max_phones || *max_phones == 0) max_phones = metawall::wall::kDefaultWebMaxPhones;
  if (uint64_t{*first_device} + *max_phones - 1 > UINT32_MAX) {
    return usage(fmt::format("--first-device {} + --max-phones {} runs past the last device id",
                             *first_device, *max_phones));
  }

  auto key = metawall::auth::loadRequiredStreamKey(stream_key_path, kProgram, "--stream-key FILE");
  if (!key) return setupError(key.error());
  auto stated_udp = net::resolveHostPort(udp);
  if (!stated_udp) return setupError(stated_udp.error().context(fmt::format("--udp '{}'", udp)));
  options.stated_udp = *stated_udp;
  options.stated_query = query;
  options.listen = listen;
  options.thumbnail = thumbnail;
  options.rate = {rate, burst, 1};
  options.pairing = {&*key, *first_device, *max_phones};
  if (wall) {
    options.query_auth = metawall::state::QueryAuth{
        &*key, {metawall::v1::Hello::TOOL, 0}, metawall::wall::wallFingerprint(*wall)};
  }
  if (!keys_path.empty()) {
    auto keys = metawall::state::loadKeysFile(keys_path);
    if (!keys) return setupError(keys.error());
    for (uint32_t d = *first_device; d - *first_device < *max_phones; ++d) {
      const auto it = keys->find(d);
      if (it == keys->end()) {
        return setupError(Error(
            fmt::format("{}: no key for device {}: every web handheld device ({}..{}) needs one",
                        keys_path, d, *first_device, *first_device + *max_phones - 1)));
      }
      options.device_keys.emplace(d, it->second);
    }
  }

  net::EventLoop loop;
  net::MetricsRegistry registry;
  metawall::daemon::registerBuildInfo(registry);
  webd::WebCounters counters;
  MetricsSync metrics(registry, counters);
  metawall::daemon::DaemonShell shell(loop);
  const bool signs = !options.device_keys.empty();
  auto server = webd::WebServer::create(std::move(options), counters);
  if (!server) return setupError(server.error());
  if (auto s = shell.serveMetrics(registry, metrics_address); !s) return setupError(s.error());
  net::Timer sync(loop, [&] { metrics.sync(); });
  sync.startPeriodic(std::chrono::milliseconds(50));

  metawall::daemon::PortFile ports;
  const auto listen_host = metawall::core::parseHostPort(listen);
  ports.add("listen", metawall::core::formatHostPort(
                          listen_host && !listen_host->host.empty() ? listen_host->host : "0.0.0.0",
                          (*server)->port()));
  if (!metrics_address.empty()) {
    const auto host = metawall::core::parseHostPort(metrics_address);
    ports.add("metrics",
              metawall::core::formatHostPort(host ? host->host : "127.0.0.1", shell.metricsPort()));
  }
  if (auto s = shell.writePortFile(port_file, ports); !s) return setupError(s.error());

  // Should lws's loop end by itself, the daemon ends with it.
  std::thread websocket([&] {
    (*server)->run();
    loop.stopFromAnyThread();
  });
  shell.stopOnSignals([&] { (*server)->stop(); });
  shell.startWatchdog([] { return true; });
  const std::string status = fmt::format(
      "page on {}, devices {}..{} -> stated {}, {}", *ports.get("listen"), *first_device,
      *first_device + *max_phones - 1, udp, signs ? "signed" : "unsigned");
  MW_INFO("{}", status);
  shell.ready(status);
  loop.run();
  (*server)->stop();
  websocket.join();
  server->reset();
  return 0;
}

// metawall-bridge: one process per tracker that turns the tracker's own protocol into numbered,
// signed HandheldPackets to metawall-stated over UDP, exactly as metawall-handheld sends its
// packets, so that stated stays small and every input passes the same checks.
//
//   metawall-bridge (--wall FILE | --udp HOST:PORT) --device ID [--keys FILE] [--metrics HOST:PORT]
//                   [--port-file FILE] SUBCOMMAND ...
//   metawall-bridge ... pupil --remote HOST:PORT --surface NAME [--min-confidence C] [--fixations]
//   metawall-bridge ... opentrack --listen HOST:PORT
//
// pupil: Pupil Labs Core's gaze on a surface (Pupil Remote and the IPC backbone, ZeroMQ +
// msgpack; pupil_source.h) as CARRIES_GAZE packets stamped with the sample's time on the Unix
// clock. opentrack: OpenTrack's "UDP over network" output as CARRIES_HEAD packets, mapped into the
// wall's frame by the wall file's head_frame and stamped with their arrival. A tracker that goes
// quiet makes the bridge quiet: stated marks the device stale; nothing old is sent again.
#include <array>
#include <cstdio>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include <fmt/format.h>
#include <CLI/CLI.hpp>

#include "bridge_sender.h"
#include "metawall/core/exit_codes.h"
#include "metawall/core/host_port.h"
#include "metawall/core/log.h"
#include "metawall/daemon/command_line.h"
#include "metawall/daemon/daemon_shell.h"
#include "metawall/net/event_loop.h"
#include "metawall/net/metrics.h"
#include "metawall/net/udp_socket.h"
#include "metawall/state/packet_codec.h"
#include "metawall/trackers/opentrack_decoder.h"
#include "metawall/trackers/pupil_decoder.h"
#include "metawall/wall/head_frame.h"
#include "metawall/wall/wall_file.h"
#include "pupil_source.h"

namespace {

using metawall::core::Error;
using metawall::core::Result;
namespace net = metawall::net;
namespace trackers = metawall::trackers;

constexpr const char* kProgram = "metawall-bridge";

Result<std::vector<uint8_t>> keyOf(const std::string& path, uint32_t device) {
  auto keys = metawall::state::loadKeysFile(path);
  if (!keys) return keys.error();
  const auto it = keys->find(device);
  if (it == keys->end()) return Error(fmt::format("{}: no key for device {}", path, device));
  return it->second;
}

// The counters every tracker shares.
struct BridgeMetrics {
  explicit BridgeMetrics(net::MetricsRegistry& r)
      : messages(r.counter("metawall_bridge_messages_total",
                           "messages received from the tracker (Pupil messages, OpenTrack "
                           "datagrams), good or not")),
        accepted(r.counter("metawall_bridge_samples_accepted_total",
                           "tracker samples accepted, each sent as one packet")),
        dropped(r.counterFamily("metawall_bridge_samples_dropped_total",
                                "tracker messages and samples dropped, by reason", "reason")) {}
  net::Counter& messages;
  net::Counter& accepted;
  net::CounterFamily& dropped;
};

}  // namespace

int main(int argc, char** argv) {
  metawall::core::initLogging(kProgram);
  CLI::App app{
      "metawall-bridge: turn one tracker's own protocol into numbered, signed packets to\n"
      "metawall-stated over UDP: Pupil Labs Core's gaze on a surface (pupil), OpenTrack's head\n"
      "pose (opentrack)."};
  app.set_version_flag("--version", std::string(kProgram) + " " + METAWALL_VERSION);

  std::string wall_path, udp, key_path, metrics_address, port_file;
  uint32_t device_id = 0;
  app.add_option("--wall", wall_path,
                 "wall file: stated's UDP address (stated.udp) and the head tracker's frame "
                 "(head_frame)")
      ->check(CLI::ExistingFile);
  app.add_option("--udp,--server", udp,
                 "stated's UDP ingest, HOST:PORT (default: the wall file's stated.udp)");
  app.add_option("--device", device_id, "this tracker's device id")->required();
  app.add_option("--keys,--key", key_path,
                 "keys file (lines 'DEVICE_ID HEXKEY'); the line of --device signs the packets "
                 "(without it they go unsigned)")
      ->check(CLI::ExistingFile);
  app.add_option("--metrics", metrics_address,
                 "serve /metrics on HOST:PORT; port 0 lets the kernel pick (default: none)");
  app.add_option("--port-file", port_file,
                 "write 'metrics=HOST:PORT' (and opentrack's 'listen=HOST:PORT') here once bound");
  app.fallthrough();
  app.require_subcommand(1);

  auto* pupil = app.add_subcommand(
      "pupil", "Pupil Labs Core (Pupil Capture's network API): the gaze on a surface");
  std::string remote;
  trackers::PupilOptions pupil_options;
  std::string surface;
  uint32_t silence_ms = 2000;
  pupil->add_option("--remote", remote, "Pupil Remote, HOST:PORT (Capture's default port: 50020)")
      ->required();
  pupil->add_option("--surface", surface, "the surface (Surface Tracker) that is the wall")
      ->required();
  pupil
      ->add_option("--min-confidence", pupil_options.min_confidence,
                   "samples of a lower confidence are dropped")
      ->capture_default_str()
      ->check(CLI::Range(0.0, 1.0));
  pupil->add_flag("--fixations", pupil_options.fixations,
                  "send the fixations on the surface instead of every gaze sample");
  pupil
      ->add_option("--silence-ms", silence_ms,
                   "ask Pupil Remote for the backbone's port again after this long without a "
                   "message (Capture restarted)")
      ->capture_default_str()
      ->check(CLI::Range(100u, 600000u));

  auto* opentrack = app.add_subcommand(
      "opentrack", "OpenTrack's \"UDP over network\" output: the viewer's head pose");
  std::string listen;
  opentrack->add_option("--listen", listen, "HOST:PORT to receive OpenTrack's datagrams on")
      ->required();

  if (auto code = metawall::daemon::parseCommandLine(app, argc, argv)) return *code;
  const std::string command =
      fmt::format("{} {}", kProgram, pupil->parsed() ? "pupil" : "opentrack");
  const auto usage = [&](const std::string& message) {
    return metawall::daemon::usageFailed(command, message);
  };
  const auto setupError = [](const Error& error) {
    return metawall::daemon::setupFailed(kProgram, error);
  };

  std::optional<metawall::v1::WallFile> wall;
  if (!wall_path.empty()) {
    auto loaded = metawall::wall::loadWallFile(wall_path);
    if (!loaded) return setupError(loaded.error());
    wall.emplace(std::move(*loaded));
    if (udp.empty()) udp = wall->stated().udp();
  }
  if (udp.empty()) {
    return usage("where is stated? Give --wall FILE (its stated.udp) or --udp HOST:PORT");
  }
  std::optional<metawall::core::HostPort> remote_at;
  if (pupil->parsed()) {
    auto parsed = metawall::core::parseHostPort(remote);
    if (!parsed || parsed->port == 0) {
      return usage(fmt::format("--remote '{}': expected HOST:PORT, the port 1..65535", remote));
    }
    if (surface.empty()) return usage("--surface: the surface's name is empty");
    remote_at = *parsed;
  }
  metawall::wall::HeadTransform head_transform;
  if (opentrack->parsed() && wall && wall->has_head_frame()) {
    auto t = metawall::wall::headTransformOf(wall->head_frame());
    if (!t) return setupError(t.error().context(wall_path));
    head_transform = *t;
  }

  metawall::bridge::SenderOptions sender_options;
  sender_options.stated_udp = udp;
  sender_options.device_id = device_id;
  if (!key_path.empty()) {
    auto key = keyOf(key_path, device_id);
    if (!key) return setupError(key.error());
    sender_options.key = std::move(*key);
  }

  net::EventLoop loop;
  net::MetricsRegistry registry;
  metawall::daemon::registerBuildInfo(registry);
  BridgeMetrics metrics(registry);
  metawall::daemon::DaemonShell shell(loop);
  auto sender = metawall::bridge::BridgeSender::create(loop, sender_options, registry);
  if (!sender) return setupError(sender.error());
  if (auto s = shell.serveMetrics(registry, metrics_address); !s) return setupError(s.error());
  metawall::daemon::PortFile ports;
  if (!metrics_address.empty()) {
    const auto host = metawall::core::parseHostPort(metrics_address);
    ports.add("metrics",
              metawall::core::formatHostPort(host ? host->host : "127.0.0.1", shell.metricsPort()));
  }

  std::unique_ptr<metawall::bridge::PupilSource> pupil_source;
  std::unique_ptr<net::UdpSocket> opentrack_socket;
  std::string status;
  if (pupil->parsed()) {
    // Every reason, at 0 from the start, so that a dashboard sees each before it happens.
    std::array<net::Counter*, trackers::kPupilDropCount> drops{};
    for (size_t i = 0; i < drops.size(); ++i) {
      drops[i] =
          &metrics.dropped.with(trackers::pupilDropName(static_cast<trackers::PupilDrop>(i)));
    }
    auto& subscriptions = registry.counter(
        "metawall_bridge_pupil_subscriptions_total",
        "subscriptions to Pupil Capture's backbone (the first, and one after each restart)");
    auto& remote_failures = registry.counter(
        "metawall_bridge_pupil_remote_failures_total",
        "requests to Pupil Remote that failed (no answer in time, a bad answer, no connection)");
    auto& silences = registry.counter(
        "metawall_bridge_pupil_silences_total",
        "times nothing came for --silence-ms and the bridge asked Pupil Remote again");
    auto& offset = registry.gauge("metawall_bridge_pupil_clock_offset_seconds",
                                  "Unix time minus Pupil time, as last measured");
    metawall::bridge::PupilSourceOptions o;
    o.remote_host = remote_at->host;
    o.remote_port = remote_at->port;
    o.surface = surface;
    o.decode = pupil_options;
    o.silence = std::chrono::milliseconds(silence_ms);
    // Logs say what changed, not every retry: a Capture that is down, or up without the surface
    // in view, would otherwise log every few seconds.
    struct LogState {
      bool subscribed_once = false;
      bool receiving = false;       // messages came since the last subscription
      bool trouble_logged = false;  // a failure or silence was logged, its recovery not yet
    };
    auto log_state = std::make_shared<LogState>();
    pupil_source = std::make_unique<metawall::bridge::PupilSource>(
        loop, o,
        [&, drops, log_state](metawall::bridge::PupilBatch batch) {
          log_state->receiving = log_state->receiving || batch.messages > 0;
          metrics.messages.inc(batch.messages);
          for (size_t i = 0; i < drops.size(); ++i) drops[i]->inc(batch.dropped[i]);
          for (const auto& s : batch.samples) {
            metrics.accepted.inc();
            (*sender)->sendGaze(s.x, s.y, s.time_us);
          }
        },
        [&, log_state](metawall::bridge::PupilEvent e) {
          LogState& l = *log_state;
          switch (e.kind) {
            case metawall::bridge::PupilEvent::kSubscribed:
              subscriptions.inc();
              offset.set(e.clock_offset_s);
              if (!l.subscribed_once || l.trouble_logged) {
                MW_INFO("subscribed to {} (Unix - Pupil time: {:.6f} s)", e.detail,
                        e.clock_offset_s);
              }
              l.subscribed_once = true;
              l.trouble_logged = false;
              l.receiving = false;
              break;
            case metawall::bridge::PupilEvent::kRemoteFailed:
              remote_failures.inc();
              if (!l.trouble_logged) MW_WARN("Pupil Remote: {} (retrying)", e.detail);
              l.trouble_logged = true;
              break;
            case metawall::bridge::PupilEvent::kSilent:
              silences.inc();
              if (l.receiving && !l.trouble_logged) {
                MW_WARN("{}", e.detail);
                l.trouble_logged = true;
              }
              l.receiving = false;
              break;
          }
        });
    status = fmt::format("pupil {} surface '{}'", remote, surface);
  } else {
    std::array<net::Counter*, trackers::kOpenTrackDropCount> drops{};
    for (size_t i = 0; i < drops.size(); ++i) {
      drops[i] = &metrics.dropped.with(
          trackers::openTrackDropName(static_cast<trackers::OpenTrackDrop>(i)));
    }
    net::UdpOptions udp_options;
    udp_options.batch_size = 16;
    udp_options.max_datagram_bytes = 256;  // longer ones arrive flagged truncated: oversized
    udp_options.receive_buffer_bytes = 256 << 10;
    auto socket = net::UdpSocket::bind(
        loop, listen,
        [&, drops, head_transform](const net::Datagram& d) {
          metrics.messages.inc();
          trackers::OpenTrackDrop why{};
          const auto pose = trackers::decodeOpenTrack(d.data, d.original_size, why);
          if (!pose) {
            drops[static_cast<size_t>(why)]->inc();
            return;
          }
          metrics.accepted.inc();
          (*sender)->sendHead(trackers::toWallFrame(head_transform, *pose), net::wallClockUs());
        },
        udp_options);
    if (!socket) return setupError(socket.error().context("--listen"));
    opentrack_socket = std::move(*socket);
    const auto host = metawall::core::parseHostPort(listen);
    ports.add("listen", metawall::core::formatHostPort(host ? host->host : "0.0.0.0",
                                                       opentrack_socket->localPort()));
    status = fmt::format("opentrack on {}", ports.get("listen").value_or(listen));
  }
  if (auto s = shell.writePortFile(port_file, ports); !s) return setupError(s.error());
  shell.stopOnSignals([&] {
    if (pupil_source) pupil_source->stop();
  });
  shell.startWatchdog([] { return true; });  // the loop runs: the bridge is alive
  MW_INFO("device {} boot {:016x}: {} -> stated {}, {}", device_id, (*sender)->sequencer().bootId(),
          status, (*sender)->statedAddress().toString(),
          (*sender)->signs() ? "signed" : "unsigned");
  shell.ready(status);
  loop.run();
  pupil_source.reset();
  return 0;
}

// metawall-bridge pupil: Pupil Capture's network API on a thread of its own (libzmq's C API),
// which hands what it decoded to the loop (EventLoop::post).
//
// Pupil Remote (REQ/REP, --remote): "SUB_PORT" answers the port of the IPC backbone's PUB socket,
// "t" the current Pupil time (seconds). The thread asks both, maps Pupil time to the Unix clock
// (offset = the local wall clock halfway between request and reply - t; asked again every
// time_refresh), SUB-connects to tcp://HOST:SUB_PORT and subscribes to "surfaces.NAME". When no
// message came for `silence` (Capture restarted, perhaps with another port) it asks Remote again
// and subscribes anew. A Remote request that times out closes its REQ socket (a REQ socket
// whose request got no reply can send nothing more) and makes a new one.
#pragma once

#include <array>
#include <atomic>
#include <chrono>
#include <cstdint>
#include <functional>
#include <string>
#include <thread>
#include <vector>

#include "metawall/net/event_loop.h"
#include "metawall/trackers/pupil_decoder.h"

namespace metawall::bridge {

struct PupilSourceOptions {
  std::string remote_host;
  uint16_t remote_port = 50020;
  std::string surface;
  trackers::PupilOptions decode;
  std::chrono::milliseconds silence{2000};
  std::chrono::milliseconds request_timeout{1000};
  std::chrono::milliseconds time_refresh{10000};
  // Pause between failed attempts to reach Remote.
  std::chrono::milliseconds retry{500};
};

// What the thread hands the loop: per message, the accepted samples stamped on the Unix clock
// and the drops; and events of the connection to Capture.
struct PupilBatch {
  struct Sample {
    double x, y;
    uint64_t time_us;  // Unix clock, microseconds
  };
  std::vector<Sample> samples;
  std::array<uint64_t, trackers::kPupilDropCount> dropped{};
  uint64_t messages = 0;
};

struct PupilEvent {
  enum Kind { kSubscribed, kRemoteFailed, kSilent } kind;
  std::string detail;
  double clock_offset_s = 0;  // kSubscribed: Unix time - Pupil time
};

class PupilSource {
 public:
  using BatchCallback = std::function<void(PupilBatch)>;
  using EventCallback = std::function<void(PupilEvent)>;

  // Starts the thread. The callbacks run on the loop thread.
  PupilSource(net::EventLoop& loop, PupilSourceOptions options, BatchCallback on_batch,
              EventCallback on_event);
  // Stops and joins the thread (within a request's time at most).
  ~PupilSource();
  PupilSource(const PupilSource&) = delete;
  PupilSource& operator=(const PupilSource&) = delete;

  // Makes the thread end: its blocking calls return at once (zmq_ctx_shutdown).
  void stop();

 private:
  void run();

  net::EventLoop& loop_;
  PupilSourceOptions options_;
  BatchCallback on_batch_;
  EventCallback on_event_;
  void* context_ = nullptr;
  std::atomic<bool> stopping_{false};
  std::thread thread_;
};

}  // namespace metawall::bridge

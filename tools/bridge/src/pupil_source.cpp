#include "pupil_source.h"

#include <zmq.h>

#include <cerrno>
#include <charconv>
#include <cmath>
#include <optional>
#include <span>

#include <fmt/format.h>

#include "metawall/core/host_port.h"
#include "metawall/core/log.h"

namespace metawall::bridge {

namespace {

using Clock = std::chrono::steady_clock;

std::string zmqError() {
  return zmq_strerror(zmq_errno());
}

// One ZeroMQ socket, closed on destruction.
class Socket {
 public:
  Socket() = default;
  Socket(void* context, int type) : s_(zmq_socket(context, type)) {}
  ~Socket() { reset(); }
  Socket(const Socket&) = delete;
  Socket& operator=(const Socket&) = delete;
  Socket& operator=(Socket&& o) noexcept {
    reset();
    s_ = o.s_;
    o.s_ = nullptr;
    return *this;
  }
  void reset() {
    if (s_ != nullptr) zmq_close(s_);
    s_ = nullptr;
  }
  void* get() const { return s_; }
  explicit operator bool() const { return s_ != nullptr; }

 private:
  void* s_ = nullptr;
};

void setInt(void* socket, int option, int value) {
  (void)zmq_setsockopt(socket, option, &value, sizeof(value));
}

// A larger message from a peer makes ZeroMQ drop that connection (the silence check then
// reconnects): the surface messages are a few kB, Remote's answers a few bytes.
void setMaxMessage(void* socket, int64_t bytes) {
  (void)zmq_setsockopt(socket, ZMQ_MAXMSGSIZE, &bytes, sizeof(bytes));
}

// One whole message of `socket` (every frame), without blocking; nullopt when none is queued.
std::optional<std::vector<std::string>> receiveMessage(void* socket, int flags) {
  std::vector<std::string> frames;
  while (true) {
    zmq_msg_t msg;
    zmq_msg_init(&msg);
    if (zmq_msg_recv(&msg, socket, flags) < 0) {
      zmq_msg_close(&msg);
      if (frames.empty()) return std::nullopt;
      return frames;  // cannot happen: ZeroMQ delivers a message's frames together
    }
    frames.emplace_back(static_cast<const char*>(zmq_msg_data(&msg)), zmq_msg_size(&msg));
    const bool more = zmq_msg_more(&msg) != 0;
    zmq_msg_close(&msg);
    if (!more) return frames;
    flags = 0;  // the rest of a message is there at once
  }
}

}  // namespace

PupilSource::PupilSource(net::EventLoop& loop, PupilSourceOptions options, BatchCallback on_batch,
                         EventCallback on_event)
    : loop_(loop),
      options_(std::move(options)),
      on_batch_(std::move(on_batch)),
      on_event_(std::move(on_event)),
      context_(zmq_ctx_new()) {
  thread_ = std::thread([this] { run(); });
}

PupilSource::~PupilSource() {
  stop();
  if (thread_.joinable()) thread_.join();
  zmq_ctx_term(context_);
}

void PupilSource::stop() {
  if (!stopping_.exchange(true)) zmq_ctx_shutdown(context_);
}

void PupilSource::run() {
  const std::string remote =
      "tcp://" + core::formatHostPort(options_.remote_host, options_.remote_port);
  const std::string topic = "surfaces." + options_.surface;
  const auto post_event = [&](PupilEvent e) {
    loop_.post([cb = on_event_, e = std::move(e)]() mutable { cb(std::move(e)); });
  };

  Socket req, sub;
  double offset_s = 0;  // Unix time - Pupil time
  Clock::time_point last_message{}, last_time_sync{};

  // One request to Remote: the reply, or nullopt (and a fresh REQ socket next time).
  const auto ask = [&](const char* request) -> std::optional<std::string> {
    if (!req) {
      req = Socket(context_, ZMQ_REQ);
      if (!req) return std::nullopt;
      setInt(req.get(), ZMQ_LINGER, 0);
      setInt(req.get(), ZMQ_IPV6, 1);  // an IPv6 address or name may be given
      setMaxMessage(req.get(), 64 << 10);
      setInt(req.get(), ZMQ_SNDTIMEO, static_cast<int>(options_.request_timeout.count()));
      setInt(req.get(), ZMQ_RCVTIMEO, static_cast<int>(options_.request_timeout.count()));
      if (zmq_connect(req.get(), remote.c_str()) != 0) {
        post_event({PupilEvent::kRemoteFailed, fmt::format("connect {}: {}", remote, zmqError())});
        req.reset();
        return std::nullopt;
      }
    }
    if (zmq_send(req.get(), request, std::char_traits<char>::length(request), 0) < 0) {
      if (!stopping_) {
        post_event(
            {PupilEvent::kRemoteFailed, fmt::format("{} '{}': {}", remote, request, zmqError())});
      }
      req.reset();
      return std::nullopt;
    }
    auto reply = receiveMessage(req.get(), 0);
    if (!reply) {
      if (!stopping_) {
        post_event({PupilEvent::kRemoteFailed,
                    fmt::format("{} '{}': no reply ({})", remote, request, zmqError())});
      }
      req.reset();
      return std::nullopt;
    }
    return reply->front();
  };
  // Pupil time now, and the offset to the Unix clock.
  const auto sync_time = [&]() -> bool {
    const uint64_t before = net::wallClockUs();
    auto reply = ask("t");
    const uint64_t after = net::wallClockUs();
    if (!reply) return false;
    double t = 0;
    const auto [end, ec] = std::from_chars(reply->data(), reply->data() + reply->size(), t);
    if (ec != std::errc() || end != reply->data() + reply->size() || !std::isfinite(t)) {
      post_event({PupilEvent::kRemoteFailed,
                  fmt::format("{} 't': '{}' is not a time", remote, reply->substr(0, 40))});
      return false;
    }
    offset_s = (static_cast<double>(before) + static_cast<double>(after)) / 2e6 - t;
    last_time_sync = Clock::now();
    return true;
  };
  const auto subscribe = [&]() -> bool {
    auto reply = ask("SUB_PORT");
    if (!reply) return false;
    int port = 0;
    const auto [end, ec] = std::from_chars(reply->data(), reply->data() + reply->size(), port);
    if (ec != std::errc() || end != reply->data() + reply->size() || port <= 0 || port > 65535) {
      post_event({PupilEvent::kRemoteFailed,
                  fmt::format("{} 'SUB_PORT': '{}' is not a port", remote, reply->substr(0, 40))});
      return false;
    }
    if (!sync_time()) return false;
    sub = Socket(context_, ZMQ_SUB);
    if (!sub) return false;
    setInt(sub.get(), ZMQ_LINGER, 0);
    setInt(sub.get(), ZMQ_IPV6, 1);
    setMaxMessage(sub.get(), 4 * static_cast<int64_t>(trackers::kMaxPupilPayloadBytes));
    // Messages beyond this wait are old gaze: drop them at the socket, not after.
    setInt(sub.get(), ZMQ_RCVHWM, 1000);
    const std::string endpoint =
        "tcp://" + core::formatHostPort(options_.remote_host, static_cast<uint16_t>(port));
    if (zmq_connect(sub.get(), endpoint.c_str()) != 0 ||
        zmq_setsockopt(sub.get(), ZMQ_SUBSCRIBE, topic.data(), topic.size()) != 0) {
      post_event(
          {PupilEvent::kRemoteFailed, fmt::format("subscribe {}: {}", endpoint, zmqError())});
      sub.reset();
      return false;
    }
    last_message = Clock::now();
    post_event({PupilEvent::kSubscribed, fmt::format("{} topic '{}'", endpoint, topic), offset_s});
    return true;
  };
  const auto pause = [&](std::chrono::milliseconds d) {
    const auto end = Clock::now() + d;
    while (!stopping_ && Clock::now() < end)
      std::this_thread::sleep_for(std::chrono::milliseconds(20));
  };

  while (!stopping_) {
    if (!sub) {
      if (!subscribe()) pause(options_.retry);
      continue;
    }
    zmq_pollitem_t item{sub.get(), 0, ZMQ_POLLIN, 0};
    const int n = zmq_poll(&item, 1, 100);
    if (n < 0) {
      if (zmq_errno() == ETERM) break;
      continue;
    }
    PupilBatch batch;
    // Drain what is queued; hand it over in one batch (bounded, so the loop hears of it soon).
    while (batch.messages < 256) {
      auto frames = receiveMessage(sub.get(), ZMQ_DONTWAIT);
      if (!frames) break;
      ++batch.messages;
      // Frame 1 the topic, frame 2 the msgpack payload; later frames (images) are not ours.
      const std::string_view payload = frames->size() >= 2 ? std::string_view((*frames)[1]) : "";
      trackers::PupilDecoded decoded = trackers::decodePupilSurface(
          frames->front(), std::as_bytes(std::span(payload.data(), payload.size())), topic,
          options_.decode);
      for (size_t i = 0; i < trackers::kPupilDropCount; ++i) batch.dropped[i] += decoded.dropped[i];
      for (const auto& s : decoded.samples) {
        const double unix_s = s.timestamp_s + offset_s;
        const uint64_t us = unix_s > 0 ? static_cast<uint64_t>(std::llround(unix_s * 1e6)) : 0;
        batch.samples.push_back({s.x, s.y, us});
      }
    }
    const auto now = Clock::now();
    if (batch.messages > 0) {
      last_message = now;
      loop_.post([cb = on_batch_, b = std::move(batch)]() mutable { cb(std::move(b)); });
    }
    if (now - last_message > options_.silence) {
      post_event({PupilEvent::kSilent, fmt::format("nothing on '{}' for {} ms: asking {} again",
                                                   topic, options_.silence.count(), remote)});
      sub.reset();
      req.reset();  // Capture may have restarted: a fresh connection to Remote too
      continue;
    }
    if (now - last_time_sync > options_.time_refresh && !sync_time()) {
      // Remote is gone; the subscription may still deliver, and the silence check reconnects.
      last_time_sync = now;
    }
  }
  sub.reset();
  req.reset();
}

}  // namespace metawall::bridge

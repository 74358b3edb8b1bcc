#include "metawall/handheld/handheld_client.h"

#include <cmath>

#include <fmt/format.h>

#include "metawall/core/log.h"
#include "metawall/state/packet_codec.h"

namespace metawall::handheld {

namespace {

constexpr double kMaxRateHz = 10000.0;

}  // namespace

core::Result<std::unique_ptr<HandheldClient>> HandheldClient::create(
    net::EventLoop& loop, HandheldClientOptions options) {
  if (!(options.rate_hz > 0 && options.rate_hz <= kMaxRateHz)) {
    return core::Error(fmt::format("rate {} Hz: must be in (0, {}]", options.rate_hz, kMaxRateHz));
  }
  auto server = net::resolveHostPort(options.server);
  if (!server) return server.error().context(fmt::format("server '{}'", options.server));
  const char* any = server->family() == AF_INET6 ? "[::]:0" : "0.0.0.0:0";
  // Nothing is expected back; a datagram that arrives anyway is ignored.
  auto socket = net::UdpSocket::bind(loop, any, [](const net::Datagram&) {});
  if (!socket) return socket.error().context("handheld socket");
  if (options.boot_id == 0) options.boot_id = randomBootId();
  return std::unique_ptr<HandheldClient>(
      new HandheldClient(loop, std::move(options), *server, std::move(*socket)));
}

HandheldClient::HandheldClient(net::EventLoop& loop, HandheldClientOptions options,
                               net::SocketAddress server, std::unique_ptr<net::UdpSocket> socket)
    : options_(std::move(options)),
      server_(server),
      socket_(std::move(socket)),
      hmac_(options_.key.empty() ? nullptr : std::make_unique<auth::HmacSha256>(options_.key)),
      sequencer_(options_.device_id, options_.boot_id),
      timer_(loop, [this] { onTick(); }) {}

HandheldClient::~HandheldClient() = default;

void HandheldClient::start(Source source, SentCallback on_sent) {
  source_ = std::move(source);
  batch_source_ = nullptr;
  schedule_ = nullptr;
  on_sent_ = std::move(on_sent);
  tick_ = 0;
  first_tick_us_ = 0;
  // The first packet goes out on the next pass; the periodic schedule takes over after it.
  timer_.start(std::chrono::microseconds(0));
}

void HandheldClient::startBatch(BatchSource source, SentCallback on_sent) {
  start(nullptr, std::move(on_sent));
  batch_source_ = std::move(source);
}

void HandheldClient::startScheduled(Schedule schedule, Source source, SentCallback on_sent,
                                    uint64_t start_wall_us) {
  start(std::move(source), std::move(on_sent));
  schedule_ = std::move(schedule);
  first_tick_us_ = net::nowUs();
  // The same instant on the monotonic clock the timer runs on.
  if (start_wall_us != 0) {
    first_tick_us_ +=
        static_cast<int64_t>(start_wall_us) - static_cast<int64_t>(net::wallClockUs());
  }
  scheduleNext();
}

std::chrono::microseconds HandheldClient::period() const {
  return std::chrono::microseconds(std::max<int64_t>(1, std::llround(1e6 / options_.rate_hz)));
}

void HandheldClient::scheduleNext() {
  if (const auto due = schedule_(tick_)) {
    const int64_t at = first_tick_us_ + std::llround(*due * 1e6);
    timer_.start(std::chrono::microseconds(std::max<int64_t>(0, at - net::nowUs())));
  } else {
    schedule_ = nullptr;
    timer_.startPeriodic(period());
  }
}

void HandheldClient::stop() {
  timer_.stop();
}

void HandheldClient::onTick() {
  const int64_t now = net::nowUs();
  if (tick_ == 0 && !schedule_) {
    first_tick_us_ = now;
    timer_.startPeriodic(period());
  }
  const double elapsed_s = static_cast<double>(now - first_tick_us_) * 1e-6;
  batch_.clear();
  if (batch_source_) {
    batch_source_(tick_, elapsed_s, batch_);
  } else {
    batch_.push_back(source_(tick_, elapsed_s));
  }
  ++tick_;
  for (const PathStep& step : batch_) {
    send(step.state, step.frame);
    // The callback may stop the loop, or this client's timer; the tick's packets all go out.
    if (on_sent_) on_sent_(step, sequencer_.nextSequence() - 1);
  }
  if (schedule_) scheduleNext();
}

void HandheldClient::sendNow(const HandheldState& state, uint64_t frame) {
  send(state, frame);
}

void HandheldClient::send(const HandheldState& state, uint64_t frame) {
  sequencer_.next(state, frame, net::wallClockUs(), packet_);
  state::sealPacket(packet_, hmac_.get(), datagram_);
  const auto bytes = std::as_bytes(std::span(datagram_.data(), datagram_.size()));
  if (auto s = socket_->sendTo(bytes, server_); !s) {
    ++counters_.send_errors;
    send_log_.log(core::LogLevel::kWarn,
                  fmt::format("send to {}: {}", server_.toString(), s.error().message()));
    return;
  }
  ++counters_.sent;
}

}  // namespace metawall::handheld

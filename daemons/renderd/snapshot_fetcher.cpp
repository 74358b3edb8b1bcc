#include "snapshot_fetcher.h"

#include <chrono>
#include <utility>

#include <fmt/format.h>

namespace metawall::renderd {

namespace {

// Every frame drawn while stated is away shows the last known state, not its own: the stream is
// dialled again sooner than a compositor's (one small stream per renderer, a few connection
// attempts a second at most while stated is down).
constexpr std::chrono::milliseconds kRetryFirst{20}, kRetryMax{250};

}  // namespace

SnapshotFetcher::SnapshotFetcher(Identity identity, Counters counters,
                                 core::RateLimitedLog& problem_log, OnAnswer on_answer)
    : handshake_(*identity.key, auth::Party{v1::Hello::RENDERER, identity.renderer_id},
                 identity.wall_fingerprint, auth::Party{v1::Hello::STATED, 0}),
      input_dropped_(counters.input_dropped),
      auth_failures_(counters.auth_failures),
      streams_closed_(counters.streams_closed),
      problem_log_(problem_log),
      on_answer_(std::move(on_answer)) {}

core::Result<std::unique_ptr<SnapshotFetcher>> SnapshotFetcher::create(
    net::EventLoop& loop, const std::string& address, Identity identity, Counters counters,
    core::RateLimitedLog& problem_log, OnAnswer on_answer) {
  auto f = std::unique_ptr<SnapshotFetcher>(
      new SnapshotFetcher(identity, counters, problem_log, std::move(on_answer)));
  f->address_ = address;
  net::FramedCallbacks cb;
  SnapshotFetcher* self = f.get();
  cb.on_connected = [self] { self->onConnected(); };
  cb.on_message = [self](std::span<const std::byte> d) { self->onMessage(d); };
  cb.on_closed = [self](const net::StreamClosed& closed) { self->onClosed(closed); };
  net::ReconnectOptions reconnect;
  reconnect.initial_delay = kRetryFirst;
  reconnect.max_delay = kRetryMax;
  auto r = net::Reconnector::create(loop, address, std::move(cb), reconnect);
  if (!r) return r.error();
  f->stream_ = std::move(*r);
  return f;
}

void SnapshotFetcher::onConnected() {
  v1::QueryRequest request;
  // A renderer asking stated names no frame of its own (the transcript binds whatever it says).
  *request.mutable_hello() = std::move(*handshake_.hello(0).mutable_hello());
  stage_ = stream_->send(request) ? Stage::kHelloSent : Stage::kDown;
}

void SnapshotFetcher::failHandshake(std::string_view label, const std::string& why) {
  auth_failures_.with(label).inc();
  problem_log_.log(core::LogLevel::kWarn, why + "; reconnecting");
  stage_ = Stage::kDown;
  stream_->reconnect(label);
}

// One response during the handshake (response_ holds it, parsed).
void SnapshotFetcher::onHandshakeMessage() {
  if (response_.has_error()) {
    // stated closes the stream after it; so do we, and dial again after the backoff.
    failHandshake("refused", fmt::format("stated refused us: {}", response_.error()));
    return;
  }
  if (stage_ == Stage::kHelloSent && response_.has_challenge()) {
    v1::QueryRequest request;
    if (auto refusal = handshake_.onChallenge(response_.challenge(), *request.mutable_proof())) {
      failHandshake(refusal->label, fmt::format("stated at {}: {}", address_, refusal->message));
      return;
    }
    stage_ = stream_->send(request) ? Stage::kProofSent : Stage::kDown;
    return;
  }
  if (stage_ == Stage::kProofSent && response_.has_authenticated() && response_.authenticated()) {
    stage_ = Stage::kUp;
    MW_INFO("stated at {} proved itself: querying snapshots", address_);
    if (on_up_) on_up_();
    return;
  }
  input_dropped_.with("stated_protocol").inc();
  problem_log_.log(core::LogLevel::kWarn,
                   fmt::format("stated at {}: a response out of turn in the handshake; closing "
                               "the stream",
                               address_));
  stage_ = Stage::kDown;
  stream_->reconnect("protocol");
}

bool SnapshotFetcher::request(uint64_t frame) {
  if (!isConnected()) return false;
  v1::QueryRequest request;
  request.set_snapshot_frame(frame);
  if (!stream_->send(request)) return false;
  inflight_.push_back(frame);
  return true;
}

void SnapshotFetcher::onMessage(std::span<const std::byte> data) {
  if (stage_ != Stage::kUp) {
    if (!response_.ParseFromArray(data.data(), static_cast<int>(data.size()))) {
      input_dropped_.with("stated_unparseable").inc();
      problem_log_.log(core::LogLevel::kWarn,
                       fmt::format("stated at {}: unparseable response in the handshake; closing "
                                   "the stream",
                                   address_));
      stage_ = Stage::kDown;
      stream_->reconnect("unparseable");
      return;
    }
    onHandshakeMessage();
    return;
  }
  if (inflight_.empty()) {
    input_dropped_.with("stated_unexpected").inc();
    problem_log_.log(core::LogLevel::kWarn, "stated: a response nobody asked for, dropped");
    return;
  }
  // stated answers in request order: the response is for the oldest frame asked.
  Answer answer;
  answer.frame = inflight_.front();
  inflight_.pop_front();
  if (!response_.ParseFromArray(data.data(), static_cast<int>(data.size()))) {
    input_dropped_.with("stated_unparseable").inc();
    answer.problem = "stated_unparseable";
  } else if (response_.has_snapshot()) {
    // A late answer (its frame was drawn or skipped already) still updates the last known state.
    if (response_.snapshot().frame() >= last_snapshot_.frame()) {
      last_snapshot_ = response_.snapshot();
    }
    answer.snapshot = &response_.snapshot();
  } else {
    answer.problem = "stated_refused";
    answer.detail = response_.has_error() ? response_.error() : "no snapshot";
  }
  on_answer_(answer);
}

void SnapshotFetcher::onClosed(const net::StreamClosed& closed) {
  streams_closed_.with(fmt::format("stated_{}", net::closeReasonName(closed.reason))).inc();
  // The Reconnector logs the loss; the frames asked of this stream will get no answer.
  MW_DEBUG("stated stream closed ({}): {} request(s) unanswered", closed.detail, inflight_.size());
  stage_ = Stage::kDown;
  // Taken out first, so that the callback may ask again without disturbing the iteration.
  std::deque<uint64_t> unanswered;
  unanswered.swap(inflight_);
  for (uint64_t frame : unanswered) {
    Answer answer;
    answer.frame = frame;
    answer.problem = "stated_unreachable";
    on_answer_(answer);
  }
}

}  // namespace metawall::renderd

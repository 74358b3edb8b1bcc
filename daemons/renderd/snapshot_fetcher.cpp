#include "snapshot_fetcher.h"

#include <utility>

#include <fmt/format.h>

namespace metawall::renderd {

SnapshotFetcher::SnapshotFetcher(net::CounterFamily& input_dropped,
                                 core::RateLimitedLog& problem_log, OnAnswer on_answer)
    : input_dropped_(input_dropped), problem_log_(problem_log), on_answer_(std::move(on_answer)) {}

core::Result<std::unique_ptr<SnapshotFetcher>> SnapshotFetcher::create(
    net::EventLoop& loop, const std::string& address, net::CounterFamily& input_dropped,
    core::RateLimitedLog& problem_log, OnAnswer on_answer) {
  auto f = std::unique_ptr<SnapshotFetcher>(
      new SnapshotFetcher(input_dropped, problem_log, std::move(on_answer)));
  net::FramedCallbacks cb;
  SnapshotFetcher* self = f.get();
  cb.on_message = [self](std::span<const std::byte> d) { self->onMessage(d); };
  cb.on_closed = [self](const net::StreamClosed& closed) { self->onClosed(closed); };
  auto r = net::Reconnector::create(loop, address, std::move(cb));
  if (!r) return r.error();
  f->stream_ = std::move(*r);
  return f;
}

bool SnapshotFetcher::request(uint64_t frame) {
  if (!stream_->isConnected()) return false;
  v1::QueryRequest request;
  request.set_snapshot_frame(frame);
  if (!stream_->send(request)) return false;
  inflight_.push_back(frame);
  return true;
}

void SnapshotFetcher::onMessage(std::span<const std::byte> data) {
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
  // The Reconnector logs the loss; the frames asked of this stream will get no answer.
  MW_DEBUG("stated stream closed ({}): {} request(s) unanswered", closed.detail, inflight_.size());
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

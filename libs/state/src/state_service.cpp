#include "metawall/state/state_service.h"

#include <fmt/format.h>

#include <algorithm>
#include <random>

#include "metawall/wall/roles.h"
#include "wire.h"

namespace metawall::state {

namespace {

DeviceTableOptions deviceOptions(const StateServiceOptions& options) {
  DeviceTableOptions devices = options.devices;
  devices.signed_times = !options.keys.empty();
  return devices;
}

}  // namespace

core::Status checkSnapshotFits(size_t max_devices, size_t max_answer_bytes) {
  if (maxSnapshotBytes(max_devices) <= max_answer_bytes) return {};
  size_t fit = max_answer_bytes / maxSnapshotEntryBytes();
  while (fit > 0 && maxSnapshotBytes(fit) > max_answer_bytes) --fit;
  return core::Error(fmt::format(
      "a snapshot of {} devices may take {} bytes ({} per device), over the query answer limit "
      "of {} bytes: at most {} devices fit",
      max_devices, maxSnapshotBytes(max_devices), maxSnapshotEntryBytes(), max_answer_bytes, fit));
}

StateService::StateService(const StateServiceOptions& options)
    : opener_(options.keys),
      limiter_(options.rate_limit),
      devices_(deviceOptions(options)),
      max_answer_bytes_(options.max_answer_bytes),
      instance_((uint64_t{std::random_device{}()} << 32) | std::random_device{}()),
      prediction_(options.prediction),
      stale_after_us_(options.devices.stale_after_us),
      max_devices_(options.devices.max_devices) {}

DropReason StateService::ingest(std::span<const std::byte> data, size_t original_size,
                                uint64_t source_key, int64_t now_us, uint64_t wall_us) {
  ++received_;
  DropReason reason = DropReason::kNone;
  std::span<const std::byte> body;
  if (original_size > kMaxDatagramBytes || data.size() > kMaxDatagramBytes) {
    reason = DropReason::kOversized;
  } else if (!limiter_.allow(source_key, now_us)) {
    reason = DropReason::kRateLimited;
  } else {
    reason = opener_.open(data, packet_, &body);
    if (reason == DropReason::kNone) {
      reason = devices_.offer(packet_, body, Source::kUdp, now_us, wall_us);
      if (reason == DropReason::kNone) observeGaze(packet_, wall_us);
    }
  }
  if (reason == DropReason::kNone) {
    ++accepted_;
  } else {
    ++dropped_[static_cast<size_t>(reason)];
  }
  return reason;
}

void StateService::pointerUpdate(uint32_t device_id, double gaze_x, double gaze_y, uint32_t buttons,
                                 uint64_t time_us, int64_t now_us, uint64_t wall_us) {
  v1::HandheldPacket& p = pointer_packet_;
  p.Clear();
  p.set_version(kWireVersion);
  p.set_device_id(device_id);
  p.set_sequence(++pointer_sequence_);
  p.set_send_time_us(time_us);
  p.set_gaze_x(static_cast<float>(std::clamp(gaze_x, 0.0, 1.0)));
  p.set_gaze_y(static_cast<float>(std::clamp(gaze_y, 0.0, 1.0)));
  const float axes[3][2] = {{1, 0}, {0, 1}, {0, 0}};
  for (const auto& a : axes) {
    auto* axis = p.add_axes();
    axis->set_x(a[0]);
    axis->set_y(a[1]);
  }
  p.set_zoom(1);
  p.set_buttons(buttons);
  if (!devices_.set(p, Source::kUsb, now_us, wall_us)) {
    ++pointers_dropped_;
  } else {
    observeGaze(p, wall_us);
  }
}

void StateService::observeGaze(const v1::HandheldPacket& packet, uint64_t wall_us) {
  // A frame-locked packet is a script's state for its frame: predicting it would change the run.
  if (!prediction_.enabled || packet.frame() != 0) return;
  // A head tracker's packets have no gaze to predict.
  if (!wall::carriesRole(packet, wall::Role::kGaze)) return;
  auto it = motions_.find(packet.device_id());
  if (it == motions_.end()) {
    // As many as the device table holds: the one heard from longest ago makes room.
    if (motions_.size() >= max_devices_ && !motions_.empty()) {
      motions_.erase(
          std::min_element(motions_.begin(), motions_.end(), [](const auto& a, const auto& b) {
            return a.second.arrival_wall_us < b.second.arrival_wall_us;
          }));
    }
    it = motions_.emplace(packet.device_id(), Motion{wall::GazeMotion(prediction_.geometry), 0})
             .first;
  }
  // The device's own clock times its samples: the gaps between its packets are what it saw.
  it->second.motion.add(static_cast<double>(packet.send_time_us()) * 1e-6,
                        {packet.gaze_x(), packet.gaze_y()});
  it->second.arrival_wall_us = wall_us;
}

std::string_view StateService::predictions(uint64_t wall_us) {
  predicted_bytes_.clear();
  if (!prediction_.enabled) return predicted_bytes_;
  const double lead_s = prediction_.lead_ms > 0
                            ? prediction_.lead_ms * 1e-3
                            : prediction_.frames_in_flight * latch_gap_smoothed_us_ * 1e-6;
  predicted_.clear_predicted();
  for (auto it = motions_.begin(); it != motions_.end();) {
    const Motion& m = it->second;
    const auto last_t = m.motion.lastTime();
    // A device gone quiet is stale: its last gaze stands, nothing is carried on.
    if (!last_t || static_cast<int64_t>(wall_us - m.arrival_wall_us) > stale_after_us_) {
      it = motions_.erase(it);
      continue;
    }
    if (predicted_.predicted_size() < static_cast<int>(kMaxPredictedDevices)) {
      const double age_s =
          wall_us > m.arrival_wall_us ? static_cast<double>(wall_us - m.arrival_wall_us) * 1e-6 : 0;
      const double ahead_s = age_s + lead_s;
      const wall::GazePoint p = m.motion.predict(*last_t + ahead_s);
      auto* e = predicted_.add_predicted();
      e->set_device_id(it->first);
      e->set_gaze_x(static_cast<float>(p.x));
      e->set_gaze_y(static_cast<float>(p.y));
      e->set_movement(wall::eyeMovementName(m.motion.movement()));
      e->set_ahead_ms(ahead_s * 1e3);
    }
    ++it;
  }
  predicted_.SerializeToString(&predicted_bytes_);
  return predicted_bytes_;
}

std::string_view StateService::error(std::string_view message) {
  response_.clear();
  wire::appendBytesField(response_, 2, message, /*always=*/true);
  return response_;
}

StateService::Answer StateService::answer(const v1::QueryRequest& request, int64_t now_us,
                                          uint64_t wall_us) {
  Answer answer = answerAnySize(request, now_us, wall_us);
  if (answer.bytes.size() <= max_answer_bytes_) return answer;
  // Only a snapshot can be this large (an error or the stats are a few hundred bytes).
  ++refused_too_large_;
  const auto counts = devices_.counts(now_us);
  const size_t size = answer.bytes.size();
  answer.bytes = error(
      fmt::format("the snapshot of {} devices is {} bytes, over the query answer limit of {} bytes",
                  counts.active + counts.stale, size, max_answer_bytes_));
  answer.latched = nullptr;
  return answer;
}

StateService::Answer StateService::answerAnySize(const v1::QueryRequest& request, int64_t now_us,
                                                 uint64_t wall_us) {
  switch (request.query_case()) {
    case v1::QueryRequest::kSnapshotFrame:
      return latchedAnswer(request.snapshot_frame(), now_us, wall_us);
    case v1::QueryRequest::kPeekFrame: {
      const uint64_t frame = request.peek_frame();
      if (frame == 0) return {error("snapshot frames start at 1"), nullptr};
      if (LatchedBytes latched = latch_.find(frame)) return {*latched, std::move(latched)};
      response_.clear();
      devices_.writeSnapshot(0, wall_us, now_us, response_, /*wrap_field=*/1, predictions(wall_us));
      return {response_, nullptr};
    }
    case v1::QueryRequest::kCurrent: {
      response_.clear();
      devices_.writeSnapshot(0, wall_us, now_us, response_, /*wrap_field=*/1, predictions(wall_us));
      return {response_, nullptr};
    }
    case v1::QueryRequest::kStats: {
      v1::QueryResponse response;
      *response.mutable_stats() = stats(now_us);
      response.SerializeToString(&response_);
      return {response_, nullptr};
    }
    case v1::QueryRequest::kHello:
    case v1::QueryRequest::kProof:
      return {error("a handshake message out of place: it opens a query stream"), nullptr};
    case v1::QueryRequest::QUERY_NOT_SET:
      break;
  }
  return {error("empty request: set snapshot_frame, peek_frame, current or stats"), nullptr};
}

StateService::Answer StateService::latchedAnswer(uint64_t frame, int64_t now_us, uint64_t wall_us) {
  if (frame == 0) return {error("snapshot frames start at 1"), nullptr};
  if (LatchedBytes latched = latch_.find(frame)) return {*latched, std::move(latched)};
  if (latch_.tooFarAhead(frame)) {
    ++refused_ahead_;
    if (frame > kMaxFrameNumber) {
      return {error(fmt::format("frame {} is above the largest frame number {}", frame,
                                kMaxFrameNumber)),
              nullptr};
    }
    return {error(fmt::format("frame {} is too far ahead: at most {} frames past the newest "
                              "latched frame {}",
                              frame, kLatchAhead, latch_.newest())),
            nullptr};
  }
  bool new_run = false;
  if (latch_.tooOld(frame)) {
    if (!startsNewRun(now_us)) {
      ++refused_too_old_;
      return {error(fmt::format(
                  "frame {} is too old: latched snapshots are kept for {} frames (newest {})",
                  frame, kKeptSnapshots, latch_.newest())),
              nullptr};
    }
    latch_.clear();
    ++new_runs_;
    new_run = true;
  }
  devices_.applyPending(frame, latch_.floorAfter(frame));
  retireLatch();
  // A connection may still be sending the buffer's last latch: then take a new one.
  if (hot_ == nullptr || hot_.use_count() > 1) hot_ = std::make_shared<std::string>();
  hot_->clear();
  devices_.writeSnapshot(frame, wall_us, now_us, *hot_, /*wrap_field=*/1, predictions(wall_us));
  last_latch_gap_us_ = latches_ == 0 ? 0 : now_us - last_latch_us_;
  // The frame time, for the measured lead; a pause of the wall (a second or more) is no frame.
  if (latches_ > 0 && last_latch_gap_us_ > 0 && last_latch_gap_us_ < 1'000'000) {
    latch_gap_smoothed_us_ =
        latch_gap_smoothed_us_ == 0
            ? static_cast<double>(last_latch_gap_us_)
            : 0.9 * latch_gap_smoothed_us_ + 0.1 * static_cast<double>(last_latch_gap_us_);
  }
  last_latch_us_ = now_us;
  ++latches_;
  LatchedBytes latched = latch_.store(frame, LatchedBytes(hot_));
  hot_frame_ = frame;
  devices_.setNewestLatched(latch_.newest());
  return {*latched, std::move(latched), true, new_run};
}

bool StateService::startsNewRun(int64_t now_us) const {
  return now_us - last_latch_us_ >= std::max(kNewRunAfterIdleUs, 4 * last_latch_gap_us_);
}

void StateService::retireLatch() {
  if (hot_frame_ == 0) return;
  latch_.replace(hot_frame_, std::make_shared<const std::string>(*hot_));
  hot_frame_ = 0;
}

v1::StatedStats StateService::stats(int64_t now_us) const {
  v1::StatedStats stats;
  stats.set_packets_received(received_);
  stats.set_packets_accepted(accepted_);
  auto& dropped = *stats.mutable_dropped();
  for (size_t i = 1; i < kDropReasonCount; ++i) {
    if (dropped_[i] != 0) {
      dropped[std::string(dropReasonName(static_cast<DropReason>(i)))] = dropped_[i];
    }
  }
  const auto counts = devices_.counts(now_us);
  stats.set_devices_active(counts.active);
  stats.set_devices_stale(counts.stale);
  stats.set_newest_latched_frame(latch_.newest());
  stats.set_instance(instance_);
  stats.set_devices_evicted(devices_.evicted());
  auto& pending_dropped = *stats.mutable_pending_dropped();
  for (size_t i = 0; i < kPendingDropCount; ++i) {
    const uint64_t n = devices_.pendingDropped(static_cast<PendingDrop>(i));
    if (n != 0) pending_dropped[std::string(pendingDropName(static_cast<PendingDrop>(i)))] = n;
  }
  stats.set_pending_packets(counts.pending);
  return stats;
}

}  // namespace metawall::state

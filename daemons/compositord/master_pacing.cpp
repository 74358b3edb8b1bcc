#include "master_pacing.h"

#include <algorithm>
#include <utility>

namespace metawall::compositord {

MasterPacing::MasterPacing(MasterPacingConfig config)
    : config_(std::move(config)),
      window_(config_.frames_in_flight, config_.last_frame),
      // Only the master itself until the others say Hello. No frame beyond the D after the last
      // release is ever granted, so the barrier needs to hold no more.
      barrier_(std::set<uint32_t>{0}, std::max<uint32_t>(1, config_.frames_in_flight)),
      governor_(config_.governor),
      // Without pacing the pacer still measures, but holds nothing (one frame "in flight").
      starts_(config_.pace_starts ? config_.frames_in_flight : 1) {}

bool MasterPacing::rendererJoined(uint32_t id, uint64_t last_frame) {
  renderers_present_.insert(id);
  return joined(last_frame);
}

bool MasterPacing::compositorJoined(uint32_t id, uint64_t last_frame) {
  compositors_present_.insert(id);
  barrier_.add(id);
  return joined(last_frame);
}

void MasterPacing::rendererLeft(uint32_t id) {
  renderers_present_.erase(id);
}

void MasterPacing::compositorLeft(uint32_t id) {
  compositors_present_.erase(id);
  // The rest of the wall goes on without it.
  barrier_.remove(id);
}

// Grants must stay above every frame a peer saw, or frame numbers would repeat in stats,
// stitched frames and stated's latched snapshots.
bool MasterPacing::joined(uint64_t last_frame) {
  if (last_frame <= peers_last_frame_) return false;
  peers_last_frame_ = last_frame;
  window_.skipPast(last_frame);
  return started_ && last_frame > window_.lastGranted();
}

std::vector<Grant> MasterPacing::grantsInFlight() const {
  std::vector<Grant> grants;
  grants.reserve(in_flight_.size());
  for (const auto& [frame, grant] : in_flight_) grants.push_back(grant);
  return grants;
}

bool MasterPacing::waitingForARenderer() const {
  return !started_ && start_forced_ && !config_.renderers.empty() && renderers_present_.empty();
}

std::optional<StartReport> MasterPacing::tryStart(bool forced) {
  if (started_) return std::nullopt;
  start_forced_ = start_forced_ || forced;
  StartReport report;
  for (uint32_t r : config_.renderers) {
    if (!renderers_present_.contains(r)) report.missing_renderers.push_back(r);
  }
  for (uint32_t c : config_.compositors) {
    if (!compositors_present_.contains(c)) report.missing_compositors.push_back(c);
  }
  const bool everyone = report.missing_renderers.empty() && report.missing_compositors.empty();
  if (!everyone && (!start_forced_ || waitingForARenderer())) return std::nullopt;
  started_ = true;
  return report;
}

std::optional<uint64_t> MasterPacing::nextGrantDue(uint64_t now_us) const {
  if (config_.min_grant_interval_us == 0 || last_grant_us_ == 0) return std::nullopt;
  const uint64_t due = last_grant_us_ + config_.min_grant_interval_us;
  if (due <= now_us) return std::nullopt;
  return due;
}

std::optional<NewGrant> MasterPacing::nextGrant(uint64_t now_us) {
  if (!started_ || nextGrantDue(now_us)) return std::nullopt;
  const uint64_t previous = window_.lastGranted();
  const auto frame = window_.grantNext();
  if (!frame) return std::nullopt;
  NewGrant out;
  if (*frame != previous + 1) {
    // The window skipped numbers a peer saw under an earlier master: nothing of them is in
    // flight, so the barrier moves past them too.
    out.renumbered_through = *frame - 1;
    barrier_.skipPast(*frame - 1);
  }
  out.grant.frame = *frame;
  out.grant.deadline_us = now_us + uint64_t{config_.deadline_ms} * 1000;
  out.grant.quality_step = governor_.step();
  out.grant.start_at_us = starts_.grant(*frame, now_us);
  in_flight_[*frame] = out.grant;
  last_grant_us_ = now_us;
  const uint64_t grace_ms = std::max(config_.deadline_ms, kMinBarrierGraceMs);
  barrier_.setDeadline(*frame, out.grant.deadline_us + grace_ms * 1000);
  return out;
}

SwapReadyCheck MasterPacing::swapReady(uint64_t frame, uint32_t id) {
  if (frame == 0 || frame > pacing::kMaxFrameNumber) return SwapReadyCheck::kNoFrame;
  if (frame > window_.lastGranted()) {
    // A compositor back from a master before this one holds frames of its numbering (it said
    // so in its Hello): harmless, and the grants will jump past them.
    return frame <= peers_last_frame_ ? SwapReadyCheck::kIgnored : SwapReadyCheck::kNotGranted;
  }
  switch (barrier_.ready(frame, id)) {
    case pacing::ReadyResult::kAccepted:
      return SwapReadyCheck::kAccepted;
    case pacing::ReadyResult::kReleased:
    case pacing::ReadyResult::kUnknown:
      return SwapReadyCheck::kIgnored;
    case pacing::ReadyResult::kBeyondWindow:
      break;
  }
  // Granted frames are never beyond the barrier's window; this is the barrier's own bound.
  return SwapReadyCheck::kNotGranted;
}

std::optional<Release> MasterPacing::nextRelease(uint64_t now_us) {
  auto barrier = barrier_.takeReleasable(now_us);
  if (!barrier) return std::nullopt;
  const uint64_t frame = barrier->frame;
  Release release;
  release.frame = frame;
  release.release_time_us = now_us;
  release.missing_compositors = std::move(barrier->missing);
  release.timed_out = std::move(barrier->timed_out);
  window_.swapped(frame);
  in_flight_.erase(frame);
  starts_.released(frame, now_us);
  release.governor = feedGovernor(frame, now_us, release.timed_out.empty());
  return release;
}

std::optional<GovernorFeed> MasterPacing::feedGovernor(uint64_t frame, uint64_t release_time_us,
                                                       bool on_time) {
  std::optional<GovernorFeed> feed;
  if (on_time && governor_last_frame_ != 0 && frame == governor_last_frame_ + 1 &&
      release_time_us > governor_last_release_us_) {
    feed.emplace();
    feed->step_before = governor_.step();
    feed->step_after = governor_.onFrame(
        static_cast<double>(release_time_us - governor_last_release_us_) / 1000.0);
    feed->smoothed_ms = governor_.smoothedMs();
  }
  governor_last_frame_ = frame;
  governor_last_release_us_ = release_time_us;
  return feed;
}

}  // namespace metawall::compositord

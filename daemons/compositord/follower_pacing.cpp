#include "follower_pacing.h"

#include <algorithm>

#include <fmt/format.h>

#include "metawall/pacing/frame_pacing.h"

namespace metawall::compositord {
namespace {

// Frame 0 and frames above the largest number are no frames (pacing::kMaxFrameNumber).
core::Status checkFrameNumber(uint64_t frame) {
  if (frame == 0) return core::Error("frame 0 (frames are numbered from 1)");
  if (frame > pacing::kMaxFrameNumber) {
    return core::Error(
        fmt::format("frame {} above the largest frame number {}", frame, pacing::kMaxFrameNumber));
  }
  return {};
}

}  // namespace

FollowerPacing::FollowerPacing(uint32_t frames_in_flight)
    : frames_in_flight_(std::max<uint32_t>(1, frames_in_flight)) {}

core::Status FollowerPacing::onRelease(uint64_t frame) const {
  if (auto s = checkFrameNumber(frame); !s) return s.error().context("release");
  if (frame > last_grant_seen_) {
    return core::Error(fmt::format("release of frame {}, never granted (the newest grant is {})",
                                   frame, last_grant_seen_));
  }
  return {};
}

core::Result<GrantPlan> FollowerPacing::onGrant(uint64_t frame, uint64_t last_presented,
                                                uint64_t last_completed) {
  if (auto s = checkFrameNumber(frame); !s) return s.error().context("grant");
  if (stream_last_grant_ != 0 && frame <= stream_last_grant_) {
    return core::Error(
        fmt::format("grant of frame {} after frame {} on the same stream (grants only go up)",
                    frame, stream_last_grant_));
  }
  stream_last_grant_ = frame;
  GrantPlan plan;
  uint64_t completed = last_completed;
  // Completes every frame up to `through` that is not complete yet.
  auto skipThrough = [&](uint64_t through) {
    if (through <= completed) return;
    plan.skip_through = through;
    completed = through;
  };
  if (fresh_stream_) {
    fresh_stream_ = false;
    if (last_presented != 0 && frame <= last_presented) {
      // The master never grants a frame again once it is released: it restarted.
      plan.start_over = true;
      last_grant_seen_ = 0;
      completed = 0;
    } else {
      // The oldest grant in flight: anything older was released without this compositor.
      plan.drop_before = frame;
      skipThrough(frame - 1);
    }
  } else if (last_grant_seen_ != 0 && frame > last_grant_seen_ + 1) {
    skipThrough(frame - 1);  // grants never skip on one stream; be safe anyway
  }
  // The frame ring's window is D frames past the last completed one.
  if (frame > completed + frames_in_flight_) skipThrough(frame - frames_in_flight_);
  last_grant_seen_ = std::max(last_grant_seen_, frame);
  return plan;
}

}  // namespace metawall::compositord

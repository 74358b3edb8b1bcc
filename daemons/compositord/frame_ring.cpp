#include "frame_ring.h"

#include <algorithm>
#include <climits>
#include <cstdint>
#include <utility>

#include <fmt/format.h>

#include "frame_overlay.h"
#include "metawall/net/event_loop.h"
#include "metawall/pixels/overlay.h"

namespace metawall::compositord {
namespace {

std::string_view addResultLabel(pacing::AddResult r) {
  switch (r) {
    case pacing::AddResult::kAccepted:
      return "accepted";
    case pacing::AddResult::kLate:
      return "late";
    case pacing::AddResult::kDuplicate:
      return "duplicate";
    case pacing::AddResult::kUnknownRenderer:
      return "unexpected_renderer";
    case pacing::AddResult::kTooFarAhead:
      return "too_far_ahead";
  }
  return "unknown";
}

// The drawn pixels of a fragment: its runs' (validated: 4 rgba bytes each).
uint64_t runPixels(const v1::Fragment& f) {
  uint64_t n = 0;
  for (const v1::Run& run : f.runs()) n += run.rgba().size() / 4;
  return n;
}

}  // namespace

FrameRing::FrameRing(FrameRingConfig config, std::vector<std::unique_ptr<scanout::Sink>> sinks,
                     std::optional<FrameStatsLog> stats_log, CompositorMetrics& metrics)
    : config_(std::move(config)),
      metrics_(metrics),
      // The assembler's window is D, enough for every granted frame (see granted()).
      assembler_(config_.renderers, config_.frames_in_flight),
      compositor_(
          std::make_unique<pixels::Compositor>(pixels::CompositorOptions{config_.threads, 0})),
      sinks_(std::move(sinks)),
      stats_log_(std::move(stats_log)) {
  ring_.resize(config_.frames_in_flight + 1);
  for (auto& slot : ring_) {
    slot.tiles.reserve(config_.tile_rects.size());
    for (size_t i = 0; i < config_.tile_rects.size(); ++i) {
      slot.tiles.emplace_back(config_.tile_width_px, config_.tile_height_px);
    }
  }
  fragment_ptrs_.reserve(config_.renderers.size());
  targets_.reserve(config_.tile_rects.size());
  views_.reserve(config_.tile_rects.size());
}

std::vector<uint32_t> FrameRing::expectedRenderers() const {
  std::vector<uint32_t> expected;
  for (uint32_t r : config_.renderers) {
    if (!absent_renderers_.contains(r)) expected.push_back(r);
  }
  return expected;
}

void FrameRing::rendererLeft(uint32_t id) {
  absent_renderers_.insert(id);
  assembler_.setRenderers(expectedRenderers());
}

void FrameRing::rendererJoined(uint32_t id) {
  if (absent_renderers_.erase(id) > 0) assembler_.setRenderers(expectedRenderers());
}

void FrameRing::granted(uint64_t frame, uint64_t deadline_us, uint64_t grant_time_us) {
  assembler_.granted(frame, deadline_us);
  grant_times_.insert_or_assign(frame, grant_time_us);  // a restarted master grants anew
  // Bounded however the frames go: at most a window's worth of grants is still open.
  while (grant_times_.size() > 4 * (config_.frames_in_flight + 1)) {
    grant_times_.erase(grant_times_.begin());
  }
}

bool FrameRing::add(v1::Fragment&& fragment, size_t bytes, uint64_t arrival_us) {
  const uint64_t frame = fragment.frame();
  const uint32_t renderer = fragment.renderer_id();
  const pacing::AddResult r = assembler_.add(std::move(fragment));
  if (r == pacing::AddResult::kAccepted) {
    metrics_.fragments.inc();
    arrival_times_[frame][renderer] = arrival_us;
    return true;
  }
  metrics_.dropped.with(addResultLabel(r)).inc();
  MW_DEBUG("renderer {}: fragment of frame {} ({} bytes) dropped: {}", renderer, frame, bytes,
           addResultLabel(r));
  return false;
}

FrameRing::Slot* FrameRing::compositeNext(uint64_t now_us) {
  const uint64_t next = assembler_.lastCompleted() + 1;
  // The ring slot of the next frame still holds an older frame waiting for its release.
  if (ring_[next % ring_.size()].frame != 0) return nullptr;
  auto ready = assembler_.takeReady(now_us);
  if (!ready) return nullptr;
  Slot& slot = ring_[ready->frame % ring_.size()];
  composite(slot, *ready);
  return &slot;
}

void FrameRing::composite(Slot& slot, pacing::ReadyFrame& ready) {
  slot.frame = ready.frame;
  fragment_ptrs_.clear();
  for (const auto& f : ready.fragments) fragment_ptrs_.push_back(&f);
  targets_.clear();
  for (size_t i = 0; i < config_.tile_rects.size(); ++i) {
    targets_.push_back({config_.tile_rects[i], &slot.tiles[i], fragment_ptrs_});
  }
  const int64_t t0 = net::nowUs();
  compositor_->compositeFrame(targets_, config_.background_rgba);
  const int64_t composite_us = net::nowUs() - t0;

  FrameStats& st = slot.stats;
  st = FrameStats{};
  st.composite_done_time_us = net::wallClockUs();
  const auto arrivals = arrival_times_.find(ready.frame);
  st.frame = ready.frame;
  st.compositor = config_.compositor_id;
  // Renderers that left are not waited for, but the frame still lacks their part.
  std::set<uint32_t> missing(ready.missing_renderers.begin(), ready.missing_renderers.end());
  std::set<uint32_t> sent;
  for (const auto& f : ready.fragments) {
    const uint64_t bytes = f.ByteSizeLong();
    st.bytes_in += bytes;
    uint64_t arrival_us = 0;
    if (arrivals != arrival_times_.end()) {
      if (auto a = arrivals->second.find(f.renderer_id()); a != arrivals->second.end()) {
        arrival_us = a->second;
      }
    }
    st.renderers.push_back(
        {f.renderer_id(), f.level(), f.render_us(), f.triangles_drawn(), bytes, f.viewport_x(),
         f.viewport_y(), f.scale(), f.cpu_us(), f.band_triangles(), f.times(), arrival_us,
         f.viewers().empty() ? std::nullopt : std::optional(f.viewer()), runPixels(f)});
    if (st.viewers.empty() && !f.viewers().empty()) {
      st.viewers.assign(f.viewers().begin(), f.viewers().end());
    }
    // The LOD of the frame: every renderer drew with the grant's step; tau is per level.
    st.cluster_lod = f.cluster_lod();
    st.quality_step = f.quality_step();
    if (f.level() < 64) {
      if (st.tau_px.size() <= f.level()) st.tau_px.resize(f.level() + 1, 0.0);
      st.tau_px[f.level()] = f.tau_px();
    }
    sent.insert(f.renderer_id());
    // Every renderer draws the same snapshot, so their gazes agree; the newest arrival is the
    // one a late packet would show, and the conservative end of gaze-to-photon latency.
    if (!st.has_gaze || f.gaze_arrival_time_us() > st.gaze_arrival_time_us) {
      st.has_gaze = true;
      st.gaze_x_px = f.gaze_x_px();
      st.gaze_y_px = f.gaze_y_px();
      st.gaze_arrival_time_us = f.gaze_arrival_time_us();
    }
    // Several viewers: each renderer carries its own viewer's gaze; the frame's is viewer 0's.
    if (!f.viewers().empty()) {
      st.gaze_x_px = f.viewers(0).gaze_x_px();
      st.gaze_y_px = f.viewers(0).gaze_y_px();
    }
    // They agree on the state too, unless one drew an older state for want of its snapshot: the
    // smallest is the frame's stalest part, what an off-script check must see.
    st.state_frame =
        st.has_state_frame ? std::min(st.state_frame, f.state_frame()) : f.state_frame();
    st.has_state_frame = true;
  }
  for (uint32_t r : absent_renderers_) {
    if (!sent.contains(r)) missing.insert(r);
  }
  st.missing_renderers.assign(missing.begin(), missing.end());
  st.degraded = !missing.empty();
  st.composite_ms = static_cast<double>(composite_us) / 1000.0;
  if (auto g = grant_times_.find(ready.frame); g != grant_times_.end()) {
    st.grant_time_us = g->second;
  }
  // Older grants can no longer be composited.
  grant_times_.erase(grant_times_.begin(), grant_times_.upper_bound(ready.frame));
  arrival_times_.erase(arrival_times_.begin(), arrival_times_.upper_bound(ready.frame));

  ++frames_composited_;
  metrics_.composited.inc();
  metrics_.composite_seconds.observe(static_cast<double>(composite_us) / 1e6);
  if (st.degraded) {
    ++frames_degraded_;
    metrics_.degraded.inc();
    MW_DEBUG("frame {} degraded: missing renderers [{}]", ready.frame,
             fmt::join(st.missing_renderers, ","));
  }

  auto* sr = slot.swap_ready.mutable_swap_ready();
  sr->Clear();
  sr->set_frame(ready.frame);
  sr->set_compositor_id(config_.compositor_id);
  sr->set_degraded(st.degraded);
  for (uint32_t r : st.missing_renderers) sr->add_missing_renderers(r);
  sr->set_composite_us(static_cast<uint32_t>(std::min<int64_t>(composite_us, UINT32_MAX)));
}

std::optional<uint64_t> FrameRing::nextDeadline() const {
  const uint64_t next = assembler_.lastCompleted() + 1;
  if (ring_[next % ring_.size()].frame != 0) return std::nullopt;
  return assembler_.nextDeadline();
}

bool FrameRing::release(uint64_t frame, uint64_t release_time_us, uint64_t receipt_us,
                        std::span<const uint32_t> missing_compositors) {
  if (frame <= released_through_) return false;
  released_through_ = frame;
  dropBefore(frame);
  Slot& slot = ring_[frame % ring_.size()];
  if (slot.frame != frame) return false;
  slot.stats.missing_compositors.assign(missing_compositors.begin(), missing_compositors.end());
  if (!missing_compositors.empty()) slot.stats.degraded = true;
  present(slot, release_time_us, receipt_us);
  return true;
}

void FrameRing::present(Slot& slot, uint64_t release_time_us, uint64_t receipt_us) {
  const int64_t skew = static_cast<int64_t>(receipt_us) - static_cast<int64_t>(release_time_us);
  if (config_.overlay) {
    // After compositing, before the sinks: every output shows it (the slot's tiles are composited
    // anew for its next frame).
    const std::vector<pixels::OverlayViewport> viewports =
        overlayViewports(slot.stats, config_.viewport_width_px, config_.viewport_height_px);
    std::vector<std::array<double, 2>> more_gazes;
    for (size_t v = 1; v < slot.stats.viewers.size(); ++v) {
      more_gazes.push_back({slot.stats.viewers[v].gaze_x_px(), slot.stats.viewers[v].gaze_y_px()});
    }
    pixels::FrameOverlay overlay{slot.stats.has_gaze, slot.stats.gaze_x_px, slot.stats.gaze_y_px,
                                 viewports, &overlay_image_};
    overlay.more_gazes = more_gazes;
    for (size_t i = 0; i < config_.tile_rects.size(); ++i) {
      pixels::drawOverlay(overlay, config_.plane, config_.tile_rects[i], slot.tiles[i]);
    }
  }
  views_.clear();
  for (size_t i = 0; i < config_.tile_coords.size(); ++i) {
    views_.push_back({config_.tile_coords[i].column, config_.tile_coords[i].row, &slot.tiles[i]});
  }
  const int64_t t0 = net::nowUs();
  for (auto& sink : sinks_) {
    if (auto s = sink->present(slot.frame, views_); !s) {
      metrics_.sink_errors.inc();
      error_log_.log(core::LogLevel::kError, fmt::format("{}: frame {}: {}", sink->name(),
                                                         slot.frame, s.error().message()));
    }
  }
  const int64_t present_us = net::nowUs() - t0;
  // The photons: the tiles have left for every sink (display, files) by now.
  slot.stats.present_time_us = net::wallClockUs();
  slot.stats.skew_us = skew;
  slot.stats.release_time_us = release_time_us;
  slot.stats.present_ms = static_cast<double>(present_us) / 1000.0;
  metrics_.skew_seconds.observe(static_cast<double>(std::max<int64_t>(skew, 0)) / 1e6);
  metrics_.present_seconds.observe(static_cast<double>(present_us) / 1e6);
  metrics_.presented.inc();
  if (stats_log_) {
    if (auto s = stats_log_->append(slot.stats); !s) {
      error_log_.log(core::LogLevel::kError, s.error().message());
    }
  }
  last_presented_ = slot.frame;
  MW_DEBUG("presented frame {} (skew {} us)", slot.frame, skew);
  slot.frame = 0;
}

void FrameRing::dropBefore(uint64_t frame) {
  for (auto& slot : ring_) {
    if (slot.frame != 0 && slot.frame < frame) {
      // Released without us (we were away); it will never be shown.
      metrics_.unpresented.inc();
      slot.frame = 0;
    }
  }
}

void FrameRing::fastForward(uint64_t through) {
  const uint64_t before = assembler_.lastCompleted();
  if (through <= before) return;
  // O(1) however far the master jumped (a restarted master skips what its peers saw).
  assembler_.skipPast(through);
  arrival_times_.erase(arrival_times_.begin(), arrival_times_.upper_bound(through));
  const uint64_t skipped = through - before;
  metrics_.skipped.inc(skipped);
  MW_INFO("skipped {} frame(s) up to {} that this compositor was not part of", skipped, through);
}

void FrameRing::skipPast(uint64_t through) {
  assembler_.skipPast(through);
  arrival_times_.erase(arrival_times_.begin(), arrival_times_.upper_bound(through));
}

void FrameRing::startOver() {
  assembler_ = pacing::FrameAssembler(expectedRenderers(), config_.frames_in_flight);
  arrival_times_.clear();
  for (auto& slot : ring_) slot.frame = 0;
  released_through_ = 0;
  last_presented_ = 0;
}

std::vector<const FrameRing::Slot*> FrameRing::heldSlots() const {
  std::vector<const Slot*> held;
  for (const auto& slot : ring_) {
    if (slot.frame != 0) held.push_back(&slot);
  }
  return held;
}

core::Status FrameRing::finish() {
  core::Status first;
  for (auto& sink : sinks_) {
    if (auto s = sink->finish(); !s && first) first = s.error().context(sink->name());
  }
  return first;
}

}  // namespace metawall::compositord

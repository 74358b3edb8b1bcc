// FrameRing: one compositor's frames from grant to present (docs/ARCHITECTURE.md data flow steps
// 7 and 8). libs/pacing's FrameAssembler collects each granted frame's fragments; a frame whose
// fragments are all in, or whose deadline passed, is composited (pixels::Compositor) into the
// tiles of one slot of a ring; the slot is presented to the sinks once the swap barrier releases
// the frame, and its stats go to the stats log.
//
// The ring holds frames_in_flight + 1 slots (D + 1), allocated once: D frames in flight plus one
// composited frame waiting for its release. Frame N uses slot N mod (D + 1), so a frame is not
// composited while its slot still holds an older frame waiting for its release.
//
// Renderers. Every frame waits for the configured renderers except those whose stream closed
// and that have not come back (rendererLeft / rendererJoined): a frame is not held up for them,
// but it still lacks their part, so it is marked degraded with them among its missing renderers.
//
// Which frames are granted, released, skipped or dropped is decided by the master's or the
// follower's pacing (master_pacing.h, follower_pacing.h); the ring carries it out.
//
// Times: `now_us`, deadlines and release times are wall clock (net::wallClockUs()), the clock
// every daemon compares; the ring times compositing and the sinks with the monotonic clock and
// stamps a presented frame with the wall clock of the moment the sinks returned.
// Threads: the loop's thread; compositing runs on pixels::Compositor's threads while the caller
// waits.
#pragma once

#include <cstdint>
#include <map>
#include <memory>
#include <optional>
#include <set>
#include <span>
#include <string>
#include <vector>

#include "compositor_metrics.h"
#include "frame_stats_log.h"
#include "metawall/core/log.h"
#include "metawall/core/result.h"
#include "metawall/pacing/frame_pacing.h"
#include "metawall/pixels/compositor.h"
#include "metawall/pixels/image.h"
#include "metawall/pixels/overlay.h"
#include "metawall/scanout/sink.h"
#include "metawall/scanout/wall_canvas.h"
#include "metawall/v1/stream.pb.h"
#include "metawall/wall/geometry.h"

namespace metawall::compositord {

struct FrameRingConfig {
  uint32_t compositor_id = 0;
  int tile_width_px = 0, tile_height_px = 0;
  // This compositor's tiles: where each is on the wall grid and on the wall plane, same order.
  std::vector<scanout::TileCoord> tile_coords;
  std::vector<wall::Rect> tile_rects;
  std::vector<uint32_t> renderers;  // every frame waits for these (sorted, unique)
  uint32_t frames_in_flight = 2;    // D >= 1
  uint32_t background_rgba = 0;
  int threads = 1;  // compositing threads, >= 1
  // The overlay (setOverlay): the wall plane, and a viewport's size at scale 1 (the tile size
  // when foveated, the plane when fullres: CompositorConfig::limits).
  wall::Rect plane;
  int viewport_width_px = 0, viewport_height_px = 0;
  bool overlay = false;  // drawn from the start
};

class FrameRing {
 public:
  // One frame's tiles from composite to present.
  struct Slot {
    uint64_t frame = 0;  // 0: free
    std::vector<pixels::TileBuffer> tiles;
    FrameStats stats;
    v1::StreamMessage swap_ready;  // this compositor's SwapReady of the frame
  };

  // `sinks` get every presented frame in order; `stats_log` (may be empty) a line per presented
  // frame. `metrics` must outlive the ring.
  FrameRing(FrameRingConfig config, std::vector<std::unique_ptr<scanout::Sink>> sinks,
            std::optional<FrameStatsLog> stats_log, CompositorMetrics& metrics);

  // Renderer `id`'s stream closed: frames not yet complete stop waiting for it. It is named
  // missing in every frame it sends nothing to until rendererJoined(id).
  void rendererLeft(uint32_t id);
  // Renderer `id` said Hello (again): frames not yet complete wait for it.
  void rendererJoined(uint32_t id);

  // Frame `frame` was granted with compositing deadline `deadline_us`, at `grant_time_us` (this
  // compositor's wall clock, for the stats). A frame outside the window of D frames past the
  // last completed one is not opened (its fragments are refused as late or too far ahead).
  void granted(uint64_t frame, uint64_t deadline_us, uint64_t grant_time_us);

  // Takes a validated fragment (pixels::validateFragment) of `bytes` serialized bytes, whole at
  // `arrival_us` (wall clock, for the stats; 0: unknown); true when it is accepted into its
  // frame. A dropped one is counted by reason and logged at debug level.
  bool add(v1::Fragment&& fragment, size_t bytes, uint64_t arrival_us = 0);

  // Composites the next frame, in order, if it is ready at `now_us` and its slot is free: its
  // stats and SwapReady are filled in and the slot is returned, holding the frame until it is
  // presented or dropped. nullptr when there is none.
  Slot* compositeNext(uint64_t now_us);

  // When the next frame becomes ready without more fragments (its deadline), for the loop's
  // timer; nullopt when no frame is open with a grant, or when its slot is busy (a release, not
  // a time, frees it).
  std::optional<uint64_t> nextDeadline() const;
  // True while a granted frame is open (waiting for fragments or its deadline), busy slot or not.
  bool frameOpen() const { return assembler_.nextDeadline().has_value(); }

  // The swap barrier released `frame` (release_time_us: the master's clock; receipt_us: this
  // compositor's when it learnt of it). Composited frames older than it were released without
  // this compositor and are dropped unshown; `frame` itself is presented if it is composited
  // here. Returns true when it presented `frame`. A frame at or below releasedThrough() changes
  // nothing. `missing_compositors` (the master's barrier released the frame without them) go
  // into the frame's stats, which are then degraded.
  bool release(uint64_t frame, uint64_t release_time_us, uint64_t receipt_us,
               std::span<const uint32_t> missing_compositors = {});
  // Presents `slot` (composited, not yet presented) to every sink and frees it, with the overlay
  // drawn into its tiles first while it is on. A sink's error is counted and logged
  // (rate-limited); the frame counts as presented all the same.
  void present(Slot& slot, uint64_t release_time_us, uint64_t receipt_us);

  // Frames composited here and older than `frame` were released without this compositor: they
  // are dropped unshown (counted as unpresented).
  void dropBefore(uint64_t frame);
  // Frames up to `through` that this compositor was never granted (it was away) are complete
  // without being composited: counted as skipped and logged. O(1) however far `through` is.
  void fastForward(uint64_t through);
  // Frame numbers up to `through` were never in flight (the master's grants jumped past the
  // numbers its peers saw): frames move past them, nothing is counted.
  void skipPast(uint64_t through);
  // The master restarted: every frame is forgotten, open, composited, released and presented
  // alike, and numbering starts over from the next grant.
  void startOver();

  // The overlay (libs/pixels overlay.h) of the frame's gaze and of each level's viewport, drawn
  // into every tile of each frame presented from now on while on.
  void setOverlay(bool on) { config_.overlay = on; }
  // A picture the overlay shows too (OverlayImageFile's): its pixels must stay valid until the
  // next call.
  void setOverlayImage(const pixels::OverlayImage& image) { overlay_image_ = image; }
  bool overlay() const { return config_.overlay; }

  // Each slot that holds a composited frame waiting for its release, in slot order.
  std::vector<const Slot*> heldSlots() const;

  uint64_t lastCompleted() const { return assembler_.lastCompleted(); }
  uint64_t releasedThrough() const { return released_through_; }
  uint64_t lastPresented() const { return last_presented_; }
  uint64_t framesComposited() const { return frames_composited_; }
  uint64_t framesDegraded() const { return frames_degraded_; }

  // Ends every sink (movies get their trailer). The first error, named by its sink.
  core::Status finish();

 private:
  std::vector<uint32_t> expectedRenderers() const;
  void composite(Slot& slot, pacing::ReadyFrame& ready);

  FrameRingConfig config_;
  pixels::OverlayImage overlay_image_;  // none while empty
  CompositorMetrics& metrics_;
  pacing::FrameAssembler assembler_;
  std::set<uint32_t> absent_renderers_;  // had a stream that closed, not back yet
  std::unique_ptr<pixels::Compositor> compositor_;
  std::vector<Slot> ring_;
  std::map<uint64_t, uint64_t> grant_times_;  // frame → wall clock when granted (stats)
  // frame → renderer → wall clock when its fragment was accepted (stats); only frames the
  // assembler holds, so at most D frames of the configured renderers.
  std::map<uint64_t, std::map<uint32_t, uint64_t>> arrival_times_;
  std::vector<std::unique_ptr<scanout::Sink>> sinks_;
  std::optional<FrameStatsLog> stats_log_;
  core::RateLimitedLog error_log_{5.0, 20.0};

  uint64_t released_through_ = 0;  // newest release seen
  uint64_t last_presented_ = 0;
  uint64_t frames_composited_ = 0;
  uint64_t frames_degraded_ = 0;

  // Scratch of compositing and presenting, reserved once.
  std::vector<const v1::Fragment*> fragment_ptrs_;
  std::vector<pixels::CompositeTarget> targets_;
  std::vector<scanout::TileView> views_;
};

}  // namespace metawall::compositord

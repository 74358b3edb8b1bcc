// A whole frame's composite for one compositor (docs/ARCHITECTURE.md data flow step 7): clear each
// tile it scans out to the background, then composite that tile's fragments in order, split by rows
// over a pool of threads created once. The result is byte-identical to compositing on one thread
// with compositeFragment, whatever the number of threads.
#pragma once

#include <atomic>
#include <condition_variable>
#include <cstdint>
#include <mutex>
#include <span>
#include <thread>
#include <vector>

#include "metawall/pixels/image.h"
#include "metawall/v1/stream.pb.h"
#include "metawall/wall/geometry.h"

namespace metawall::pixels {

// One tile of a frame: where it lies on the wall, its buffer and the fragments to composite into
// it, in precedence order (renderer-id order: on equal depth the earlier fragment's pixel stays).
// A compositor that owns several tiles usually passes the same fragment list for each of them.
// Pointers and spans are borrowed for the duration of compositeFrame only.
struct CompositeTarget {
  wall::Rect rect;  // the tile on the wall plane; rect.width × rect.height == tile's size
  TileBuffer* tile = nullptr;
  std::span<const v1::Fragment* const> fragments;  // each one validated (validateFragment)
};

struct CompositorOptions {
  // Threads that composite, the calling thread included: threads − 1 workers are started once
  // by the constructor. >= 1.
  int threads = 1;
  // Rows per unit of work. A band is cleared and then composited while it is still in cache, and
  // bands are dealt to threads as they become free. 0 picks about 256 KiB of tile per band.
  int band_rows = 0;
};

// Owns the worker threads. compositeFrame is called from one thread at a time (the compositor's
// loop); it returns when every target is done. Steady state allocates nothing.
class Compositor {
 public:
  explicit Compositor(const CompositorOptions& options = {});
  ~Compositor();  // stops and joins the workers
  Compositor(const Compositor&) = delete;
  Compositor& operator=(const Compositor&) = delete;

  // For every target: clears the tile to `background_rgba` (depth kFarDepth) and composites its
  // fragments into it with compositeFragment. Targets must not share a TileBuffer.
  void compositeFrame(std::span<const CompositeTarget> targets, uint32_t background_rgba);

  int threads() const { return static_cast<int>(workers_.size()) + 1; }

 private:
  void workerLoop();
  void runBands();  // claims and composites bands until none is left

  int band_rows_option_;
  std::vector<std::thread> workers_;

  // The current job, published under mutex_ by compositeFrame.
  std::mutex mutex_;
  std::condition_variable start_cv_;
  std::condition_variable done_cv_;
  uint64_t generation_ = 0;  // bumped per job; workers run each generation once
  int busy_workers_ = 0;     // workers still running the current job
  bool stopping_ = false;

  std::span<const CompositeTarget> targets_;
  uint32_t background_ = 0;
  std::vector<int> band_rows_;   // per target: rows per band
  std::vector<int> first_band_;  // per target: index of its first band; back() = total bands
  std::atomic<int> next_band_{0};
};

}  // namespace metawall::pixels

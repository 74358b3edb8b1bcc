#include "metawall/pixels/compositor.h"

#include <algorithm>
#include <cassert>

#include "metawall/pixels/composite.h"

namespace metawall::pixels {
namespace {

// About this much tile (colour + depth) per band: it stays in L2 between the clear and the last
// fragment, so each tile byte goes to memory once per frame.
constexpr int kBandBytes = 256 * 1024;

}  // namespace

Compositor::Compositor(const CompositorOptions& options) : band_rows_option_(options.band_rows) {
  assert(options.threads >= 1 && options.band_rows >= 0);
  workers_.reserve(static_cast<size_t>(std::max(0, options.threads - 1)));
  for (int i = 1; i < options.threads; ++i) workers_.emplace_back([this] { workerLoop(); });
}

Compositor::~Compositor() {
  {
    std::lock_guard lock(mutex_);
    stopping_ = true;
  }
  start_cv_.notify_all();
  for (std::thread& t : workers_) t.join();
}

void Compositor::compositeFrame(std::span<const CompositeTarget> targets,
                                uint32_t background_rgba) {
  // Cut every target into bands; the vectors keep their capacity, so only the first frames
  // allocate.
  band_rows_.clear();
  first_band_.clear();
  int total = 0;
  for (const CompositeTarget& t : targets) {
    assert(t.tile && t.tile->width() == t.rect.width && t.tile->height() == t.rect.height);
    const int width = std::max(1, t.rect.width);
    const int rows =
        band_rows_option_ > 0 ? band_rows_option_ : std::max(1, kBandBytes / (8 * width));
    band_rows_.push_back(rows);
    first_band_.push_back(total);
    total += (t.rect.height + rows - 1) / rows;
  }
  first_band_.push_back(total);

  targets_ = targets;
  background_ = background_rgba;
  next_band_.store(0, std::memory_order_relaxed);
  if (workers_.empty() || total <= 1) {
    runBands();
  } else {
    {
      std::lock_guard lock(mutex_);
      busy_workers_ = static_cast<int>(workers_.size());
      ++generation_;
    }
    start_cv_.notify_all();
    runBands();
    std::unique_lock lock(mutex_);
    done_cv_.wait(lock, [this] { return busy_workers_ == 0; });
  }
  targets_ = {};
}

void Compositor::workerLoop() {
  uint64_t seen = 0;
  for (;;) {
    {
      std::unique_lock lock(mutex_);
      start_cv_.wait(lock, [&] { return stopping_ || generation_ != seen; });
      if (stopping_) return;
      seen = generation_;
    }
    runBands();
    std::lock_guard lock(mutex_);
    if (--busy_workers_ == 0) done_cv_.notify_one();
  }
}

void Compositor::runBands() {
  const int total = first_band_.back();
  for (;;) {
    const int band = next_band_.fetch_add(1, std::memory_order_relaxed);
    if (band >= total) return;
    // The target whose bands contain `band`: the last first_band_ entry <= band.
    const auto next = std::upper_bound(first_band_.begin(), first_band_.end() - 1, band);
    const size_t t = static_cast<size_t>(next - first_band_.begin()) - 1;
    const CompositeTarget& target = targets_[t];
    const int rows = band_rows_[t];
    const int row_begin = (band - first_band_[t]) * rows;
    const int row_end = std::min(target.rect.height, row_begin + rows);
    // Each band is cleared and composited by one thread, fragments in the given order, so the
    // result does not depend on which thread took it.
    target.tile->clearRows(row_begin, row_end, background_);
    for (const v1::Fragment* fragment : target.fragments) {
      compositeFragment(*fragment, target.rect, *target.tile, row_begin, row_end);
    }
  }
}

}  // namespace metawall::pixels

// The compositor's hot path on the paper's wall (paper-3x3: 3 × 3 tiles, 10 renderers, one
// compositor per tile), one whole-wall frame per iteration: 7 level-0 renderers at s = 1 (the
// partitions of the fovea, each covering the fovea viewport), 2 at s = 2 and 1 at s = 3, the
// fovea centred, each outer level with the region of the level inside it stencilled out, as
// docs/ARCHITECTURE.md steps 5–7 produce them. Fragments are made by FragmentEncoder from synthetic
// viewport images, so their runs are what a real frame sends.
//
// Throughput is "bytes touched": fragment bytes read (8 per source pixel that lands on a tile)
// plus tile bytes read and written (16 per covered wall pixel per fragment) plus the clear (8 per
// tile pixel). In the same iterations memcpy copies that many bytes, with as many threads, and
// ratio_to_memcpy = composite bytes/s ÷ memcpy bytes/s (goal >= 0.6). memcpy itself touches
// twice the bytes it copies (read + write); ratio_touched = ratio_to_memcpy / 2 compares bytes
// touched with bytes touched. fps is whole-wall frames per second.
#include <benchmark/benchmark.h>

#include <algorithm>
#include <chrono>
#include <cstring>
#include <map>
#include <memory>
#include <thread>
#include <vector>

#include "metawall/pixels/composite.h"
#include "metawall/pixels/compositor.h"
#include "metawall/pixels/fragment_codec.h"
#include "metawall/pixels/image.h"

namespace {

using metawall::pixels::CompositeTarget;
using metawall::pixels::Compositor;
using metawall::pixels::FragmentEncoder;
using metawall::pixels::Kernel;
using metawall::pixels::kFarDepth;
using metawall::pixels::TileBuffer;
using metawall::pixels::ViewportImage;
using metawall::pixels::ViewportPlacement;
using metawall::wall::Rect;

uint32_t hash(uint32_t x) {
  x ^= x >> 16;
  x *= 0x7feb352dU;
  x ^= x >> 15;
  x *= 0x846ca68bU;
  x ^= x >> 16;
  return x;
}

struct RendererSetup {
  int level;
  ViewportPlacement placement;
  double coverage;  // share of the model's 16 × 16-pixel blocks this partition draws
};

// One whole-wall frame's inputs and outputs, built once per tile size.
struct WallScene {
  int w = 0, h = 0;
  std::vector<Rect> tile_rects;
  std::vector<metawall::v1::Fragment> fragments;  // [tile · 10 + renderer]
  std::vector<std::vector<const metawall::v1::Fragment*>> per_tile;
  std::vector<TileBuffer> tiles;
  std::vector<CompositeTarget> targets;
  double bytes_touched = 0;   // per frame
  double fragment_bytes = 0;  // run payload per frame, all tiles

  WallScene(int tile_w, int tile_h) : w(tile_w), h(tile_h) {
    const int W = 3 * w, H = 3 * h;
    for (int row = 0; row < 3; ++row) {
      for (int col = 0; col < 3; ++col) tile_rects.push_back({col * w, row * h, w, h});
    }
    // The pyramid centred on the wall's centre: fovea w × h, then 2w × 2h, then the whole wall.
    const ViewportPlacement l0{(W - w) / 2, (H - h) / 2, 1};
    const ViewportPlacement l1{(W - 2 * w) / 2, (H - 2 * h) / 2, 2};
    const ViewportPlacement l2{0, 0, 3};
    std::vector<RendererSetup> renderers;
    for (int i = 0; i < 7; ++i) renderers.push_back({0, l0, 0.7});
    for (int i = 0; i < 2; ++i) renderers.push_back({1, l1, 0.75});
    renderers.push_back({2, l2, 1.0});
    const Rect inner[] = {{}, {l0.x, l0.y, w, h}, {l1.x, l1.y, 2 * w, 2 * h}};

    fragments.resize(9 * renderers.size());
    FragmentEncoder encoder;
    ViewportImage image(w, h);
    for (size_t r = 0; r < renderers.size(); ++r) {
      const RendererSetup& rs = renderers[r];
      const int s = rs.placement.scale;
      image.clear();
      for (int j = 0; j < h; ++j) {
        for (int i = 0; i < w; ++i) {
          const int X = rs.placement.x + s * i, Y = rs.placement.y + s * j;
          const Rect fp{X, Y, s, s};
          const size_t k = static_cast<size_t>(j) * static_cast<size_t>(w) + static_cast<size_t>(i);
          if (rs.level > 0 &&
              inner[rs.level].contains(fp)) {  // stencilled: a finer level covers it
            continue;
          }
          // The model: an ellipse over 90% of the wall's width and height.
          const double ex = (X + 0.5 * s - 0.5 * W) / (0.45 * W);
          const double ey = (Y + 0.5 * s - 0.5 * H) / (0.45 * H);
          if (ex * ex + ey * ey > 1.0) continue;
          // Clusters: a partition draws a 16 × 16 block of its level's grid or not.
          const uint32_t block =
              hash(static_cast<uint32_t>(r * 1000003 + (j / 16) * 4099 + i / 16));
          if ((block & 0xFFFF) >= rs.coverage * 65536.0) continue;
          const uint32_t depth = (hash(static_cast<uint32_t>(k * 31 + r)) % 0x100000) +
                                 0x200000 * static_cast<uint32_t>(rs.level);
          image.set(i, j, hash(static_cast<uint32_t>(k)) | 0xFF000000u, depth);
        }
      }
      for (size_t t = 0; t < 9; ++t) {
        encoder.encode(image, rs.placement, {&tile_rects[t], 1},
                       fragments[t * renderers.size() + r]);
      }
    }

    per_tile.resize(9);
    tiles.reserve(9);
    for (size_t t = 0; t < 9; ++t) {
      tiles.emplace_back(w, h);
      for (size_t r = 0; r < renderers.size(); ++r) {
        per_tile[t].push_back(&fragments[t * renderers.size() + r]);
      }
      targets.push_back({tile_rects[t], &tiles[t], per_tile[t]});
    }
    countBytes();
  }

  void countBytes() {
    for (size_t t = 0; t < 9; ++t) {
      const Rect& tr = tile_rects[t];
      bytes_touched += 8.0 * tr.width * tr.height;  // clear
      for (const auto* f : per_tile[t]) {
        const int s = static_cast<int>(f->scale());
        for (const auto& run : f->runs()) {
          const int n = static_cast<int>(run.rgba().size() / 4);
          fragment_bytes += 8.0 * n;
          const int cx0 = f->viewport_x() + s * static_cast<int>(run.x());
          const int a = std::max(cx0, tr.x), b = std::min(cx0 + s * n, tr.right());
          const int ry = f->viewport_y() + s * static_cast<int>(run.y());
          const int r0 = std::max(ry, tr.y), r1 = std::min(ry + s, tr.bottom());
          if (a >= b || r0 >= r1) continue;
          const int src = (b - cx0 + s - 1) / s - (a - cx0) / s;
          bytes_touched += 8.0 * src + 16.0 * (b - a) * (r1 - r0);
        }
      }
    }
  }
};

WallScene& scene(int w, int h) {
  static std::map<std::pair<int, int>, std::unique_ptr<WallScene>> scenes;
  auto& s = scenes[{w, h}];
  if (!s) s = std::make_unique<WallScene>(w, h);
  return *s;
}

// memcpy of a frame's byte count with `threads` threads, over buffers allocated once and far
// larger than the caches (copied in chunks when the count is larger still).
class MemcpyBaseline {
 public:
  MemcpyBaseline(size_t bytes, int threads)
      : bytes_(bytes),
        threads_(threads),
        buffer_(std::min<size_t>(bytes, size_t{256} << 20) / static_cast<size_t>(threads)),
        src_(static_cast<size_t>(threads), std::vector<char>(buffer_, 1)),
        dst_(static_cast<size_t>(threads), std::vector<char>(buffer_, 2)) {}

  void run() {
    std::vector<std::thread> pool;
    for (int t = 1; t < threads_; ++t) pool.emplace_back([this, t] { copy(t); });
    copy(0);
    for (auto& th : pool) th.join();
  }

 private:
  void copy(int t) {
    std::vector<char>& dst = dst_[static_cast<size_t>(t)];
    const std::vector<char>& src = src_[static_cast<size_t>(t)];
    for (size_t left = bytes_ / static_cast<size_t>(threads_); left > 0;) {
      const size_t n = std::min(left, buffer_);
      std::memcpy(dst.data(), src.data(), n);
      benchmark::ClobberMemory();
      left -= n;
    }
  }

  size_t bytes_;
  int threads_;
  size_t buffer_;
  std::vector<std::vector<char>> src_, dst_;
};

double secondsSince(std::chrono::steady_clock::time_point t0) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
}

const std::pair<int, int> kSizes[] = {{1024, 768}, {1920, 1080}};

// Args: tile size index (0: 1024 × 768, 1: 1920 × 1080), threads, kernel. Each iteration
// composites one frame (timed: the benchmark's time) and then memcpys the frame's byte count
// (timed apart), so both see the same load on a shared machine and the memcpy also evicts the
// tiles and fragments from the caches, as a new frame from the network would.
void BM_CompositeWall(benchmark::State& state) {
  const auto [w, h] = kSizes[state.range(0)];
  const int threads = static_cast<int>(state.range(1));
  const auto kernel = static_cast<Kernel>(state.range(2));
  if (!metawall::pixels::setKernel(kernel)) {
    state.SkipWithError("kernel not supported on this CPU");
    return;
  }
  WallScene& s = scene(w, h);
  Compositor compositor({threads, 0});
  MemcpyBaseline baseline(static_cast<size_t>(s.bytes_touched), threads);
  const uint32_t background = metawall::pixels::packRgba(0, 0, 0);
  double composite_s = 0, memcpy_s = 0;
  double best_composite = 1e9, best_memcpy = 1e9;
  for (auto _ : state) {
    const auto t0 = std::chrono::steady_clock::now();
    compositor.compositeFrame(s.targets, background);
    benchmark::ClobberMemory();
    const double tc = secondsSince(t0);
    const auto t1 = std::chrono::steady_clock::now();
    baseline.run();
    const double tm = secondsSince(t1);
    state.SetIterationTime(tc);
    composite_s += tc;
    memcpy_s += tm;
    best_composite = std::min(best_composite, tc);
    best_memcpy = std::min(best_memcpy, tm);
  }
  metawall::pixels::setKernel(Kernel::kAuto);
  const double frames = static_cast<double>(state.iterations());
  state.SetBytesProcessed(static_cast<int64_t>(frames * s.bytes_touched));
  state.counters["fps"] = frames / composite_s;
  state.counters["MB_touched_per_frame"] = s.bytes_touched / 1e6;
  state.counters["MB_fragments_per_frame"] = s.fragment_bytes / 1e6;
  state.counters["touched_GBps"] = frames * s.bytes_touched / composite_s / 1e9;
  state.counters["memcpy_GBps"] = frames * s.bytes_touched / memcpy_s / 1e9;
  // Composite bytes/s ÷ memcpy bytes/s for the same byte count: mean over the run, and best
  // frame against best copy (the least disturbed by other load).
  state.counters["ratio_to_memcpy"] = memcpy_s / composite_s;
  state.counters["ratio_best"] = best_memcpy / best_composite;
  // memcpy touches each byte it copies twice (read + write): bytes touched against bytes touched.
  state.counters["ratio_touched"] = memcpy_s / composite_s / 2.0;
  state.SetLabel(metawall::pixels::kernelName(kernel));
}
BENCHMARK(BM_CompositeWall)
    ->ArgNames({"size", "threads", "kernel"})
    ->Args({0, 1, static_cast<int>(Kernel::kAuto)})
    ->Args({0, 2, static_cast<int>(Kernel::kAuto)})
    ->Args({1, 1, static_cast<int>(Kernel::kAuto)})
    ->Args({1, 2, static_cast<int>(Kernel::kAuto)})
    ->Args({0, 1, static_cast<int>(Kernel::kScalar)})
    ->Args({0, 1, static_cast<int>(Kernel::kSse41)})
    ->Args({0, 1, static_cast<int>(Kernel::kAvx2)})
    ->Unit(benchmark::kMillisecond)
    ->UseManualTime()
    ->MinTime(1.0);

// The memcpy baseline on its own: as many bytes as one 1024 × 768 (0) or 1920 × 1080 (1) frame
// touches.
void BM_MemcpyFrameBytes(benchmark::State& state) {
  const auto [w, h] = kSizes[state.range(0)];
  const size_t bytes = static_cast<size_t>(scene(w, h).bytes_touched);
  const size_t buffer = std::min<size_t>(bytes, size_t{256} << 20);
  std::vector<char> src(buffer, 1), dst(buffer, 2);
  for (auto _ : state) {
    for (size_t left = bytes; left > 0;) {
      const size_t n = std::min(left, buffer);
      std::memcpy(dst.data(), src.data(), n);
      benchmark::ClobberMemory();
      left -= n;
    }
  }
  state.SetBytesProcessed(static_cast<int64_t>(state.iterations() * bytes));
}
BENCHMARK(BM_MemcpyFrameBytes)->Arg(0)->Arg(1)->Unit(benchmark::kMillisecond)->UseRealTime();

// The renderer side: one level-0 viewport routed to the 9 tiles (one fragment per compositor).
void BM_EncodeViewport(benchmark::State& state) {
  const int w = 1024, h = 768;
  ViewportImage image(w, h);
  for (int j = 0; j < h; ++j) {
    for (int i = 0; i < w; ++i) {
      const uint32_t k = static_cast<uint32_t>(j * w + i);
      if ((hash((j / 16) * 4099 + i / 16) & 0xFFFF) < 0.7 * 65536) {
        image.set(i, j, hash(k), hash(k * 7) % kFarDepth);
      }
    }
  }
  std::vector<Rect> tiles;
  for (int row = 0; row < 3; ++row) {
    for (int col = 0; col < 3; ++col) tiles.push_back({col * w, row * h, w, h});
  }
  const ViewportPlacement placement{w, h, 1};
  FragmentEncoder encoder;
  std::vector<metawall::v1::Fragment> out(9);
  for (auto _ : state) {
    for (size_t t = 0; t < 9; ++t) encoder.encode(image, placement, {&tiles[t], 1}, out[t]);
    benchmark::DoNotOptimize(out.data());
  }
  state.SetBytesProcessed(static_cast<int64_t>(state.iterations()) * w * h * 8);
}
BENCHMARK(BM_EncodeViewport)->Unit(benchmark::kMillisecond)->UseRealTime();

}  // namespace

BENCHMARK_MAIN();

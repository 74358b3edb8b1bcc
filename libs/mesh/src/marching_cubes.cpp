#include "metawall/mesh/marching_cubes.h"

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <cstring>
#include <functional>
#include <limits>
#include <new>
#include <optional>
#include <string>
#include <vector>

#include <fmt/format.h>
#include <glm/geometric.hpp>

#include "marching_cubes_tables.h"
#include "metawall/core/parallel_for.h"

namespace metawall::mesh {
namespace {

using core::Error;
using core::Result;

// Vertex ids of a slab are local; ids with this bit are vertices of the first plane of the next
// slab, numbered in that slab's order (see Slab).
constexpr uint32_t kForeign = 0x80000000u;
// No vertex is placed closer than this fraction of a voxel to a grid point, so two crossings of
// edges that meet at a sample equal to iso stay apart and their triangles keep a non-zero area.
constexpr float kEdgeEps = 1.0f / 512.0f;
// Rows of masks are read 8 bytes at a time, up to 8 bytes past the last sample.
constexpr size_t kMaskPad = 16;

uint64_t load8(const uint8_t* p) {
  uint64_t v;
  std::memcpy(&v, p, 8);
  return v;
}

float edgeT(float a, float b, float iso) {
  const float t = (iso - a) / (b - a);
  // Written so that a NaN t (from a non-finite sample) lands on kEdgeEps too.
  return t > kEdgeEps ? (t < 1.0f - kEdgeEps ? t : 1.0f - kEdgeEps) : kEdgeEps;
}

// The output of one slab of cell layers [z0, z1).
//
// Vertex order is canonical, the same for every split into slabs: plane by plane, first the
// crossings of x- and y-edges in plane z (rows y, then x, the x-edge before the y-edge), then the
// crossings of the z-edges between planes z and z+1 (rows y, then x). A slab owns the vertices of
// planes z0 … z1-1 and of their z-edges, and the last slab also those of the last plane. The
// crossings of plane z1 belong to the next slab, where they come first in the same order, so the
// slab refers to them as kForeign | (their index in that order) and assembly maps them to the next
// slab's first ids.
// Append-only storage in fixed blocks: growing never copies what is already stored (a slab's
// output reaches hundreds of MB, and doubling a std::vector would move it again and again).
template <class T>
class BlockVector {
 public:
  static constexpr size_t kBlock = size_t{1} << 18;
  void push_back(const T& v) {
    if (blocks_.empty() || blocks_.back().size() == kBlock) {
      blocks_.emplace_back();
      blocks_.back().reserve(kBlock);
    }
    blocks_.back().push_back(v);
    ++size_;
  }
  size_t size() const { return size_; }
  const std::vector<std::vector<T>>& blocks() const { return blocks_; }
  void clear() {
    std::vector<std::vector<T>>().swap(blocks_);
    size_ = 0;
  }

 private:
  std::vector<std::vector<T>> blocks_;
  size_t size_ = 0;
};

struct Slab {
  int z0 = 0;
  int z1 = 0;
  BlockVector<glm::vec3> positions;
  BlockVector<uint32_t> indices;
};

class SlabExtractor {
 public:
  SlabExtractor(const ScalarField& field, float iso)
      : field_(field),
        iso_(iso),
        nx_(field.dims().x),
        ny_(field.dims().y),
        nz_(field.dims().z),
        spacing_(field.spacing()),
        origin_(-0.5f * glm::vec3(field.dims() - 1) * field.spacing()) {
    const size_t n = static_cast<size_t>(nx_) * static_cast<size_t>(ny_);
    for (int i = 0; i < 2; ++i) {
      samples_[i].resize(n);
      masks_[i].assign(n + kMaskPad, 0);
      xid_[i].resize(n);
      yid_[i].resize(n);
    }
    zid_.resize(n);
  }

  // Extracts the slab's layers; stops before the next layer once `stop` is set. `on_layer`, if
  // set, is called after each layer.
  void run(Slab& slab, std::atomic<uint64_t>& layers_done, const std::atomic<bool>& stop,
           const std::function<void()>& on_layer) {
    uint32_t foreign = 0;
    int cur = 0;
    sample(slab.z0, cur);
    planeVertices(slab.z0, cur, false, slab, foreign);
    for (int z = slab.z0; z < slab.z1; ++z) {
      if (stop.load(std::memory_order_relaxed)) return;
      const int nxt = 1 - cur;
      sample(z + 1, nxt);
      zVertices(z, cur, nxt, slab);
      const bool last_plane_foreign = z + 1 == slab.z1 && slab.z1 != nz_ - 1;
      planeVertices(z + 1, nxt, last_plane_foreign, slab, foreign);
      cells(cur, nxt, slab);
      cur = nxt;
      layers_done.fetch_add(1, std::memory_order_relaxed);
      if (on_layer) on_layer();
    }
  }

 private:
  void sample(int z, int buf) {
    std::vector<float>& s = samples_[buf];
    field_.sampleSlice(z, s);
    uint8_t* m = masks_[buf].data();
    const float iso = iso_;
    const size_t n = s.size();
    for (size_t i = 0; i < n; ++i) m[i] = s[i] >= iso ? 1 : 0;
  }

  uint32_t emit(Slab& slab, glm::vec3 grid_pos) {
    slab.positions.push_back(grid_pos * spacing_ + origin_);
    return static_cast<uint32_t>(slab.positions.size() - 1);
  }

  // Crossings of the x- and y-edges of plane z.
  void planeVertices(int z, int buf, bool foreign, Slab& slab, uint32_t& foreign_count) {
    const float* s = samples_[buf].data();
    const uint8_t* m = masks_[buf].data();
    uint32_t* xid = xid_[buf].data();
    uint32_t* yid = yid_[buf].data();
    const float fz = static_cast<float>(z);
    for (int y = 0; y < ny_; ++y) {
      const size_t row = static_cast<size_t>(y) * static_cast<size_t>(nx_);
      const uint8_t* r = m + row;
      const bool has_next_row = y + 1 < ny_;
      const uint8_t* rn = r + nx_;
      const float fy = static_cast<float>(y);
      auto doY = [&](int x) {
        const size_t i = row + static_cast<size_t>(x);
        if (!has_next_row || r[x] == rn[x]) return;
        yid[i] = foreign
                     ? kForeign | foreign_count++
                     : emit(slab, {static_cast<float>(x),
                                   fy + edgeT(s[i], s[i + static_cast<size_t>(nx_)], iso_), fz});
      };
      int x = 0;
      while (x < nx_ - 1) {
        if (x + 9 <= nx_) {
          const uint64_t w = load8(r + x);
          if (w == load8(r + x + 1) && (!has_next_row || w == load8(rn + x))) {
            x += 8;
            continue;
          }
        }
        const size_t i = row + static_cast<size_t>(x);
        if (r[x] != r[x + 1]) {
          xid[i] = foreign
                       ? kForeign | foreign_count++
                       : emit(slab, {static_cast<float>(x) + edgeT(s[i], s[i + 1], iso_), fy, fz});
        }
        doY(x);
        ++x;
      }
      doY(nx_ - 1);
    }
  }

  // Crossings of the z-edges between plane z (buffer a) and z+1 (buffer b).
  void zVertices(int z, int a, int b, Slab& slab) {
    const float* sa = samples_[a].data();
    const float* sb = samples_[b].data();
    const uint8_t* ma = masks_[a].data();
    const uint8_t* mb = masks_[b].data();
    const float fz = static_cast<float>(z);
    for (int y = 0; y < ny_; ++y) {
      const size_t row = static_cast<size_t>(y) * static_cast<size_t>(nx_);
      int x = 0;
      while (x < nx_) {
        const size_t i = row + static_cast<size_t>(x);
        if (x + 8 <= nx_ && load8(ma + i) == load8(mb + i)) {
          x += 8;
          continue;
        }
        if (ma[i] != mb[i]) {
          zid_[i] = emit(
              slab, {static_cast<float>(x), static_cast<float>(y), fz + edgeT(sa[i], sb[i], iso_)});
        }
        ++x;
      }
    }
  }

  // Triangles of the cells between plane buffers a (z) and b (z+1), rows y, then x.
  void cells(int a, int b, Slab& slab) {
    const size_t nx = static_cast<size_t>(nx_);
    const uint32_t* xa = xid_[a].data();
    const uint32_t* ya = yid_[a].data();
    const uint32_t* xb = xid_[b].data();
    const uint32_t* yb = yid_[b].data();
    const uint32_t* zi = zid_.data();
    for (int y = 0; y + 1 < ny_; ++y) {
      const size_t row = static_cast<size_t>(y) * nx;
      const uint8_t* r0 = masks_[a].data() + row;  // (x, y, z)
      const uint8_t* r1 = r0 + nx;                 // (x, y+1, z)
      const uint8_t* r2 = masks_[b].data() + row;  // (x, y, z+1)
      const uint8_t* r3 = r2 + nx;                 // (x, y+1, z+1)
      int x = 0;
      while (x < nx_ - 1) {
        if (x + 9 <= nx_) {
          // Eight cells whose 4 × 9 corners are all equal have no surface.
          const uint64_t w = load8(r0 + x);
          if (w == load8(r0 + x + 1) && w == load8(r1 + x) && w == load8(r1 + x + 1) &&
              w == load8(r2 + x) && w == load8(r2 + x + 1) && w == load8(r3 + x) &&
              w == load8(r3 + x + 1)) {
            x += 8;
            continue;
          }
        }
        const unsigned cube =
            static_cast<unsigned>(r0[x]) | static_cast<unsigned>(r0[x + 1]) << 1 |
            static_cast<unsigned>(r1[x + 1]) << 2 | static_cast<unsigned>(r1[x]) << 3 |
            static_cast<unsigned>(r2[x]) << 4 | static_cast<unsigned>(r2[x + 1]) << 5 |
            static_cast<unsigned>(r3[x + 1]) << 6 | static_cast<unsigned>(r3[x]) << 7;
        if (cube != 0 && cube != 255) {
          const size_t i = row + static_cast<size_t>(x);
          const uint32_t ids[12] = {xa[i], ya[i + 1], xa[i + nx],     ya[i],
                                    xb[i], yb[i + 1], xb[i + nx],     yb[i],
                                    zi[i], zi[i + 1], zi[i + nx + 1], zi[i + nx]};
          const int8_t* tri = detail::kTriangleTable[cube];
          for (int k = 0; tri[k] >= 0; ++k) slab.indices.push_back(ids[tri[k]]);
        }
        ++x;
      }
    }
  }

  const ScalarField& field_;
  const float iso_;
  const int nx_, ny_, nz_;
  const glm::vec3 spacing_;
  const glm::vec3 origin_;
  std::vector<float> samples_[2];
  std::vector<uint8_t> masks_[2];
  std::vector<uint32_t> xid_[2];
  std::vector<uint32_t> yid_[2];
  std::vector<uint32_t> zid_;
};

// The smallest and largest sample, for the message of an empty surface.
std::pair<float, float> fieldRange(const ScalarField& field) {
  const glm::ivec3 d = field.dims();
  std::vector<float> s(static_cast<size_t>(d.x) * static_cast<size_t>(d.y));
  float lo = std::numeric_limits<float>::infinity(), hi = -lo;
  for (int z = 0; z < d.z; ++z) {
    field.sampleSlice(z, s);
    for (float v : s) {
      lo = std::min(lo, v);
      hi = std::max(hi, v);
    }
  }
  return {lo, hi};
}

}  // namespace

Result<TriangleMesh> extractIsosurface(const ScalarField& field, float iso, unsigned threads,
                                       ProgressFn progress) {
  const glm::ivec3 d = field.dims();
  if (d.x < 2 || d.y < 2 || d.z < 2) {
    return Error(fmt::format(
        "marching cubes needs at least 2 samples per axis, the field has {}x{}x{}", d.x, d.y, d.z));
  }
  if (!std::isfinite(iso)) return Error(fmt::format("iso value {} is not a finite number", iso));
  const glm::vec3 sp = field.spacing();
  if (!(sp.x > 0.0f && sp.y > 0.0f && sp.z > 0.0f)) {
    return Error(fmt::format("spacing {},{},{} must be positive", sp.x, sp.y, sp.z));
  }
  if (threads == 0) threads = core::hardwareThreads();
  const int layers = d.z - 1;
  // Several slabs per thread balance fields whose cost varies along z; each extra slab costs one
  // more sampled plane.
  const int slab_count = threads == 1 ? 1 : std::min<int>(layers, static_cast<int>(threads) * 4);
  threads = std::min<unsigned>(threads, static_cast<unsigned>(slab_count));
  std::vector<Slab> slabs(static_cast<size_t>(slab_count));
  for (int s = 0; s < slab_count; ++s) {
    slabs[static_cast<size_t>(s)].z0 =
        static_cast<int>(static_cast<int64_t>(layers) * s / slab_count);
    slabs[static_cast<size_t>(s)].z1 =
        static_cast<int>(static_cast<int64_t>(layers) * (s + 1) / slab_count);
  }

  std::atomic<uint64_t> layers_done{0};
  std::atomic<bool> stop{false};
  // Progress comes from worker 0, the calling thread, between its layers (at most every 100 ms).
  const auto progress_step = std::chrono::milliseconds(100);
  auto next_report = std::chrono::steady_clock::now() + progress_step;
  std::function<void()> report;
  if (progress) {
    report = [&] {
      const auto now = std::chrono::steady_clock::now();
      if (now < next_report) return;
      next_report = now + progress_step;
      progress(0.95 * static_cast<double>(layers_done.load()) / layers);
    };
  }
  const std::function<void()> no_report;
  // One extractor per thread, made by the thread on its first slab. An exception in a thread
  // (std::bad_alloc) also stops the slabs already running, between layers; parallelFor hands it
  // to this thread once all have joined.
  std::vector<std::optional<SlabExtractor>> extractors(threads);
  try {
    core::parallelFor(slabs.size(), threads, [&](size_t s, unsigned worker) {
      try {
        if (!extractors[worker]) extractors[worker].emplace(field, iso);
        extractors[worker]->run(slabs[s], layers_done, stop, worker == 0 ? report : no_report);
      } catch (...) {
        stop = true;
        throw;
      }
    });
  } catch (const std::bad_alloc&) {
    return Error("marching cubes: out of memory");
  }
  extractors.clear();

  // Assemble: slab s's ids start at base[s]; foreign ids point at the start of slab s+1.
  std::vector<uint64_t> base(slabs.size() + 1, 0);
  uint64_t index_count = 0;
  for (size_t s = 0; s < slabs.size(); ++s) {
    base[s + 1] = base[s] + slabs[s].positions.size();
    index_count += slabs[s].indices.size();
  }
  if (base.back() >= kForeign) {
    return Error(fmt::format("the surface has {} vertices, more than 2^31", base.back()));
  }
  TriangleMesh mesh;
  try {
    mesh.positions.resize(base.back());
    mesh.indices.resize(index_count);
  } catch (const std::bad_alloc&) {
    return Error("marching cubes: out of memory");
  }
  // Each slab copies its part into place; slabs are independent, so the copy runs on the pool.
  std::vector<uint64_t> index_base(slabs.size() + 1, 0);
  for (size_t s = 0; s < slabs.size(); ++s)
    index_base[s + 1] = index_base[s] + slabs[s].indices.size();
  auto assemble = [&](size_t s) {
    Slab& slab = slabs[s];
    glm::vec3* pos = mesh.positions.data() + base[s];
    for (const auto& block : slab.positions.blocks())
      pos = std::copy(block.begin(), block.end(), pos);
    const uint32_t own = static_cast<uint32_t>(base[s]);
    const uint32_t next = static_cast<uint32_t>(base[std::min(s + 1, slabs.size())]);
    uint32_t* out = mesh.indices.data() + index_base[s];
    for (const auto& block : slab.indices.blocks()) {
      for (uint32_t v : block) *out++ = (v & kForeign) ? next + (v & ~kForeign) : own + v;
    }
    slab.positions.clear();
    slab.indices.clear();
  };
  core::parallelFor(slabs.size(), threads, assemble);

  // Drop zero-area triangles, then any vertex that only they used.
  size_t kept = 0;
  for (size_t t = 0; t < mesh.indices.size(); t += 3) {
    const uint32_t a = mesh.indices[t], b = mesh.indices[t + 1], c = mesh.indices[t + 2];
    const glm::vec3 cr =
        glm::cross(mesh.positions[b] - mesh.positions[a], mesh.positions[c] - mesh.positions[a]);
    if (cr.x == 0.0f && cr.y == 0.0f && cr.z == 0.0f) continue;
    mesh.indices[kept++] = a;
    mesh.indices[kept++] = b;
    mesh.indices[kept++] = c;
  }
  if (kept != mesh.indices.size()) {
    mesh.indices.resize(kept);
    std::vector<uint32_t> remap(mesh.positions.size(), UINT32_MAX);
    uint32_t used = 0;
    for (uint32_t& v : mesh.indices) {
      if (remap[v] == UINT32_MAX) remap[v] = used++;
    }
    // Keep the surviving vertices in their original order (remap by first use would reorder).
    used = 0;
    for (size_t v = 0; v < remap.size(); ++v) {
      if (remap[v] != UINT32_MAX) {
        remap[v] = used;
        mesh.positions[used++] = mesh.positions[v];
      }
    }
    mesh.positions.resize(used);
    for (uint32_t& v : mesh.indices) v = remap[v];
  }

  if (mesh.indices.empty()) {
    const auto [lo, hi] = fieldRange(field);
    return Error(fmt::format("iso value {} yields no surface (field range [{}, {}])", iso, lo, hi));
  }
  if (progress) progress(1.0);
  return mesh;
}

}  // namespace metawall::mesh

// Render benchmark (make bench): one renderer of each level of the paper-3x3 wall's pyramid
// (tiles 1024 x 768, levels at scales 1, 2, 3, renderers 7 / 2 / 1) drawing its partition of a
// synthetic skeleton on this machine's GL (llvmpipe in CI), gaze at the centre. For each level:
// triangles per second, frame time and the cluster cull ratio of the culled render, each against
// drawing the same partition unculled in the same run, and the readback and fragment-encode time
// per frame. Prints one line per figure and writes JSON (argv[1], default
// out/bench/render_bench.json).
//   METAWALL_BENCH_RENDER_TRIANGLES (default 1,500,000), METAWALL_BENCH_RENDER_FRAMES (default 5)
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <string>
#include <vector>

#include <fmt/format.h>
#include <glm/gtc/matrix_transform.hpp>

#include "metawall/mesh/partition_file.h"
#include "metawall/mesh/partitioner.h"
#include "metawall/mesh/simplify.h"
#include "metawall/mesh/synthetic.h"
#include "metawall/pixels/fragment_codec.h"
#include "metawall/render/gl_context.h"
#include "metawall/render/partition_renderer.h"
#include "metawall/wall/frustum.h"
#include "metawall/wall/pyramid.h"

namespace {

using namespace metawall;

[[noreturn]] void die(const std::string& what) {
  std::fprintf(stderr, "render_bench: %s\n", what.c_str());
  std::exit(1);
}

uint64_t envOr(const char* name, uint64_t fallback) {
  const char* v = std::getenv(name);
  return v ? std::strtoull(v, nullptr, 10) : fallback;
}

double median(std::vector<double> v) {
  std::sort(v.begin(), v.end());
  return v.empty() ? 0 : v[v.size() / 2];
}

struct Measured {
  double render_ms = 0, readback_ms = 0, encode_ms = 0;
  uint64_t triangles = 0, clusters_drawn = 0, clusters_total = 0;
};

// Median over `frames` renders of `request` (one warm-up first), and the encode of the readback
// into one fragment per tile (the paper-3x3 wall has a compositor per tile).
Measured measure(render::PartitionRenderer& renderer, const render::ViewRequest& request,
                 const wall::WallGeometry& geometry, int frames) {
  pixels::ViewportImage image;
  pixels::FragmentEncoder encoder;
  v1::Fragment fragment;
  std::vector<double> render_ms, readback_ms, encode_ms;
  Measured m;
  for (int f = -1; f < frames; ++f) {
    auto stats = renderer.render(request, image);
    if (!stats) die(stats.error().message());
    const auto start = std::chrono::steady_clock::now();
    for (int row = 0; row < geometry.rows; ++row) {
      for (int col = 0; col < geometry.columns; ++col) {
        const wall::Rect tile = geometry.tileRect(col, row);
        encoder.encode(image, request.placement, std::span(&tile, 1), fragment);
      }
    }
    const double enc =
        std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - start).count();
    if (f < 0) continue;
    render_ms.push_back(stats->render_ms);
    readback_ms.push_back(stats->readback_ms);
    encode_ms.push_back(enc);
    m.triangles = stats->triangles_drawn;
    m.clusters_drawn = stats->clusters_drawn;
    m.clusters_total = stats->clusters_total;
  }
  m.render_ms = median(render_ms);
  m.readback_ms = median(readback_ms);
  m.encode_ms = median(encode_ms);
  return m;
}

}  // namespace

int main(int argc, char** argv) {
  const std::string json_path = argc > 1 ? argv[1] : "out/bench/render_bench.json";
  const uint64_t triangles = envOr("METAWALL_BENCH_RENDER_TRIANGLES", 1'500'000);
  const int frames = static_cast<int>(envOr("METAWALL_BENCH_RENDER_FRAMES", 5));

  // The paper's wall and its pyramid (deploy/walls/paper-3x3.textproto).
  const wall::WallGeometry geometry{3, 3, 1024, 768, 0, 0, 2.6, 1.95, 2.0};
  const std::vector<int> scales = wall::defaultScales(geometry);
  const std::vector<wall::Viewport> viewports = wall::layoutPyramid(geometry, scales, 0.5, 0.5);
  const double fractions[] = {1.0, 0.20, 0.11};
  const uint32_t renderers[] = {7, 2, 1};
  constexpr int kBand = 4;
  constexpr uint32_t kClusterSize = 128;

  auto context = render::GlContext::create({});
  if (!context) die(context.error().message());
  fmt::print("GL: {}\n", (*context)->description());

  const auto t0 = std::chrono::steady_clock::now();
  auto made = mesh::makeSynthetic("skeleton", triangles, 2);
  if (!made) die(made.error().message());
  mesh::TriangleMesh full = std::move(*made);
  mesh::computeVertexNormals(full);
  fmt::print("skeleton: {} triangles ({:.1f} s to make)\n", full.triangleCount(),
             std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count());

  // The model as the hypervolume control places it: centred, bounding sphere 0.8 of the wall's
  // height across, on the wall plane, turned 30 degrees.
  const mesh::Bounds b = mesh::computeBounds(full);
  const glm::dvec3 lo(b.min), hi(b.max), centre = 0.5 * (lo + hi);
  const double radius = 0.5 * glm::length(hi - lo);
  const double k = 0.4 * geometry.height_m / radius;
  glm::dmat4 mv = glm::translate(glm::dmat4(1.0), glm::dvec3(0, 0, -geometry.viewer_distance_m));
  mv = glm::scale(mv, glm::dvec3(k));
  mv = glm::rotate(mv, glm::radians(30.0), glm::dvec3(0, 1, 0));
  mv = glm::rotate(mv, glm::radians(-90.0), glm::dvec3(1, 0, 0));
  mv = glm::translate(mv, -centre);
  const double near_plane = geometry.viewer_distance_m - 1.01 * radius * k;
  const double far_plane = geometry.viewer_distance_m + 1.01 * radius * k;

  const std::filesystem::path dir =
      std::filesystem::temp_directory_path() / fmt::format("metawall-render-bench-{}", getpid());
  std::filesystem::create_directories(dir);

  std::string json = "{\"levels\": [";
  for (size_t level = 0; level < viewports.size() && level < 3; ++level) {
    // The level's LOD, dealt over its renderers; renderer 0 of the level is measured.
    mesh::TriangleMesh lod_storage;
    const mesh::TriangleMesh* lod = &full;
    if (fractions[level] < 1.0) {
      auto simplified = mesh::simplifyTo(
          full, static_cast<uint64_t>(fractions[level] * double(full.triangleCount())),
          mesh::Simplifier::kMeshoptimizer);
      if (!simplified) die(simplified.error().message());
      lod_storage = std::move(*simplified);
      lod = &lod_storage;
    }
    auto parts = mesh::dealPartitions(*lod, renderers[level], kClusterSize);
    if (!parts) die(parts.error().message());
    mesh::PartitionInfo info;
    info.level = static_cast<uint32_t>(level);
    info.renderers_in_level = renderers[level];
    info.level_triangles = lod->triangleCount();
    const std::string path = (dir / fmt::format("level{}.mwpart", level)).string();
    if (auto s = mesh::writePartitionFile(path, (*parts)[0], info); !s) die(s.error().message());
    parts->clear();
    auto file = mesh::PartitionFile::open(path);
    if (!file) die(file.error().message());
    auto renderer = render::PartitionRenderer::create(**context, *file);
    if (!renderer) die(renderer.error().message());

    const wall::Viewport& vp = viewports[level];
    render::ViewRequest request;
    request.width = geometry.tile_width_px;
    request.height = geometry.tile_height_px;
    request.placement = {vp.rect.x, vp.rect.y, vp.scale};
    request.frustum = wall::subFrustum(geometry, vp.rect, near_plane, far_plane);
    request.model_view = mv;
    if (level > 0) {
      request.higher_level_px = viewports[level - 1].rect;
      request.higher_scale = viewports[level - 1].scale;
      request.border_band_px = kBand;
    }
    if (level + 1 < viewports.size()) request.own_border_band_px = kBand;

    render::ViewRequest unculled_request = request;
    unculled_request.cull = false;
    const Measured unculled = measure(**renderer, unculled_request, geometry, frames);
    const Measured culled = measure(**renderer, request, geometry, frames);
    // The same renderer with the model out of its viewport (moved a wall's width aside): what a
    // renderer whose share lies outside its viewport pays per frame.
    render::ViewRequest empty_request = request;
    empty_request.model_view =
        glm::translate(glm::dmat4(1.0), glm::dvec3(2 * geometry.width_m, 0, 0)) * mv;
    const Measured empty = measure(**renderer, empty_request, geometry, frames);
    const double unculled_tps = double(unculled.triangles) / (unculled.render_ms / 1000);
    const double culled_tps = double(culled.triangles) / (culled.render_ms / 1000);
    const double cull_ratio = double(culled.clusters_drawn) / double(culled.clusters_total);
    fmt::print(
        "level {} (scale {}, {} of {} renderers, {} triangles in the partition):\n"
        "  unculled: {:7.1f} ms/frame, {:6.2f} M triangles/s ({} submitted)\n"
        "  culled:   {:7.1f} ms/frame, {:6.2f} M triangles/s ({} submitted), {:.1f}% of clusters "
        "drawn; frame time {:.2f}x of unculled, {:.2f}x faster\n"
        "  readback {:.2f} ms/frame, encode into 9 tile fragments {:.2f} ms/frame "
        "({:.2f}x and {:.2f}x of the culled render)\n",
        level, vp.scale, 1, renderers[level], (*renderer)->triangleCount(), unculled.render_ms,
        unculled_tps / 1e6, unculled.triangles, culled.render_ms, culled_tps / 1e6,
        culled.triangles, 100 * cull_ratio, culled.render_ms / unculled.render_ms,
        unculled.render_ms / culled.render_ms, culled.readback_ms, culled.encode_ms,
        culled.readback_ms / culled.render_ms, culled.encode_ms / culled.render_ms);
    fmt::print(
        "  nothing in view: {:.2f} ms/frame render and readback, encode {:.2f} ms/frame "
        "({:.3f}x of the culled render)\n",
        empty.render_ms + empty.readback_ms, empty.encode_ms,
        (empty.render_ms + empty.readback_ms) / culled.render_ms);
    json += fmt::format(
        "{}{{\"level\": {}, \"scale\": {}, \"partition_triangles\": {}, "
        "\"unculled_ms\": {:.3f}, \"unculled_triangles_per_s\": {:.0f}, "
        "\"culled_ms\": {:.3f}, \"culled_triangles_per_s\": {:.0f}, \"cluster_ratio\": {:.4f}, "
        "\"speedup\": {:.3f}, \"readback_ms\": {:.3f}, \"encode_ms\": {:.3f}, "
        "\"empty_ms\": {:.3f}}}",
        level ? ", " : "", level, vp.scale, (*renderer)->triangleCount(), unculled.render_ms,
        unculled_tps, culled.render_ms, culled_tps, cull_ratio,
        unculled.render_ms / culled.render_ms, culled.readback_ms, culled.encode_ms,
        empty.render_ms + empty.readback_ms);
  }
  json += fmt::format("], \"gl\": \"{}\"}}\n", (*context)->description());
  std::filesystem::remove_all(dir);
  std::filesystem::create_directories(std::filesystem::path(json_path).parent_path());
  std::ofstream(json_path) << json;
  return 0;
}

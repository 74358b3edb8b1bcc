// Shared set-up of the render tests: one GL context for the whole binary (llvmpipe here), small
// synthetic meshes dealt into real partition files, a test wall with its views, and image
// comparison and compositing through libs/pixels (the compositor's own code).
#pragma once

#include <gtest/gtest.h>

#include <cmath>
#include <map>
#include <memory>
#include <span>
#include <string>
#include <vector>

#include <glm/gtc/matrix_transform.hpp>

#include "metawall/mesh/partition_file.h"
#include "metawall/mesh/partitioner.h"
#include "metawall/mesh/synthetic.h"
#include "metawall/mesh/triangle_mesh.h"
#include "metawall/pixels/composite.h"
#include "metawall/pixels/fragment_codec.h"
#include "metawall/pixels/image.h"
#include "metawall/render/gl_context.h"
#include "metawall/render/partition_renderer.h"
#include "metawall/wall/frustum.h"
#include "metawall/wall/geometry.h"
#include "temp_dir.h"

namespace metawall::render::testing {

// The context every test of the binary shares (made on first use, on the test thread). A context
// that cannot be made fails the test that asked.
inline GlContext* sharedContext() {
  static std::unique_ptr<GlContext> context;
  static std::string error;
  if (!context && error.empty()) {
    auto made = GlContext::create({});
    if (made) {
      context = std::move(*made);
    } else {
      error = made.error().message();
    }
  }
  if (!context) ADD_FAILURE() << "no GL context: " << error;
  return context.get();
}

// A synthetic data set with vertex normals, cached per (name, triangles).
inline const mesh::TriangleMesh& syntheticMesh(const std::string& name, uint64_t triangles) {
  static std::map<std::pair<std::string, uint64_t>, mesh::TriangleMesh> cache;
  auto key = std::pair{name, triangles};
  auto it = cache.find(key);
  if (it == cache.end()) {
    auto made = mesh::makeSynthetic(name, triangles, 2);
    EXPECT_TRUE(made.ok()) << made.error().message();
    mesh::TriangleMesh m = made ? std::move(*made) : mesh::TriangleMesh{};
    mesh::computeVertexNormals(m);
    it = cache.emplace(key, std::move(m)).first;
  }
  return it->second;
}

inline constexpr uint64_t kTestFingerprint = 0x6d6574617761ll;

// Deals `lod` over `renderers` with `cluster_size` and writes partition files dir/p<r>.mwpart
// (info: kTestFingerprint, `level`, renderer ids first_id + r). Returns the paths.
inline std::vector<std::string> writePartitions(const metawall::testing::TempDir& dir,
                                                const mesh::TriangleMesh& lod, uint32_t renderers,
                                                uint32_t cluster_size, uint32_t level = 0,
                                                uint32_t first_id = 0,
                                                const std::string& prefix = "p") {
  std::vector<std::string> paths;
  auto parts = mesh::dealPartitions(lod, renderers, cluster_size);
  EXPECT_TRUE(parts.ok()) << parts.error().message();
  if (!parts) return paths;
  for (uint32_t r = 0; r < renderers; ++r) {
    mesh::PartitionInfo info;
    info.wall_fingerprint = kTestFingerprint;
    info.layout = mesh::kLayoutFoveated;
    info.level = level;
    info.renderer_id = first_id + r;
    info.renderers_in_level = renderers;
    info.level_triangles = lod.triangleCount();
    const std::string path = dir.file(prefix + std::to_string(first_id + r) + ".mwpart");
    auto s = mesh::writePartitionFile(path, (*parts)[r], info);
    EXPECT_TRUE(s.ok()) << s.error().message();
    paths.push_back(path);
  }
  return paths;
}

// A wall of 3 x 3 tiles of 192 x 144 pixels, 1.2 m x 0.9 m, seen from 1.5 m, and the model
// placed on it as the hypervolume control would: centred, turned, its bounding sphere 0.8 of
// the wall's height across.
struct TestWall {
  wall::WallGeometry geometry{3, 3, 192, 144, 0, 0, 1.2, 0.9, 1.5};
  glm::dmat4 model_view{1.0};
  double near_plane = 0, far_plane = 0;

  explicit TestWall(const mesh::TriangleMesh& m, double yaw_deg = 30.0, double zoom = 1.0) {
    const mesh::Bounds b = mesh::computeBounds(m);
    const glm::dvec3 lo(b.min), hi(b.max);
    const glm::dvec3 centre = 0.5 * (lo + hi);
    const double radius = std::max(0.5 * glm::length(hi - lo), 1e-6);
    const double k = 0.4 * geometry.height_m * zoom / radius;
    glm::dmat4 mv(1.0);
    mv = glm::translate(mv, glm::dvec3(0, 0, -geometry.viewer_distance_m));
    mv = glm::scale(mv, glm::dvec3(k));
    mv = glm::rotate(mv, glm::radians(yaw_deg), glm::dvec3(0, 1, 0));
    mv = glm::rotate(mv, glm::radians(-90.0), glm::dvec3(1, 0, 0));  // z up -> y up
    mv = glm::translate(mv, -centre);
    model_view = mv;
    const double r = radius * k * 1.01;
    near_plane = std::max(geometry.viewer_distance_m - r, (geometry.viewer_distance_m + r) / 1000);
    far_plane = geometry.viewer_distance_m + r;
  }

  int tileW() const { return geometry.tile_width_px; }
  int tileH() const { return geometry.tile_height_px; }

  // The request for the viewport of scale `scale` with origin (x, y) (wall pixels), one tile's
  // pixels.
  ViewRequest request(int x, int y, int scale) const {
    ViewRequest r;
    r.width = tileW();
    r.height = tileH();
    r.placement = {x, y, scale};
    r.frustum = wall::subFrustum(geometry, rect(x, y, scale), near_plane, far_plane);
    r.model_view = model_view;
    return r;
  }
  wall::Rect rect(int x, int y, int scale) const {
    return {x, y, tileW() * scale, tileH() * scale};
  }
  // The whole wall at scale 3 (the last level of the 3x3 wall).
  ViewRequest wholeWall() const { return request(0, 0, 3); }
};

// A renderer of the partition at `path` in the shared context; nullptr when there is no context,
// or (with a failed expectation) when the file or the renderer cannot be made.
inline std::unique_ptr<PartitionRenderer> makeRenderer(const std::string& path) {
  GlContext* context = sharedContext();
  if (context == nullptr) return nullptr;
  auto file = mesh::PartitionFile::open(path);
  EXPECT_TRUE(file.ok()) << file.error().message();
  if (!file) return nullptr;
  auto renderer = PartitionRenderer::create(*context, *file);
  EXPECT_TRUE(renderer.ok()) << renderer.error().message();
  return renderer ? std::move(*renderer) : nullptr;
}

// Opens `path` and renders `request` with a renderer made in the shared context.
inline RenderStats renderFile(const std::string& path, const ViewRequest& request,
                              pixels::ViewportImage& out) {
  auto renderer = makeRenderer(path);
  if (renderer == nullptr) return {};
  auto stats = renderer->render(request, out);
  EXPECT_TRUE(stats.ok()) << stats.error().message();
  return stats ? *stats : RenderStats{};
}

// Depth-composites viewport images (each at its placement) into one tile covering `tile_px`
// on the wall, as a compositor does: FragmentEncoder then compositeFragment, in the given order.
inline pixels::TileBuffer compositeImages(std::span<const pixels::ViewportImage> images,
                                          std::span<const pixels::ViewportPlacement> placements,
                                          const wall::Rect& tile_px) {
  pixels::TileBuffer tile(tile_px.width, tile_px.height);
  tile.clear(0);
  pixels::FragmentEncoder encoder;
  v1::Fragment fragment;
  for (size_t i = 0; i < images.size(); ++i) {
    encoder.encode(images[i], placements[i], std::span(&tile_px, 1), fragment);
    pixels::FragmentLimits limits{images[i].width(), images[i].height()};
    auto valid = pixels::validateFragment(fragment, limits);
    EXPECT_TRUE(valid.ok()) << valid.error().message();
    pixels::compositeFragment(fragment, tile_px, tile);
  }
  return tile;
}

struct Comparison {
  double identical_fraction = 0;  // pixels whose colour is identical
  double psnr_db = 0;             // over R, G, B; infinity when identical
  size_t pixels = 0;
};

inline Comparison compareColour(std::span<const uint32_t> a, std::span<const uint32_t> b) {
  Comparison c;
  c.pixels = a.size();
  if (a.size() != b.size() || a.empty()) return c;
  size_t same = 0;
  double sq = 0;
  for (size_t i = 0; i < a.size(); ++i) {
    if (a[i] == b[i]) {
      ++same;
      continue;
    }
    for (int ch = 0; ch < 3; ++ch) {
      const double d = double((a[i] >> (8 * ch)) & 0xFF) - double((b[i] >> (8 * ch)) & 0xFF);
      sq += d * d;
    }
  }
  c.identical_fraction = double(same) / double(a.size());
  const double mse = sq / (3.0 * double(a.size()));
  c.psnr_db = mse == 0 ? INFINITY : 10.0 * std::log10(255.0 * 255.0 / mse);
  return c;
}

// Number of non-vacant pixels.
inline size_t drawnPixels(const pixels::ViewportImage& image) {
  size_t n = 0;
  for (int y = 0; y < image.height(); ++y)
    for (int x = 0; x < image.width(); ++x) n += image.vacant(x, y) ? 0 : 1;
  return n;
}

}  // namespace metawall::render::testing

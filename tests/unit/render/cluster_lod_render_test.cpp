// The cluster LOD hierarchy as the renderer draws it (LodMode::kCluster): every cut of a closed
// mesh renders without cracks, the renderers of a level draw their shares of one and the same
// cut, and the fovea's cut (tau 0.5 px) looks like the exact mesh.
//
// How a crack is seen. The renderer culls back faces, so a crack shows the background where the
// surface should be. But background inside the silhouette is no proof of a crack: a cut's
// surface lies up to about tau pixels off the exact one, which opens gaps between thin parts
// (ribs crossing on screen) and closes others, and even the exact skeleton leaves isolated
// background pixels between sub-pixel bones. The exact test uses the surface's closedness: along
// any ray, a closed, consistently wound surface has as many front faces as back faces, so a
// pixel centre that any triangle covers is covered by a front face (watertight rasterization
// assigns a point on a shared edge to exactly one of its two triangles). Each cut is therefore
// also rendered from a mirror of the partition, every triangle's winding reversed, which draws
// exactly the original's back faces: a closed cut covers the same pixels both ways, and a pixel
// covered one way only is a crack (a back face seen through a hole in the front, or a front face
// with no surface behind it). The exact mesh passes this check in every view, and a cut that the
// renderers disagree on fails it (the last-but-one test), so it sees cracks and nothing else.
#include <gtest/gtest.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <iostream>
#include <iterator>
#include <memory>
#include <numbers>
#include <random>
#include <string>
#include <utility>
#include <vector>

#include <glm/gtc/matrix_transform.hpp>
#include <glm/gtc/quaternion.hpp>

#include "metawall/mesh/cluster_lod.h"
#include "metawall/scanout/png_io.h"
#include "render_fixture.h"

namespace metawall::render {
namespace {

constexpr int kWidth = 256, kHeight = 192;
constexpr uint32_t kShares = 3;
constexpr uint64_t kTriangles = 100'000;

const mesh::TriangleMesh& skeleton() {
  return testing::syntheticMesh("skeleton", kTriangles);
}

// Directed edges without their reverse: 0 for a closed, consistently wound mesh.
size_t openEdges(const mesh::TriangleMesh& m) {
  std::vector<std::pair<uint32_t, uint32_t>> edges, reversed;
  for (size_t t = 0; t < m.triangleCount(); ++t) {
    for (size_t e = 0; e < 3; ++e) {
      const uint32_t a = m.indices[3 * t + e], b = m.indices[3 * t + (e + 1) % 3];
      edges.emplace_back(a, b);
      reversed.emplace_back(b, a);
    }
  }
  std::sort(edges.begin(), edges.end());
  std::sort(reversed.begin(), reversed.end());
  std::vector<std::pair<uint32_t, uint32_t>> unmatched;
  std::set_symmetric_difference(edges.begin(), edges.end(), reversed.begin(), reversed.end(),
                                std::back_inserter(unmatched));
  return unmatched.size();
}

// The partition with every triangle's winding reversed and its clusters' culling bounds made
// anew (the normal cones turn around); the LOD bounds stay, so every view selects the same cut.
mesh::Partition mirrored(mesh::Partition p) {
  for (size_t t = 0; t < p.mesh.triangleCount(); ++t)
    std::swap(p.mesh.indices[3 * t + 1], p.mesh.indices[3 * t + 2]);
  for (mesh::Cluster& c : p.clusters) mesh::computeClusterBounds(p.mesh, c);
  return p;
}

// The partition files of one deal of the hierarchy: `front` as dealt, `back` their mirrors.
struct Deal {
  std::vector<std::string> front, back;
};

// The skeleton (a closed marching cubes surface), its hierarchy dealt to one renderer and to
// kShares renderers, written once for every test of the file.
struct DataSet {
  metawall::testing::TempDir dir;
  Deal whole, shares;
  mesh::Bounds bounds;
  std::vector<uint64_t> depth_triangles;
  size_t open_edges = 0;
};

Deal writeDeal(const metawall::testing::TempDir& dir, const std::string& name,
               const std::vector<mesh::Partition>& parts, uint64_t level_triangles) {
  Deal deal;
  // Every renderer of the level holds the same sample of it, as metawall-prep writes (a small one,
  // so that it is a real subsample of this small mesh).
  const mesh::LevelSample sample =
      mesh::sampleLevel(parts[0].clusters, static_cast<uint32_t>(parts.size()), 128);
  auto write = [&](const mesh::Partition& part, uint32_t id, const std::string& file) {
    mesh::PartitionInfo info;
    info.wall_fingerprint = testing::kTestFingerprint;
    info.layout = mesh::kLayoutFoveated;
    info.renderer_id = id;
    info.renderers_in_level = static_cast<uint32_t>(parts.size());
    info.level_triangles = level_triangles;
    const std::string path = dir.file(file);
    auto s = mesh::writePartitionFile(path, part, info, sample);
    EXPECT_TRUE(s.ok()) << s.error().message();
    return path;
  };
  for (uint32_t r = 0; r < parts.size(); ++r) {
    deal.front.push_back(write(parts[r], r, name + std::to_string(r) + ".mwpart"));
    deal.back.push_back(write(mirrored(parts[r]), r, name + std::to_string(r) + "-back.mwpart"));
  }
  return deal;
}

const DataSet& dataSet() {
  static const std::unique_ptr<DataSet> set = [] {
    auto d = std::make_unique<DataSet>();
    const mesh::TriangleMesh& m = skeleton();
    d->bounds = mesh::computeBounds(m);
    d->open_edges = openEdges(m);
    auto h = mesh::buildClusterHierarchy(m, {});
    EXPECT_TRUE(h.ok()) << h.error().message();
    if (!h) return d;
    d->depth_triangles = h->depth_triangles;
    auto whole = mesh::dealHierarchy(m, *h, 1);
    auto shares = mesh::dealHierarchy(m, *h, kShares);
    EXPECT_TRUE(whole.ok() && shares.ok());
    if (!whole || !shares) return d;
    d->whole = writeDeal(d->dir, "whole", *whole, h->triangleCount());
    d->shares = writeDeal(d->dir, "share", *shares, h->triangleCount());
    return d;
  }();
  return *set;
}

// The renderers of one deal, made in the shared context.
struct Level {
  std::vector<std::unique_ptr<PartitionRenderer>> front, back;

  bool ok(size_t count) const {
    auto made = [](const auto& r) { return r != nullptr; };
    return front.size() == count && back.size() == count &&
           std::all_of(front.begin(), front.end(), made) &&
           std::all_of(back.begin(), back.end(), made);
  }
};

Level makeLevel(const Deal& deal) {
  Level level;
  for (const std::string& path : deal.front) level.front.push_back(testing::makeRenderer(path));
  for (const std::string& path : deal.back) level.back.push_back(testing::makeRenderer(path));
  return level;
}

// A kWidth x kHeight viewport looking at `target` (model units) from 3 units away with the
// model turned by `turn`, scaled so that its bounding sphere's radius is 0.45 of that distance
// (the eye stays well outside it), and zoomed by the field of view so that the radius is
// `coverage` times the viewport's half height.
ViewRequest viewOf(const glm::dquat& turn, double coverage, const glm::dvec3& target) {
  const mesh::Bounds& b = dataSet().bounds;
  const glm::dvec3 lo(b.min), hi(b.max), centre = 0.5 * (lo + hi);
  const double radius = std::max(0.5 * glm::length(hi - lo), 1e-6);
  constexpr double kDistance = 3.0;
  const double k = 0.45 * kDistance / radius;
  const double tan_half_height = k * radius / (kDistance * coverage);
  glm::dmat4 mv = glm::translate(glm::dmat4(1.0), glm::dvec3(0, 0, -kDistance));
  mv = glm::scale(mv, glm::dvec3(k));
  mv = mv * glm::mat4_cast(turn);
  mv = glm::translate(mv, -target);
  // The sphere's nearest and farthest points from the eye, with a margin.
  const double reach = (glm::length(target - centre) + radius) * k * 1.01;
  const double near_plane = std::max(kDistance - reach, kDistance / 100);
  ViewRequest v;
  v.width = kWidth;
  v.height = kHeight;
  v.placement = {0, 0, 1};
  v.frustum.near_plane = near_plane;
  v.frustum.far_plane = kDistance + reach;
  v.frustum.top = near_plane * tan_half_height;
  v.frustum.bottom = -v.frustum.top;
  v.frustum.right = v.frustum.top * kWidth / kHeight;
  v.frustum.left = -v.frustum.right;
  v.model_view = mv;
  return v;
}

// A uniformly random rotation (Shoemake's method).
glm::dquat randomTurn(std::mt19937& rng) {
  std::uniform_real_distribution<double> u(0.0, 1.0);
  const double u1 = u(rng), u2 = 2 * std::numbers::pi * u(rng), u3 = 2 * std::numbers::pi * u(rng);
  const double a = std::sqrt(1 - u1), b = std::sqrt(u1);
  return glm::dquat(b * std::cos(u3), a * std::sin(u2), a * std::cos(u2), b * std::sin(u3));
}

struct RandomView {
  ViewRequest request;
  double coverage = 0;
  std::vector<double> taus;  // ascending
};

// `count` views at random turns, each centred on a random vertex, the model's bounding sphere
// from 0.3 to 16 times the viewport's half height across (log-uniform: from a small part of the
// viewport to a close-up of one bone), with `tau_count` taus each in 0.5..16 px (log-uniform,
// ascending, the first always 0.5).
std::vector<RandomView> randomViews(int count, int tau_count, uint32_t seed) {
  const mesh::TriangleMesh& m = skeleton();
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> log_coverage(std::log(0.3), std::log(16.0));
  std::uniform_int_distribution<size_t> vertex(0, m.positions.size() - 1);
  std::uniform_real_distribution<double> log_tau(std::log(0.5), std::log(16.0));
  std::vector<RandomView> views;
  for (int i = 0; i < count; ++i) {
    RandomView v;
    const glm::dquat turn = randomTurn(rng);
    v.coverage = std::exp(log_coverage(rng));
    v.request = viewOf(turn, v.coverage, glm::dvec3(m.positions[vertex(rng)]));
    v.taus.push_back(0.5);
    for (int j = 1; j < tau_count; ++j) v.taus.push_back(std::exp(log_tau(rng)));
    std::sort(v.taus.begin(), v.taus.end());
    views.push_back(std::move(v));
  }
  return views;
}

ViewRequest withLod(ViewRequest r, LodMode lod, double tau = 0.5) {
  r.lod = lod;
  r.tau_px = tau;
  return r;
}

RenderStats render(PartitionRenderer& renderer, const ViewRequest& request,
                   pixels::ViewportImage& out) {
  auto stats = renderer.render(request, out);
  EXPECT_TRUE(stats.ok()) << stats.error().message();
  return stats ? *stats : RenderStats{};
}

// The level's image of `request`: one renderer's own image, or several renderers' images
// depth-composited by the compositor's code (vacant where every share is). `requests` gives each
// renderer its own request (the same for all in a real level).
pixels::ViewportImage renderLevel(std::vector<std::unique_ptr<PartitionRenderer>>& renderers,
                                  const std::vector<ViewRequest>& requests,
                                  uint64_t* triangles = nullptr) {
  std::vector<pixels::ViewportImage> images(renderers.size());
  std::vector<pixels::ViewportPlacement> placements;
  for (size_t i = 0; i < renderers.size(); ++i) {
    const RenderStats stats = render(*renderers[i], requests[i], images[i]);
    if (triangles != nullptr) *triangles += stats.triangles_drawn;
    placements.push_back(requests[i].placement);
  }
  if (images.size() == 1) return std::move(images[0]);
  const pixels::TileBuffer tile =
      testing::compositeImages(images, placements, {0, 0, requests[0].width, requests[0].height});
  pixels::ViewportImage out(tile.width(), tile.height());
  for (int y = 0; y < tile.height(); ++y)
    for (int x = 0; x < tile.width(); ++x) out.set(x, y, tile.rgbaAt(x, y), tile.depthAt(x, y));
  return out;
}

pixels::ViewportImage renderLevel(std::vector<std::unique_ptr<PartitionRenderer>>& renderers,
                                  const ViewRequest& request, uint64_t* triangles = nullptr) {
  return renderLevel(renderers, std::vector<ViewRequest>(renderers.size(), request), triangles);
}

// Pixels covered by the front faces and not by the back faces, or the other way round (see the
// top of the file); the first one found is kept for the message.
struct Cracks {
  size_t pixels = 0;
  int x = -1, y = -1;
};

Cracks findCracks(const pixels::ViewportImage& front, const pixels::ViewportImage& back) {
  Cracks c;
  for (int y = 0; y < front.height(); ++y) {
    for (int x = 0; x < front.width(); ++x) {
      if (front.vacant(x, y) == back.vacant(x, y)) continue;
      if (c.pixels++ == 0) {
        c.x = x;
        c.y = y;
      }
    }
  }
  return c;
}

// Vacant pixels of `cut` whose every neighbour inside the image (8) is drawn, and which `exact`
// draws when given: what a crack would look like on screen, counted for the report. Such
// pinholes occur in the exact render too, between sub-pixel parts of the skeleton.
size_t pinholes(const pixels::ViewportImage& cut, const pixels::ViewportImage* exact) {
  const int w = cut.width(), h = cut.height();
  size_t n = 0;
  for (int y = 0; y < h; ++y) {
    for (int x = 0; x < w; ++x) {
      if (!cut.vacant(x, y) || (exact != nullptr && exact->vacant(x, y))) continue;
      bool enclosed = true;
      for (int dy = -1; dy <= 1 && enclosed; ++dy) {
        for (int dx = -1; dx <= 1 && enclosed; ++dx) {
          const int nx = x + dx, ny = y + dy;
          if ((dx == 0 && dy == 0) || nx < 0 || ny < 0 || nx >= w || ny >= h) continue;
          enclosed = !cut.vacant(nx, ny);
        }
      }
      n += enclosed ? 1 : 0;
    }
  }
  return n;
}

// Writes the image's colour, vacant pixels magenta so that a crack stands out, to /tmp/name.
void savePng(const pixels::ViewportImage& img, const std::string& name) {
  std::vector<uint32_t> rgba(img.rgba().begin(), img.rgba().end());
  for (int y = 0; y < img.height(); ++y)
    for (int x = 0; x < img.width(); ++x)
      if (img.vacant(x, y)) rgba[size_t(y) * img.width() + x] = pixels::packRgba(255, 0, 255);
  const std::string path = "/tmp/" + name;
  const auto* bytes = reinterpret_cast<const uint8_t*>(rgba.data());
  auto s = scanout::writePngAtomic(path, img.width(), img.height(),
                                   std::span(bytes, rgba.size() * 4), size_t(img.width()) * 4);
  std::cout << "[ cluster lod ] " << (s.ok() ? "wrote " + path : s.error().message()) << "\n";
}

double secondsSince(std::chrono::steady_clock::time_point start) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
}

TEST(ClusterLodRender, EveryCutOfAClosedMeshRendersWithoutCracksFromAnyViewAtAnyTau) {
  const auto start = std::chrono::steady_clock::now();
  const DataSet& d = dataSet();
  ASSERT_EQ(d.whole.front.size(), 1u);
  // The check is only meaningful on a closed mesh, and with a hierarchy of several depths.
  ASSERT_EQ(d.open_edges, 0u) << "the marching cubes surface should be closed";
  ASSERT_GE(d.depth_triangles.size(), 5u);
  Level whole = makeLevel(d.whole), shares = makeLevel(d.shares);
  ASSERT_TRUE(whole.ok(1) && shares.ok(kShares));

  size_t renders = 0, cut_pinholes = 0, exact_pinholes = 0, views_with_exact_pinholes = 0;
  const std::vector<RandomView> views = randomViews(20, 4, 2024);
  for (size_t v = 0; v < views.size(); ++v) {
    const RandomView& view = views[v];
    SCOPED_TRACE(::testing::Message() << "view " << v << " coverage " << view.coverage);
    const ViewRequest exact_request = withLod(view.request, LodMode::kExact);
    uint64_t exact_triangles = 0;
    const pixels::ViewportImage exact = renderLevel(whole.front, exact_request, &exact_triangles);
    // The exact mesh itself passes the check: the mirror method is exact on this rasterizer.
    const Cracks exact_cracks = findCracks(exact, renderLevel(whole.back, exact_request));
    EXPECT_EQ(exact_cracks.pixels, 0u)
        << "exact render, first at " << exact_cracks.x << "," << exact_cracks.y;
    const size_t own_pinholes = pinholes(exact, nullptr);
    exact_pinholes += own_pinholes;
    views_with_exact_pinholes += own_pinholes > 0 ? 1 : 0;
    std::cout << "[ cluster lod ] view " << v << " (sphere " << view.coverage << " half heights, "
              << testing::drawnPixels(exact) << " px drawn): exact " << exact_triangles
              << " triangles";

    uint64_t previous_cut = UINT64_MAX;
    for (double tau : view.taus) {
      SCOPED_TRACE(::testing::Message() << "tau " << tau);
      const ViewRequest request = withLod(view.request, LodMode::kCluster, tau);
      // The whole cut, culling off: the triangles the cut holds, which a coarser cut can only
      // lower (each group's simplification has fewer triangles than its clusters).
      ViewRequest unculled = request;
      unculled.cull = false;
      uint64_t cut_triangles = 0, drawn = 0;
      renderLevel(whole.front, unculled, &cut_triangles);
      EXPECT_LE(cut_triangles, previous_cut) << "a coarser cut holds more triangles";
      previous_cut = cut_triangles;
      const pixels::ViewportImage one = renderLevel(whole.front, request, &drawn);
      std::cout << "; tau " << tau << ": " << drawn << " (cut " << cut_triangles << ")";

      for (const bool shared : {false, true}) {
        Level& level = shared ? shares : whole;
        const pixels::ViewportImage front = shared ? renderLevel(level.front, request) : one;
        const pixels::ViewportImage back = renderLevel(level.back, request);
        const Cracks cracks = findCracks(front, back);
        EXPECT_EQ(cracks.pixels, 0u)
            << (shared ? kShares : 1) << " renderer(s), first at " << cracks.x << "," << cracks.y;
        if (cracks.pixels > 0) {
          const std::string name = "cluster_lod_crack_view" + std::to_string(v) + "_tau" +
                                   std::to_string(tau) + "_k" + std::to_string(level.front.size());
          savePng(front, name + "_front.png");
          savePng(back, name + "_back.png");
          savePng(exact, name + "_exact.png");
        }
        if (!shared) cut_pinholes += pinholes(front, &exact);
        ++renders;
      }
    }
    std::cout << "\n";
  }
  std::cout << "[ cluster lod ] " << renders << " cut renders without cracks; isolated background"
            << " pixels inside the surface: " << cut_pinholes << " in the " << renders / 2
            << " cuts' renders, " << exact_pinholes << " in the exact renders ("
            << views_with_exact_pinholes << " of " << views.size() << " views); "
            << secondsSince(start) << " s\n";
  std::cout << "[ cluster lod ] hierarchy: triangles per depth";
  for (uint64_t n : d.depth_triangles) std::cout << " " << n;
  std::cout << "\n";
  ::testing::Test::RecordProperty("cut_pinholes", std::to_string(cut_pinholes));
  ::testing::Test::RecordProperty("exact_pinholes", std::to_string(exact_pinholes));
}

// The check above sees cracks: renderers that disagree on the cut (one renderer's share drawn at
// a finer tau than the others') leave groups drawn by neither side or half by each, and the back
// faces show through.
TEST(ClusterLodRender, RenderersDisagreeingOnTheCutShowCracksToTheMirrorCheck) {
  const DataSet& d = dataSet();
  ASSERT_EQ(d.shares.front.size(), kShares);
  Level shares = makeLevel(d.shares);
  ASSERT_TRUE(shares.ok(kShares));
  size_t views_with_cracks = 0, crack_pixels = 0;
  const std::vector<RandomView> views = randomViews(8, 1, 77);
  for (size_t v = 0; v < views.size(); ++v) {
    std::vector<ViewRequest> requests(kShares, withLod(views[v].request, LodMode::kCluster, 4.0));
    requests[0].tau_px = 1.0;
    const Cracks cracks =
        findCracks(renderLevel(shares.front, requests), renderLevel(shares.back, requests));
    std::cout << "[ cluster lod ] view " << v << " (sphere " << views[v].coverage
              << " half heights), share 0 at tau 1, the others at 4: " << cracks.pixels
              << " crack pixels\n";
    views_with_cracks += cracks.pixels > 0 ? 1 : 0;
    crack_pixels += cracks.pixels;
  }
  EXPECT_GE(views_with_cracks, views.size() - 1);
  EXPECT_GT(crack_pixels, 100u);
}

TEST(ClusterLodRender, EveryRendererOfALevelDrawsItsShareOfTheSameCut) {
  const DataSet& d = dataSet();
  Level whole = makeLevel(d.whole), shares = makeLevel(d.shares);
  ASSERT_TRUE(whole.ok(1) && shares.ok(kShares));
  size_t pixels = 0, colour_differs = 0, depth_differs = 0, drawn = 0;
  for (const RandomView& view : randomViews(16, 3, 99)) {
    for (double tau : view.taus) {
      SCOPED_TRACE(::testing::Message() << "coverage " << view.coverage << " tau " << tau);
      const ViewRequest request = withLod(view.request, LodMode::kCluster, tau);
      uint64_t one_triangles = 0, shared_triangles = 0;
      const pixels::ViewportImage one = renderLevel(whole.front, request, &one_triangles);
      const pixels::ViewportImage composited =
          renderLevel(shares.front, request, &shared_triangles);
      size_t colour = 0, depth = 0;
      for (size_t i = 0; i < one.rgba().size(); ++i) {
        colour += one.rgba()[i] != composited.rgba()[i] ? 1 : 0;
        depth += one.depth()[i] != composited.depth()[i] ? 1 : 0;
      }
      EXPECT_EQ(colour, 0u);
      EXPECT_EQ(depth, 0u);
      // Culled by the same bounds: the shares draw exactly the one renderer's clusters.
      EXPECT_EQ(shared_triangles, one_triangles);
      pixels += one.rgba().size();
      colour_differs += colour;
      depth_differs += depth;
      drawn += testing::drawnPixels(one);
    }
  }
  std::cout << "[ cluster lod ] " << kShares << " renderers composited vs one: " << colour_differs
            << " colour and " << depth_differs << " depth values differ of " << pixels
            << " pixels (" << drawn << " drawn)\n";
}

// A triangle budget below what the cut asks for: every renderer of the level raises tau to the
// same rung (they hold the same level sample), so their shares still composite into one cut,
// pixel for pixel the one renderer's image of that cut at that tau, with fewer triangles.
TEST(ClusterLodRender, ATriangleBudgetGivesEveryRendererOfALevelTheSameCoarserCut) {
  const DataSet& d = dataSet();
  Level whole = makeLevel(d.whole), shares = makeLevel(d.shares);
  ASSERT_TRUE(whole.ok(1) && shares.ok(kShares));
  int budgeted = 0;
  for (const RandomView& view : randomViews(12, 1, 17)) {
    ViewRequest request = withLod(view.request, LodMode::kCluster, view.taus[0]);
    uint64_t free_triangles = 0;
    renderLevel(shares.front, request, &free_triangles);
    if (free_triangles < 2000) continue;
    request.triangle_budget = 0.4 * static_cast<double>(free_triangles);
    SCOPED_TRACE(::testing::Message()
                 << "coverage " << view.coverage << " budget " << request.triangle_budget);
    std::vector<pixels::ViewportImage> images(kShares);
    std::vector<double> taus;
    uint64_t budget_triangles = 0;
    for (uint32_t r = 0; r < kShares; ++r) {
      const RenderStats stats = render(*shares.front[r], request, images[r]);
      taus.push_back(stats.tau_px);
      budget_triangles += stats.partition_triangles;
      EXPECT_GT(stats.estimated_triangles, request.triangle_budget);
    }
    for (double t : taus) EXPECT_EQ(t, taus[0]);
    ASSERT_GT(taus[0], view.taus[0]);
    // Fewer triangles (how near the budget depends on the sample: 128 records here, a few per
    // cut; the mesh tests check the estimate).
    EXPECT_LT(budget_triangles, free_triangles);
    // The same cut as the one renderer draws at that tau without a budget.
    ViewRequest at_rung = withLod(view.request, LodMode::kCluster, taus[0]);
    const pixels::ViewportImage one = renderLevel(whole.front, at_rung);
    const pixels::ViewportImage composited = renderLevel(shares.front, request);
    size_t differ = 0;
    for (size_t i = 0; i < one.rgba().size(); ++i)
      differ += one.rgba()[i] != composited.rgba()[i] || one.depth()[i] != composited.depth()[i];
    EXPECT_EQ(differ, 0u);
    ++budgeted;
  }
  EXPECT_GE(budgeted, 4);
}

// Close-ups that the model fills (at least 90% of the pixels drawn), as the fovea of a viewer
// standing at the wall sees it: the cut at tau 0.5 px against the exact mesh, over every pixel.
// The views are the first kFoveaViews of a seeded random sequence that fill the viewport,
// looking at a random vertex along its normal.
TEST(ClusterLodRender, FoveaCutAtHalfAPixelLooksLikeTheExactMesh) {
  constexpr int kFoveaViews = 6;
  const DataSet& d = dataSet();
  Level whole = makeLevel(d.whole);
  ASSERT_TRUE(whole.ok(1));
  const mesh::TriangleMesh& m = skeleton();
  std::mt19937 rng(5);
  std::uniform_real_distribution<double> log_coverage(std::log(6.0), std::log(24.0));
  std::uniform_real_distribution<double> roll(0.0, 2 * std::numbers::pi);
  std::uniform_int_distribution<size_t> vertex(0, m.positions.size() - 1);
  int views = 0, candidates = 0;
  double worst_psnr = INFINITY, worst_identical = 1;
  while (views < kFoveaViews && candidates++ < 200) {
    const double coverage = std::exp(log_coverage(rng));
    const size_t i = vertex(rng);
    const glm::dquat face(glm::normalize(glm::dvec3(m.normals[i])), glm::dvec3(0, 0, 1));
    const glm::dquat turn = glm::angleAxis(roll(rng), glm::dvec3(0, 0, 1)) * face;
    const ViewRequest view = viewOf(turn, coverage, glm::dvec3(m.positions[i]));
    uint64_t exact_triangles = 0, cut_triangles = 0;
    const pixels::ViewportImage exact =
        renderLevel(whole.front, withLod(view, LodMode::kExact), &exact_triangles);
    if (testing::drawnPixels(exact) < size_t{kWidth * kHeight} * 9 / 10) continue;
    const pixels::ViewportImage cut =
        renderLevel(whole.front, withLod(view, LodMode::kCluster, 0.5), &cut_triangles);
    const testing::Comparison c = testing::compareColour(cut.rgba(), exact.rgba());
    size_t coverage_differs = 0;
    for (int y = 0; y < kHeight; ++y)
      for (int x = 0; x < kWidth; ++x) coverage_differs += cut.vacant(x, y) != exact.vacant(x, y);
    std::cout << "[ cluster lod ] fovea view " << views << " (sphere " << coverage
              << " half heights): tau 0.5 draws " << cut_triangles << " triangles, exact "
              << exact_triangles << "; PSNR " << c.psnr_db << " dB, "
              << 100.0 * c.identical_fraction << "% of pixels identical, " << coverage_differs
              << " drawn on one side only\n";
    // The surface lies within half a pixel of the exact one: the silhouettes agree.
    EXPECT_LE(coverage_differs, size_t{kWidth * kHeight} / 1000) << "sphere " << coverage;
    EXPECT_GE(c.psnr_db, 40.0) << "sphere " << coverage << " half heights";
    if (c.psnr_db < 40.0) {
      const std::string name = "cluster_lod_fovea" + std::to_string(views);
      savePng(cut, name + "_cut.png");
      savePng(exact, name + "_exact.png");
    }
    worst_psnr = std::min(worst_psnr, c.psnr_db);
    worst_identical = std::min(worst_identical, c.identical_fraction);
    ++views;
  }
  ASSERT_EQ(views, kFoveaViews) << "too few close-ups filled the viewport";
  std::cout << "[ cluster lod ] fovea at tau 0.5: worst PSNR " << worst_psnr << " dB, worst "
            << 100.0 * worst_identical << "% of pixels identical\n";
  ::testing::Test::RecordProperty("fovea_worst_psnr_db", std::to_string(worst_psnr));
  ::testing::Test::RecordProperty("fovea_worst_identical_percent",
                                  std::to_string(100.0 * worst_identical));
}

}  // namespace
}  // namespace metawall::render

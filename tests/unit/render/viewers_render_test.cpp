// Several viewers at one wall (partition_renderer.h, "Several viewers" and "Runtime deal"): the
// stencil exclusions generalise higher_level_px without changing its image, a pushed band loses
// to any masked interior, a band that is not pushed is drawn with plain depth; and a level's
// partitions merged (mesh::mergeDealtPartitions) and dealt again at run time draw, depth
// composited, exactly the whole level.
#include <gtest/gtest.h>

#include <iostream>
#include <memory>
#include <string>
#include <vector>

#include "metawall/mesh/cluster_lod.h"
#include "metawall/mesh/partition_merge.h"
#include "render_fixture.h"

namespace metawall::render {
namespace {

using testing::compositeImages;

// The fine level (scale 1) at an odd origin and the coarse one (scale 2) around it, as in
// stencil_test.cpp, with one partition of the whole mesh.
struct Levels {
  const mesh::TriangleMesh& lod = testing::syntheticMesh("engine", 30'000);
  metawall::testing::TempDir dir;
  std::string path = testing::writePartitions(dir, lod, 1, 64)[0];
  testing::TestWall wall{lod};
  wall::Rect fine = wall.rect(291, 217, 1);
  wall::Rect coarse = wall.rect(192, 144, 2);
  wall::Rect plane{0, 0, wall.geometry.widthPx(), wall.geometry.heightPx()};
  static constexpr int kBand = 4;

  // The coarse pixel (x, y)'s footprint on the wall.
  wall::Rect footprint(int x, int y) const { return {coarse.x + 2 * x, coarse.y + 2 * y, 2, 2}; }
};

void expectSameImage(const pixels::ViewportImage& a, const pixels::ViewportImage& b) {
  ASSERT_EQ(a.width(), b.width());
  ASSERT_EQ(a.height(), b.height());
  for (size_t i = 0; i < a.rgba().size(); ++i) {
    ASSERT_EQ(a.rgba()[i], b.rgba()[i]) << "pixel " << i % a.width() << "," << i / a.width();
    ASSERT_EQ(a.depth()[i], b.depth()[i]) << "pixel " << i % a.width() << "," << i / a.width();
  }
}

// (a) higher_level_px is the first exclusion: the same request with it moved into `exclusions`
// renders the same image, bit for bit, with the same statistics; culled or not, and along the
// wall's edge (an exclusion with open sides).
TEST(Viewers, AnExclusionEqualToHigherLevelPxRendersTheSameImage) {
  Levels t;
  auto renderer = testing::makeRenderer(t.path);
  ASSERT_NE(renderer, nullptr);
  const wall::Rect on_edge = t.wall.rect(0, 151, 1);
  for (const auto& [higher, cull] :
       {std::pair{t.fine, true}, std::pair{t.fine, false}, std::pair{on_edge, true}}) {
    SCOPED_TRACE(::testing::Message()
                 << "higher at " << higher.x << "," << higher.y << " cull " << cull);
    ViewRequest old_style = t.wall.request(higher.x == 0 ? -1 : t.coarse.x, t.coarse.y, 2);
    old_style.cull = cull;
    old_style.wall_px = t.plane;
    old_style.higher_level_px = higher;
    old_style.higher_scale = 1;
    old_style.border_band_px = Levels::kBand;
    ViewRequest listed = old_style;
    listed.higher_level_px = {};
    listed.exclusions = {{higher, 1, Levels::kBand, true}};
    pixels::ViewportImage a, b;
    auto sa = renderer->render(old_style, a);
    auto sb = renderer->render(listed, b);
    ASSERT_TRUE(sa.ok()) << sa.error().message();
    ASSERT_TRUE(sb.ok()) << sb.error().message();
    expectSameImage(a, b);
    EXPECT_EQ(sa->partition_triangles, sb->partition_triangles);
    EXPECT_EQ(sa->band_triangles, sb->band_triangles);
    EXPECT_GT(sa->band_triangles, 0u);
    EXPECT_EQ(sa->clusters_drawn, sb->clusters_drawn);
    EXPECT_EQ(sa->clusters_total, sb->clusters_total);
    EXPECT_GT(testing::drawnPixels(a), 1000u);
  }
}

// (c) An exclusion of this same level (push = false): its interior is masked, its band drawn as
// if it were not there (plain depth), and everything else too.
TEST(Viewers, AnUnpushedExclusionMasksItsInteriorAndDrawsItsBandWithPlainDepth) {
  Levels t;
  ViewRequest plain = t.wall.request(t.coarse.x, t.coarse.y, 2);
  ViewRequest excluded = plain;
  excluded.exclusions = {{t.fine, 1, Levels::kBand, false}};
  pixels::ViewportImage without, with;
  const RenderStats stats = testing::renderFile(t.path, excluded, with);
  testing::renderFile(t.path, plain, without);
  ASSERT_EQ(with.width(), plain.width);
  EXPECT_EQ(stats.band_triangles, 0u);  // nothing is pushed: no second pass

  const wall::Rect interior{t.fine.x + Levels::kBand, t.fine.y + Levels::kBand,
                            t.fine.width - 2 * Levels::kBand, t.fine.height - 2 * Levels::kBand};
  size_t masked_drawn = 0, band_drawn = 0;
  for (int y = 0; y < with.height(); ++y) {
    for (int x = 0; x < with.width(); ++x) {
      const wall::Rect footprint = t.footprint(x, y);
      const size_t i = size_t(y) * with.width() + x;
      if (interior.contains(footprint)) {
        ASSERT_TRUE(with.vacant(x, y)) << "pixel " << x << "," << y << " inside the interior";
        masked_drawn += without.vacant(x, y) ? 0 : 1;
        continue;
      }
      ASSERT_EQ(with.rgba()[i], without.rgba()[i]) << "pixel " << x << "," << y;
      ASSERT_EQ(with.depth()[i], without.depth()[i]) << "pixel " << x << "," << y;
      band_drawn += (!without.vacant(x, y) && !wall::intersect(footprint, t.fine).empty());
    }
  }
  EXPECT_GT(masked_drawn, 500u);
  EXPECT_GT(band_drawn, 20u);
}

// (d) Two exclusions whose interiors cut into each other's pushed bands: a pixel inside either
// interior is masked, whatever band it also lies in; a pixel meeting either viewport but inside
// neither interior is pushed back; the rest is drawn as without exclusions. The order of the
// list does not matter.
TEST(Viewers, AMaskedInteriorWinsOverAnotherExclusionsPushedBand) {
  Levels t;
  // `other` overlaps the fine viewport's left band, and its own band reaches into the fine
  // viewport's interior.
  const wall::Rect other{250, 230, 60, 80};
  const StencilExclusion a{t.fine, 1, Levels::kBand, true};
  const StencilExclusion b{other, 1, Levels::kBand, true};
  auto interiorOf = [](const wall::Rect& r) {
    return wall::Rect{r.x + Levels::kBand, r.y + Levels::kBand, r.width - 2 * Levels::kBand,
                      r.height - 2 * Levels::kBand};
  };
  const wall::Rect ia = interiorOf(t.fine), ib = interiorOf(other);
  auto renderer = testing::makeRenderer(t.path);
  ASSERT_NE(renderer, nullptr);
  ViewRequest plain = t.wall.request(t.coarse.x, t.coarse.y, 2);
  pixels::ViewportImage without;
  ASSERT_TRUE(renderer->render(plain, without).ok());
  std::vector<pixels::ViewportImage> images(2);
  for (int order = 0; order < 2; ++order) {
    ViewRequest excluded = plain;
    excluded.exclusions = order == 0 ? std::vector{a, b} : std::vector{b, a};
    auto stats = renderer->render(excluded, images[order]);
    ASSERT_TRUE(stats.ok()) << stats.error().message();
    EXPECT_GT(stats->band_triangles, 0u);
  }
  expectSameImage(images[0], images[1]);
  const pixels::ViewportImage& with = images[0];
  size_t masked_in_band = 0, pushed = 0;
  for (int y = 0; y < with.height(); ++y) {
    for (int x = 0; x < with.width(); ++x) {
      const wall::Rect f = t.footprint(x, y);
      const size_t i = size_t(y) * with.width() + x;
      const bool in_a = !wall::intersect(f, t.fine).empty();
      const bool in_b = !wall::intersect(f, other).empty();
      if (ia.contains(f) || ib.contains(f)) {
        ASSERT_TRUE(with.vacant(x, y)) << "pixel " << x << "," << y << " inside an interior";
        // Inside one interior and in the other's band (not its interior).
        const bool in_other_band = (ia.contains(f) && in_b && !ib.contains(f)) ||
                                   (ib.contains(f) && in_a && !ia.contains(f));
        masked_in_band += in_other_band && !without.vacant(x, y);
        continue;
      }
      ASSERT_EQ(with.vacant(x, y), without.vacant(x, y)) << "pixel " << x << "," << y;
      if (without.vacant(x, y)) continue;
      ASSERT_EQ(with.rgba()[i], without.rgba()[i]) << "pixel " << x << "," << y;
      if (in_a || in_b) {
        ASSERT_GT(with.depth()[i], without.depth()[i]) << "band pixel " << x << "," << y;
        ++pushed;
      } else {
        ASSERT_EQ(with.depth()[i], without.depth()[i]) << "pixel " << x << "," << y;
      }
    }
  }
  EXPECT_GT(masked_in_band, 20u);
  EXPECT_GT(pushed, 20u);
}

// (e) A deal to no renderer, a rank outside the deal and malformed exclusions are refused.
TEST(Viewers, RefusesABadDealOrExclusion) {
  Levels t;
  auto renderer = testing::makeRenderer(t.path);
  ASSERT_NE(renderer, nullptr);
  pixels::ViewportImage image;
  auto errorOf = [&](auto change) {
    ViewRequest r = t.wall.request(t.coarse.x, t.coarse.y, 2);
    change(r);
    auto stats = renderer->render(r, image);
    return stats ? std::string() : stats.error().message();
  };
  EXPECT_EQ(errorOf([](ViewRequest& r) { r.deal_count = 0; }),
            "deal_count 0: a share is dealt to at least 1 renderer");
  EXPECT_EQ(errorOf([](ViewRequest& r) {
              r.deal_count = 3;
              r.deal_rank = 3;
            }),
            "deal_rank 3 is not below deal_count 3");
  EXPECT_EQ(errorOf([](ViewRequest& r) { r.deal_rank = 1; }),
            "deal_rank 1 is not below deal_count 1");
  EXPECT_EQ(errorOf([&](ViewRequest& r) {
              r.exclusions = {{t.fine, 1, 4, true}, {t.fine, 0}};
            }),
            "bad exclusion 1: scale 0, band_px 0 (scale >= 1, band_px >= 0)");
  EXPECT_EQ(errorOf([&](ViewRequest& r) {
              r.exclusions = {{t.fine, 2, -1, false}};
            }),
            "bad exclusion 0: scale 2, band_px -1 (scale >= 1, band_px >= 0)");
  EXPECT_EQ(errorOf([](ViewRequest& r) {
              r.deal_count = 3;
              r.deal_rank = 2;
            }),
            "");
}

// A level's cluster hierarchy dealt to kDealt renderers by dealHierarchy and written as prep
// writes it, once for the tests below.
constexpr uint32_t kDealt = 3;

struct DealtLevel {
  metawall::testing::TempDir dir;
  std::vector<std::string> paths;
  size_t clusters = 0;
};

const DealtLevel& dealtLevel() {
  static const std::unique_ptr<DealtLevel> level = [] {
    auto d = std::make_unique<DealtLevel>();
    const mesh::TriangleMesh& m = testing::syntheticMesh("engine", 30'000);
    auto h = mesh::buildClusterHierarchy(m, {});
    EXPECT_TRUE(h.ok()) << h.error().message();
    if (!h) return d;
    auto parts = mesh::dealHierarchy(m, *h, kDealt);
    EXPECT_TRUE(parts.ok()) << parts.error().message();
    if (!parts) return d;
    for (uint32_t r = 0; r < kDealt; ++r) {
      mesh::PartitionInfo info;
      info.wall_fingerprint = testing::kTestFingerprint;
      info.layout = mesh::kLayoutFoveated;
      info.level = 1;
      info.renderer_id = 4 + r;
      info.renderers_in_level = kDealt;
      info.level_triangles = h->triangleCount();
      d->paths.push_back(d->dir.file("level" + std::to_string(r) + ".mwpart"));
      auto s = mesh::writePartitionFile(d->paths.back(), (*parts)[r], info);
      EXPECT_TRUE(s.ok()) << s.error().message();
      d->clusters += (*parts)[r].clusters.size();
    }
    return d;
  }();
  return *level;
}

// (b) The level's files merged into one renderer (the data freed once uploaded) and drawn at
// deal_count n, ranks 0..n-1, depth-composite into its deal_count 1 image pixel for pixel, and
// into the composite of the original files' renders; in exact and cluster LOD, over the whole
// wall and in an off-centre scale-1 viewport, with a finer level's stencil or without.
TEST(Viewers, AMergedLevelDealtAtRunTimeCompositesIntoTheWholeLevel) {
  const DealtLevel& level = dealtLevel();
  ASSERT_EQ(level.paths.size(), kDealt);
  GlContext* context = testing::sharedContext();
  ASSERT_NE(context, nullptr);
  std::unique_ptr<PartitionRenderer> merged_renderer;
  {
    std::vector<mesh::PartitionFile> files;
    std::vector<mesh::PartitionView> views;
    for (const std::string& path : level.paths) {
      auto file = mesh::PartitionFile::open(path);
      ASSERT_TRUE(file.ok()) << file.error().message();
      files.push_back(std::move(*file));
    }
    for (const mesh::PartitionFile& f : files) views.push_back(f.view());
    auto merged = mesh::mergeDealtPartitions(views);
    ASSERT_TRUE(merged.ok()) << merged.error().message();
    auto made = PartitionRenderer::create(*context, merged->view(), {.level = 1});
    ASSERT_TRUE(made.ok()) << made.error().message();
    merged_renderer = std::move(*made);
  }  // the files and the merge are gone: the renderer holds its own copy
  ASSERT_EQ(merged_renderer->clusterCount(), level.clusters);
  EXPECT_EQ(merged_renderer->info().renderers_in_level, 1u);
  std::vector<std::unique_ptr<PartitionRenderer>> originals;
  for (const std::string& path : level.paths) {
    originals.push_back(testing::makeRenderer(path));
    ASSERT_NE(originals.back(), nullptr);
  }

  const testing::TestWall wall(testing::syntheticMesh("engine", 30'000));
  ViewRequest with_stencil = wall.wholeWall();
  with_stencil.higher_level_px = wall.rect(250, 200, 1);
  with_stencil.border_band_px = 4;
  for (const ViewRequest& base : {wall.wholeWall(), wall.request(250, 200, 1), with_stencil}) {
    uint64_t exact_triangles = 0;
    for (const LodMode lod : {LodMode::kExact, LodMode::kCluster}) {
      SCOPED_TRACE(::testing::Message()
                   << "viewport at " << base.placement.x << "," << base.placement.y << " scale "
                   << base.placement.scale << (base.higher_level_px.empty() ? "" : " stencilled")
                   << (lod == LodMode::kCluster ? " cluster LOD" : " exact"));
      ViewRequest request = base;
      request.lod = lod;
      request.tau_px = 4.0;
      const wall::Rect footprint =
          wall.rect(request.placement.x, request.placement.y, request.placement.scale);
      pixels::ViewportImage whole;
      auto whole_stats = merged_renderer->render(request, whole);
      ASSERT_TRUE(whole_stats.ok()) << whole_stats.error().message();
      ASSERT_GT(testing::drawnPixels(whole), size_t(request.width * request.height / 10));
      EXPECT_EQ(whole_stats->clusters_total, level.clusters);
      // The cut at tau 4 draws coarser clusters than depth 0: both kinds of cluster are dealt.
      if (lod == LodMode::kExact) {
        exact_triangles = whole_stats->triangles_drawn;
      } else {
        EXPECT_LT(whole_stats->triangles_drawn, exact_triangles);
      }
      const pixels::TileBuffer expected =
          compositeImages(std::span(&whole, 1), std::span(&request.placement, 1), footprint);

      for (const uint32_t n : {2u, kDealt, 7u}) {
        SCOPED_TRACE(::testing::Message() << "deal_count " << n);
        std::vector<pixels::ViewportImage> shares(n);
        uint64_t triangles = 0, band_triangles = 0, clusters_total = 0;
        for (uint32_t r = 0; r < n; ++r) {
          ViewRequest share = request;
          share.deal_count = n;
          share.deal_rank = r;
          auto stats = merged_renderer->render(share, shares[r]);
          ASSERT_TRUE(stats.ok()) << stats.error().message();
          triangles += stats->triangles_drawn;
          band_triangles += stats->band_triangles;
          clusters_total += stats->clusters_total;
        }
        // Culling, the cut and the stencil decide per cluster: the shares split the work exactly.
        EXPECT_EQ(triangles, whole_stats->triangles_drawn);
        EXPECT_EQ(band_triangles, whole_stats->band_triangles);
        EXPECT_EQ(clusters_total, level.clusters);
        const std::vector<pixels::ViewportPlacement> placements(n, request.placement);
        const pixels::TileBuffer composited = compositeImages(shares, placements, footprint);
        const testing::Comparison c = testing::compareColour(composited.rgba(), expected.rgba());
        const testing::Comparison d = testing::compareColour(composited.depth(), expected.depth());
        EXPECT_EQ(c.identical_fraction, 1.0) << "PSNR " << c.psnr_db << " dB";
        EXPECT_EQ(d.identical_fraction, 1.0);
      }

      std::vector<pixels::ViewportImage> files(kDealt);
      for (uint32_t r = 0; r < kDealt; ++r) {
        auto stats = originals[r]->render(request, files[r]);
        ASSERT_TRUE(stats.ok()) << stats.error().message();
      }
      const std::vector<pixels::ViewportPlacement> placements(kDealt, request.placement);
      const pixels::TileBuffer from_files = compositeImages(files, placements, footprint);
      const testing::Comparison c = testing::compareColour(from_files.rgba(), expected.rgba());
      const testing::Comparison d = testing::compareColour(from_files.depth(), expected.depth());
      EXPECT_EQ(c.identical_fraction, 1.0) << "PSNR " << c.psnr_db << " dB";
      EXPECT_EQ(d.identical_fraction, 1.0);
    }
  }
}

}  // namespace
}  // namespace metawall::render

// Sort-last exactness: a mesh dealt over k renderers and depth-composited by the
// compositor's code equals one renderer drawing the whole mesh in the same viewport, except
// where two triangles tie in depth.
#include <gtest/gtest.h>

#include <iostream>
#include <tuple>

#include "render_fixture.h"

namespace metawall::render {
namespace {

using testing::compareColour;
using testing::compositeImages;
using testing::renderFile;

constexpr uint64_t kTriangles = 30'000;

class SortLast : public ::testing::TestWithParam<std::tuple<uint32_t, uint32_t>> {};

TEST_P(SortLast, CompositedPartitionsEqualOneRendererDrawingTheWholeMesh) {
  const auto [renderers, cluster_size] = GetParam();
  const mesh::TriangleMesh& lod = testing::syntheticMesh("engine", kTriangles);
  metawall::testing::TempDir dir;
  const auto whole = testing::writePartitions(dir, lod, 1, 128, 0, 0, "whole");
  const auto parts = testing::writePartitions(dir, lod, renderers, cluster_size);
  ASSERT_EQ(parts.size(), renderers);
  const testing::TestWall wall(lod);

  // The whole wall at scale 3 (all of the model), and the fovea tile at scale 1 off-centre
  // (part of the model, clusters culled).
  for (const ViewRequest& request : {wall.wholeWall(), wall.request(250, 200, 1)}) {
    SCOPED_TRACE(::testing::Message()
                 << "viewport at " << request.placement.x << "," << request.placement.y << " scale "
                 << request.placement.scale);
    const wall::Rect footprint =
        wall.rect(request.placement.x, request.placement.y, request.placement.scale);
    pixels::ViewportImage reference;
    const RenderStats ref_stats = renderFile(whole[0], request, reference);
    ASSERT_GT(ref_stats.triangles_drawn, 0u);
    ASSERT_GT(testing::drawnPixels(reference), size_t(request.width * request.height / 10));

    std::vector<pixels::ViewportImage> images(renderers);
    std::vector<pixels::ViewportPlacement> placements(renderers, request.placement);
    uint64_t triangles = 0;
    for (uint32_t r = 0; r < renderers; ++r) {
      triangles += renderFile(parts[r], request, images[r]).triangles_drawn;
    }
    EXPECT_GT(triangles, 0u);
    const pixels::TileBuffer expected =
        compositeImages(std::span(&reference, 1), std::span(&request.placement, 1), footprint);
    const pixels::TileBuffer composited = compositeImages(images, placements, footprint);
    const testing::Comparison c = compareColour(composited.rgba(), expected.rgba());
    std::cout << "[ sort-last ] k=" << renderers << " cluster " << cluster_size << " scale "
              << request.placement.scale << ": " << 100.0 * c.identical_fraction
              << "% identical, PSNR " << c.psnr_db << " dB\n";
    EXPECT_GE(c.identical_fraction, 0.999) << "PSNR " << c.psnr_db << " dB";
    EXPECT_GE(c.psnr_db, 50.0) << "identical " << c.identical_fraction;
    const testing::Comparison d = compareColour(composited.depth(), expected.depth());
    EXPECT_GE(d.identical_fraction, 0.999);
  }
}

INSTANTIATE_TEST_SUITE_P(RenderersAndClusterSizes, SortLast,
                         ::testing::Combine(::testing::Values(1u, 2u, 7u),
                                            ::testing::Values(1u, 128u)),
                         [](const auto& param_info) {
                           return "k" + std::to_string(std::get<0>(param_info.param)) + "_cluster" +
                                  std::to_string(std::get<1>(param_info.param));
                         });

}  // namespace
}  // namespace metawall::render

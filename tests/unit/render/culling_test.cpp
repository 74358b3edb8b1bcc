// Cluster culling (libs/mesh culling.h): the pure tests, and the property that makes culling
// safe: a culled render equals the unculled one pixel for pixel.
#include "metawall/mesh/culling.h"

#include <gtest/gtest.h>

#include <iostream>

#include <glm/gtc/matrix_transform.hpp>

#include "render_fixture.h"

namespace metawall::render {
namespace {

// glFrustum(-1, 1, -1, 1, 1, 10): the eye at the origin looking down -z.
glm::dmat4 testProjection() {
  return glm::frustum(-1.0, 1.0, -1.0, 1.0, 1.0, 10.0);
}

TEST(Culling, FrustumPlanesKeepPointsInsideAndRejectPointsOutside) {
  const mesh::FrustumPlanes f = mesh::frustumPlanes(testProjection());
  EXPECT_FALSE(mesh::sphereOutside(f, {0, 0, -5}, 0.0));
  EXPECT_TRUE(mesh::sphereOutside(f, {0, 0, -0.5}, 0.1));  // before the near plane
  EXPECT_TRUE(mesh::sphereOutside(f, {0, 0, -11}, 0.5));   // past the far plane
  EXPECT_TRUE(mesh::sphereOutside(f, {-6, 0, -5}, 0.5));   // left of the left plane (x = z/1)
  EXPECT_FALSE(mesh::sphereOutside(f, {-6, 0, -5}, 1.0));  // but reaches into the frustum
  EXPECT_TRUE(mesh::sphereOutside(f, {0, 7, -5}, 1.0));    // above the top plane
}

TEST(Culling, PlanesFollowTheModelView) {
  // The model moved 20 units to the right: a point at the model's origin lies outside.
  const glm::dmat4 mv = glm::translate(glm::dmat4(1.0), glm::dvec3(20, 0, -5));
  const mesh::FrustumPlanes f = mesh::frustumPlanes(testProjection() * mv);
  EXPECT_TRUE(mesh::sphereOutside(f, {0, 0, 0}, 1.0));
  EXPECT_FALSE(mesh::sphereOutside(f, {-20, 0, 0}, 1.0));
}

TEST(Culling, BoxOutsideOnlyWhenEveryCornerIsOutsideOnePlane) {
  const mesh::FrustumPlanes f = mesh::frustumPlanes(testProjection());
  EXPECT_FALSE(mesh::boxOutside(f, {-0.5, -0.5, -6}, {0.5, 0.5, -4}));
  EXPECT_TRUE(mesh::boxOutside(f, {8, -0.5, -6}, {9, 0.5, -4}));
  EXPECT_FALSE(mesh::boxOutside(f, {5, -0.5, -6}, {9, 0.5, -4}));  // straddles the right plane
  EXPECT_TRUE(mesh::boxOutside(f, {-1, -1, 1}, {1, 1, 2}));        // behind the eye
}

TEST(Culling, NormalConeCullsOnlyClustersFacingAway) {
  const glm::dvec3 eye(0, 0, 0);
  // Normals pointing away from the eye (down -z), within 60 degrees of the axis.
  EXPECT_TRUE(mesh::coneBackfacing({0, 0, -5}, {0, 0, -1}, 0.5, eye));
  // Towards the eye: visible.
  EXPECT_FALSE(mesh::coneBackfacing({0, 0, -5}, {0, 0, 1}, 0.5, eye));
  // Seen from the side, beyond the cone: visible.
  EXPECT_FALSE(mesh::coneBackfacing({5, 0, -0.1}, {0, 0, -1}, 0.5, eye));
  // A cutoff of 1 (normals spread too far), a zero axis, an eye on the apex: never culled.
  EXPECT_FALSE(mesh::coneBackfacing({0, 0, -5}, {0, 0, -1}, 1.0, eye));
  EXPECT_FALSE(mesh::coneBackfacing({0, 0, -5}, {0, 0, 0}, 0.5, eye));
  EXPECT_FALSE(mesh::coneBackfacing(eye, {0, 0, -1}, 0.5, eye));
}

TEST(Culling, CullClustersMergesAdjacentVisibleClustersIntoRanges) {
  auto cluster = [](uint32_t first, uint32_t count, float x) {
    mesh::ClusterRecord c{};
    c.first_triangle = first;
    c.triangle_count = count;
    c.bounds_min = {x - 0.1f, -0.1f, -5.1f};
    c.bounds_max = {x + 0.1f, 0.1f, -4.9f};
    c.sphere_center = {x, 0, -5};
    c.sphere_radius = 0.2f;
    c.cone_cutoff = 1.0f;
    return c;
  };
  // Clusters 0, 1 and 3 inside, 2 far to the right (outside).
  const std::vector<mesh::ClusterRecord> clusters = {cluster(0, 10, 0), cluster(10, 5, 0.5f),
                                                     cluster(15, 7, 50), cluster(22, 3, -0.5f)};
  const mesh::CullView view = mesh::makeCullView(testProjection(), glm::dmat4(1.0));
  std::vector<mesh::TriangleRange> ranges;
  const mesh::CullResult r = mesh::cullClusters(clusters, &view, ranges);
  EXPECT_EQ(r.clusters_visible, 3u);
  EXPECT_EQ(r.triangles_visible, 18u);
  ASSERT_EQ(ranges.size(), 2u);
  EXPECT_EQ(ranges[0].first_triangle, 0u);
  EXPECT_EQ(ranges[0].triangle_count, 15u);
  EXPECT_EQ(ranges[1].first_triangle, 22u);
  EXPECT_EQ(ranges[1].triangle_count, 3u);
  // Without a view everything is kept, as one range.
  const mesh::CullResult all = mesh::cullClusters(clusters, nullptr, ranges);
  EXPECT_EQ(all.clusters_visible, 4u);
  ASSERT_EQ(ranges.size(), 1u);
  EXPECT_EQ(ranges[0].triangle_count, 25u);
}

// Every tile of the 3x3 wall at scale 1, from two sides and zoomed in: culled == unculled, and
// the fraction of clusters drawn per tile is reported.
TEST(Culling, CulledRenderEqualsUnculledRenderAndReportsClustersDrawnPerTile) {
  const mesh::TriangleMesh& lod = testing::syntheticMesh("skeleton", 40'000);
  metawall::testing::TempDir dir;
  const auto paths = testing::writePartitions(dir, lod, 1, 64);
  auto renderer = testing::makeRenderer(paths[0]);
  ASSERT_NE(renderer, nullptr);

  for (auto [yaw, zoom] : {std::pair{30.0, 1.0}, std::pair{200.0, 1.0}, std::pair{-60.0, 2.5}}) {
    const testing::TestWall wall(lod, yaw, zoom);
    double fraction_sum = 0, box_pixels = 0, viewport_pixels = 0;
    for (int row = 0; row < 3; ++row) {
      for (int col = 0; col < 3; ++col) {
        SCOPED_TRACE(::testing::Message()
                     << "yaw " << yaw << " zoom " << zoom << " tile " << col << "," << row);
        const wall::Rect tile = wall.geometry.tileRect(col, row);
        ViewRequest request = wall.request(tile.x, tile.y, 1);
        pixels::ViewportImage culled, unculled;
        auto with = renderer->render(request, culled);
        ASSERT_TRUE(with.ok()) << with.error().message();
        request.cull = false;
        auto without = renderer->render(request, unculled);
        ASSERT_TRUE(without.ok()) << without.error().message();
        // Only the culled render's drawn box was cleared and read back; the unculled one's is
        // the whole viewport (the paper's method).
        const pixels::PixelBox box = culled.drawnBox();
        EXPECT_EQ(unculled.drawnBox(), (pixels::PixelBox{0, 0, request.width, request.height}));
        box_pixels += static_cast<double>(box.x1 - box.x0) * (box.y1 - box.y0);
        viewport_pixels += static_cast<double>(request.width) * request.height;
        EXPECT_EQ(without->clusters_drawn, without->clusters_total);
        EXPECT_LE(with->clusters_drawn, with->clusters_total);
        ASSERT_TRUE(
            std::equal(culled.rgba().begin(), culled.rgba().end(), unculled.rgba().begin()));
        ASSERT_TRUE(
            std::equal(culled.depth().begin(), culled.depth().end(), unculled.depth().begin()));
        fraction_sum += double(with->clusters_drawn) / double(with->clusters_total);
      }
    }
    const double mean = fraction_sum / 9;
    std::cout << "[ culling ] yaw " << yaw << " zoom " << zoom << ": " << 100.0 * mean
              << "% of clusters drawn per tile of a 3x3 wall (mean over the 9 tiles)\n";
    ::testing::Test::RecordProperty("clusters_drawn_percent_yaw" + std::to_string(int(yaw)),
                                    std::to_string(100.0 * mean));
    // A tile sees about a ninth of the model's screen area and about half its clusters face
    // away: far fewer than all clusters are drawn.
    EXPECT_LT(mean, 0.6);
    // ... and the drawn boxes hold less than the tiles: the model does not fill every tile.
    std::cout << "[ culling ] drawn boxes: " << 100.0 * box_pixels / viewport_pixels
              << "% of the tiles' pixels\n";
    EXPECT_LT(box_pixels, viewport_pixels);
  }
}

// With a finer level inside (its interior stencilled, its band pushed back) and this level's own
// checkerboard band, culling also skips clusters that project into the interior and draws the
// band pass only for clusters reaching the band: still pixel-identical to the unculled render.
TEST(Culling, CulledRenderEqualsUnculledRenderWithStencilAndSeams) {
  const mesh::TriangleMesh& lod = testing::syntheticMesh("engine", 30'000);
  metawall::testing::TempDir dir;
  const auto paths = testing::writePartitions(dir, lod, 1, 32);
  for (double zoom : {1.0, 2.0}) {
    const testing::TestWall wall(lod, 40.0, zoom);
    ViewRequest request = wall.request(100, 70, 2);
    request.higher_level_px = wall.rect(250, 190, 1);
    request.border_band_px = 4;
    request.own_border_band_px = 4;
    pixels::ViewportImage culled, unculled;
    const RenderStats with = testing::renderFile(paths[0], request, culled);
    request.cull = false;
    const RenderStats without = testing::renderFile(paths[0], request, unculled);
    EXPECT_LT(with.clusters_drawn, without.clusters_drawn);
    EXPECT_LT(with.triangles_drawn, without.triangles_drawn);
    // Unculled, pass 1 draws the whole partition and pass 2 only the clusters reaching the
    // finer level's band, not the whole partition again.
    EXPECT_GE(without.triangles_drawn, lod.triangleCount());
    EXPECT_LT(without.triangles_drawn, lod.triangleCount() * 3 / 2);
    EXPECT_GT(testing::drawnPixels(culled), 1000u);
    EXPECT_TRUE(std::equal(culled.rgba().begin(), culled.rgba().end(), unculled.rgba().begin()))
        << "zoom " << zoom;
    EXPECT_TRUE(std::equal(culled.depth().begin(), culled.depth().end(), unculled.depth().begin()))
        << "zoom " << zoom;
  }
}

// A renderer whose share lies outside its viewport skips GL altogether: the image is all vacant,
// as the unculled render through GL leaves it, and the next frame with the model in view is drawn
// as if the empty one had not happened.
TEST(Culling, NothingInViewGivesAVacantImageWithoutDrawingAndTheNextFrameIsUnaffected) {
  const mesh::TriangleMesh& lod = testing::syntheticMesh("skeleton", 20'000);
  metawall::testing::TempDir dir;
  const auto paths = testing::writePartitions(dir, lod, 1, 64);
  auto renderer = testing::makeRenderer(paths[0]);
  ASSERT_NE(renderer, nullptr);

  const testing::TestWall wall(lod, 30.0, 1.0);
  ViewRequest in_view = wall.request(wall.geometry.tile_width_px, wall.geometry.tile_height_px, 1);
  in_view.own_border_band_px = 4;
  ViewRequest aside = in_view;  // the model moved two walls' widths to the right
  aside.model_view = glm::translate(glm::dmat4(1.0), glm::dvec3(2 * wall.geometry.width_m, 0, 0)) *
                     in_view.model_view;

  pixels::ViewportImage first, empty, unculled_empty, again;
  ASSERT_TRUE(renderer->render(in_view, first).ok());
  ASSERT_GT(testing::drawnPixels(first), 1000u);
  auto skipped = renderer->render(aside, empty);
  ASSERT_TRUE(skipped.ok()) << skipped.error().message();
  EXPECT_EQ(skipped->clusters_drawn, 0u);
  EXPECT_EQ(skipped->triangles_drawn, 0u);
  EXPECT_EQ(skipped->readback_ms, 0.0);  // nothing was read back
  EXPECT_EQ(testing::drawnPixels(empty), 0u);
  aside.cull = false;  // every cluster through GL, all clipped away
  ASSERT_TRUE(renderer->render(aside, unculled_empty).ok());
  EXPECT_TRUE(std::equal(empty.rgba().begin(), empty.rgba().end(), unculled_empty.rgba().begin()));
  EXPECT_TRUE(
      std::equal(empty.depth().begin(), empty.depth().end(), unculled_empty.depth().begin()));
  ASSERT_TRUE(renderer->render(in_view, again).ok());
  EXPECT_TRUE(std::equal(first.rgba().begin(), first.rgba().end(), again.rgba().begin()));
  EXPECT_TRUE(std::equal(first.depth().begin(), first.depth().end(), again.depth().begin()));
}

}  // namespace
}  // namespace metawall::render

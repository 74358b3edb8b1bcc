// Golden images (tests/golden/): the synthetic skeleton seen on the whole test wall at full
// resolution, shaded, and by renderer (dealt over three renderers and depth-composited), and two
// coloured isosurfaces of one volume as metawall-prep writes them, against PNGs made by
// tests/golden/regenerate.sh. The tolerance absorbs rasterizer differences at edges
// (another Mesa, another GPU): PSNR >= 35 dB and >= 97% of pixels within 3 levels per channel.
// METAWALL_REGENERATE_GOLDEN=1 writes the PNGs instead of comparing (what regenerate.sh does).
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>

#include "metawall/scanout/png_io.h"
#include "pipeline.h"
#include "render_fixture.h"

namespace metawall::render {
namespace {

constexpr double kMinPsnrDb = 35.0;
constexpr double kMinCloseFraction = 0.97;
constexpr int kCloseLevels = 3;

// The whole wall at scale 1 (576 x 432), as fullres mode draws it.
ViewRequest fullWall(const testing::TestWall& wall) {
  ViewRequest r;
  r.width = wall.geometry.widthPx();
  r.height = wall.geometry.heightPx();
  r.placement = {0, 0, 1};
  r.frustum =
      wall::subFrustum(wall.geometry, wall.geometry.planeRect(), wall.near_plane, wall.far_plane);
  r.model_view = wall.model_view;
  return r;
}

void checkGolden(const std::string& name, const pixels::TileBuffer& image) {
  const std::filesystem::path golden = std::filesystem::path(METAWALL_GOLDEN_DIR) / name;
  const char* regenerate = std::getenv("METAWALL_REGENERATE_GOLDEN");
  if (regenerate != nullptr && std::string(regenerate) == "1") {
    const auto bytes = std::as_bytes(image.rgba());
    auto s = scanout::writePngAtomic(
        golden, image.width(), image.height(),
        std::span(reinterpret_cast<const uint8_t*>(bytes.data()), bytes.size()),
        size_t(image.width()) * 4, {.drop_alpha = true, .compression_level = 9});
    ASSERT_TRUE(s.ok()) << s.error().message();
    std::cout << "wrote " << golden << "\n";
    return;
  }
  auto png = scanout::readPng(golden);
  ASSERT_TRUE(png.ok()) << png.error().message() << " (tests/golden/regenerate.sh makes it)";
  ASSERT_EQ(png->width, image.width());
  ASSERT_EQ(png->height, image.height());
  size_t close = 0;
  double sq = 0;
  const size_t n = size_t(image.width()) * image.height();
  for (int y = 0; y < image.height(); ++y) {
    for (int x = 0; x < image.width(); ++x) {
      // The golden PNG is RGB: compare R, G, B.
      const uint32_t a = image.rgbaAt(x, y), b = png->pixel(x, y);
      int worst = 0;
      for (int ch = 0; ch < 3; ++ch) {
        const int d = int((a >> (8 * ch)) & 0xFF) - int((b >> (8 * ch)) & 0xFF);
        worst = std::max(worst, std::abs(d));
        sq += double(d) * d;
      }
      close += worst <= kCloseLevels;
    }
  }
  const double mse = sq / (3.0 * double(n));
  const double psnr = mse == 0 ? INFINITY : 10 * std::log10(255.0 * 255.0 / mse);
  EXPECT_GE(psnr, kMinPsnrDb) << name;
  EXPECT_GE(double(close) / double(n), kMinCloseFraction) << name;
}

class Golden : public ::testing::Test {
 protected:
  const mesh::TriangleMesh& lod_ = testing::syntheticMesh("skeleton", 60'000);
  testing::TestWall wall_{lod_, 25.0, 1.4};
  metawall::testing::TempDir dir_;
};

TEST_F(Golden, ShadedSkeletonMatchesGoldenImage) {
  const auto paths = testing::writePartitions(dir_, lod_, 1, 128);
  const ViewRequest request = fullWall(wall_);
  pixels::ViewportImage image;
  ASSERT_GT(testing::renderFile(paths[0], request, image).triangles_drawn, 0u);
  const pixels::TileBuffer tile = testing::compositeImages(
      std::span(&image, 1), std::span(&request.placement, 1), wall_.geometry.planeRect());
  checkGolden("skeleton_shaded.png", tile);
}

TEST_F(Golden, ByRendererSkeletonMatchesGoldenImage) {
  const auto paths = testing::writePartitions(dir_, lod_, 3, 128);
  std::vector<pixels::ViewportImage> images(3);
  std::vector<pixels::ViewportPlacement> placements(3);
  for (uint32_t r = 0; r < 3; ++r) {
    ViewRequest request = fullWall(wall_);
    request.colour = ColourMode::kByRenderer;
    request.renderer_id = r;
    placements[r] = request.placement;
    ASSERT_GT(testing::renderFile(paths[r], request, images[r]).triangles_drawn, 0u);
  }
  const pixels::TileBuffer tile =
      testing::compositeImages(images, placements, wall_.geometry.planeRect());
  checkGolden("skeleton_by_renderer.png", tile);
}

// Head-tracked perspective: the viewer's head 50 cm left of the wall's normal. The eye moves, the
// model stays where it is in front of the wall (wall::computeFrameView moves the model-view by the
// eye's offset and draws each viewport's sub-frustum from the eye): the skeleton is seen from
// the left, and differs from the centred view far beyond the tolerance.
TEST_F(Golden, HeadMovedLeftMatchesGoldenImageAndDiffersFromTheCentredView) {
  const auto paths = testing::writePartitions(dir_, lod_, 1, 128);
  ViewRequest request = fullWall(wall_);
  const glm::dvec3 eye(-0.5, 0.0, wall_.geometry.viewer_distance_m);
  request.model_view[3] -= glm::dvec4(eye - wall::defaultEye(wall_.geometry), 0.0);
  request.frustum = wall::subFrustum(wall_.geometry, wall_.geometry.planeRect(), wall_.near_plane,
                                     wall_.far_plane, eye);
  pixels::ViewportImage image;
  ASSERT_GT(testing::renderFile(paths[0], request, image).triangles_drawn, 0u);
  const pixels::TileBuffer tile = testing::compositeImages(
      std::span(&image, 1), std::span(&request.placement, 1), wall_.geometry.planeRect());
  checkGolden("skeleton_head_left.png", tile);

  pixels::ViewportImage centred_image;
  const ViewRequest centred = fullWall(wall_);
  ASSERT_GT(testing::renderFile(paths[0], centred, centred_image).triangles_drawn, 0u);
  const pixels::TileBuffer centred_tile = testing::compositeImages(
      std::span(&centred_image, 1), std::span(&centred.placement, 1), wall_.geometry.planeRect());
  size_t differ = 0;
  for (int y = 0; y < tile.height(); ++y) {
    for (int x = 0; x < tile.width(); ++x) differ += tile.rgbaAt(x, y) != centred_tile.rgbaAt(x, y);
  }
  EXPECT_GT(double(differ) / (double(tile.width()) * tile.height()), 0.05)
      << "a head 50 cm to the left must change the image";
}

// Two isosurfaces of one volume, as a user asks metawall-prep for them: a float volume with a ball
// of +200 on the left and a smaller one of -200 on the right (0 elsewhere, ramps at the edges), so
// --iso 100 finds only the left ball and --iso -100 only the right one. The fullres layout's six
// partitions (the demo wall's renderers) are drawn over the whole test wall and depth-composited:
// bone on the left, skin on the right, each shaded in its own colour.
TEST_F(Golden, TwoColouredIsosurfacesOfOneVolumeMatchGoldenImage) {
  const int nx = 60, ny = 30, nz = 30;
  std::vector<float> voxels(static_cast<size_t>(nx * ny * nz), 0.0f);
  for (int z = 0; z < nz; ++z) {
    for (int y = 0; y < ny; ++y) {
      for (int x = 0; x < nx; ++x) {
        // A ramp 4 voxels wide across each ball's radius, so the surfaces come out smooth.
        const auto ball = [&](double cx, double radius) {
          return std::clamp((radius - std::hypot(x - cx, y - 15.0, z - 15.0)) / 4 + 0.5, 0.0, 1.0);
        };
        voxels[static_cast<size_t>(x + nx * (y + ny * z))] =
            static_cast<float>(200 * ball(16, 10) - 200 * ball(45, 7));
      }
    }
  }
  const std::string volume = dir_.file("two.raw");
  std::ofstream(volume, std::ios::binary)
      .write(reinterpret_cast<const char*>(voxels.data()),
             static_cast<std::streamsize>(voxels.size() * sizeof(float)));
  prep::PrepOptions options;
  options.wall_path = std::string(METAWALL_SOURCE_DIR) + "/deploy/walls/demo-3x3.textproto";
  options.out_dir = dir_.file("out");
  options.source = prep::PrepOptions::Source::kVolume;
  options.volume_path = volume;
  options.dims = {nx, ny, nz};
  options.voxel_type = "f32";
  for (const char* iso : {"100:bone=#e8dcc8", "-100:skin=#c08060"}) {
    auto surface = prep::parseIsoSurface(iso);
    ASSERT_TRUE(surface.ok()) << surface.error().message();
    options.isos.push_back(*surface);
  }
  options.quiet = true;
  auto manifest = prep::runPrep(options);
  ASSERT_TRUE(manifest.ok()) << manifest.error().message();

  // The model is placed on the test wall by the bounds of the whole surface (every partition's).
  std::vector<std::string> paths;
  mesh::TriangleMesh all;
  for (uint32_t r = 0; r < 6; ++r) {
    paths.push_back(options.out_dir + "/" + prep::partitionFileName(wall::ViewMode::kFullres, r));
    auto part = mesh::PartitionFile::open(paths.back());
    ASSERT_TRUE(part.ok()) << part.error().message();
    ASSERT_EQ(part->view().colors.size(), part->view().positions.size()) << paths.back();
    all.positions.insert(all.positions.end(), part->view().positions.begin(),
                         part->view().positions.end());
  }
  const testing::TestWall wall(all, 20.0, 1.4);
  std::vector<pixels::ViewportImage> images(paths.size());
  std::vector<pixels::ViewportPlacement> placements(paths.size());
  for (size_t r = 0; r < paths.size(); ++r) {
    ViewRequest request = fullWall(wall);
    placements[r] = request.placement;
    testing::renderFile(paths[r], request, images[r]);
  }
  const pixels::TileBuffer tile =
      testing::compositeImages(images, placements, wall.geometry.planeRect());
  checkGolden("isosurfaces_bone_skin.png", tile);

  // Beyond the tolerance: bone's hue (red above blue, little saturation) on the left, skin's
  // (red well above blue) on the right, both drawn.
  size_t bone = 0, skin = 0, wrong = 0;
  for (int y = 0; y < tile.height(); ++y) {
    for (int x = 0; x < tile.width(); ++x) {
      const uint32_t p = tile.rgbaAt(x, y);
      const int red = int(p & 0xFF), blue = int((p >> 16) & 0xFF);
      if (red < 40) continue;  // the background, or a surface's dark rim
      const bool right = x >= tile.width() / 2;
      (right ? skin : bone) += 1;
      wrong += (red > blue + red / 4) != right;
    }
  }
  EXPECT_EQ(wrong, 0u) << "of " << bone + skin << " lit pixels";
  EXPECT_GT(bone, size_t(tile.width()) * tile.height() / 50);
  EXPECT_GT(skin, size_t(tile.width()) * tile.height() / 100);
}

}  // namespace
}  // namespace metawall::render

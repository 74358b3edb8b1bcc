// Correctness of foveation: the same frame-locked gaze script drives a foveated
// run and a `--mode fullres` run (every renderer its share of the full LOD over the whole wall at
// s = 1); in every frame the fovea — the level-0 viewport less its border band on its inner
// sides, where level 0 draws only a checkerboard (along the wall's edge there is no band) — of
// the foveated stitched frame equals the full-resolution frame pixel for pixel. Each ring (level
// k's viewport less level k-1's) is reported as PSNR and SSIM against that reference.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdlib>

#include <fmt/format.h>

#include "metawall/pixels/image_compare.h"
#include "stack_support.h"

namespace metawall::testing {
namespace {

namespace fs = std::filesystem;
using namespace std::chrono_literals;
using nlohmann::json;

std::vector<double> row(double gx, double gy, double angle, double zoom) {
  const double c = std::cos(angle), s = std::sin(angle);
  return {gx, gy, c, s, -s, c, 0.3, 0.3, zoom};
}

// Both LODs: the exact one (each level's discrete LOD; the fovea draws the full mesh) and the
// cluster cut (the fovea and fullres draw the same cut of level 0's hierarchy: the cut depends
// only on each cluster and on the pixels per unit, which are the wall's in both modes).
class FoveatedStack : public ::testing::TestWithParam<const char*> {};

TEST_P(FoveatedStack, FoveaEqualsTheFullResolutionFrameOfTheSameView) {
  if (!haveStackBinaries()) GTEST_SKIP() << "the stack's programs are not all built (build/bin)";
  const std::string lod = GetParam();
  // The triangle budget at its largest: the fovea then draws tau's cut, as fullres does (with a
  // budget of one triangle per pixel this model's cut would be coarsened in the fovea only).
  const StackData data = makeStackData(128, 96, 20000, "max_triangles_per_px: 64\n");
  ASSERT_TRUE(data.error.empty()) << data.error;
  // The gaze on the model: centred, off centre, and with the fovea clamped at the top and the
  // bottom edge of the wall (the model stood up: its z axis down the wall); turned and zoomed in.
  const std::vector<std::vector<double>> rows = {
      row(0.5, 0.5, 0, 1.0), row(0.45, 0.3, 0.3, 1.5), row(0.5, 0.62, -0.2, 1.3),
      row(0.5, 0.1, 0.2, 2.2), std::vector<double>{0.5, 0.9, 1, 0, 0, 0.3, 0, -1, 1.2}};
  const auto script = writeFile(data.dir->file("gaze.csv"), gazeScriptText(rows));
  const fs::path fov_out = data.dir->path() / "foveated";
  const fs::path full_out = data.dir->path() / "fullres";
  ASSERT_NO_FATAL_FAILURE(runFoveatedAndFullres(data, script, lod, fov_out, full_out));
  const json fov = readStatsJson(fov_out);
  const json full = readStatsJson(full_out);
  ASSERT_FALSE(fov.is_discarded());
  ASSERT_FALSE(full.is_discarded());
  EXPECT_EQ(full["mode"], "fullres");
  ASSERT_EQ(fov["frames"].size(), rows.size());
  ASSERT_EQ(full["frames"].size(), rows.size());

  const int band = static_cast<int>(data.wall_file.border_band_px());
  for (size_t i = 0; i < rows.size(); ++i) {
    const uint64_t n = i + 1;
    SCOPED_TRACE(fmt::format("frame {}", n));
    const json& f = fov["frames"][i];
    ASSERT_EQ(f["number"], n);
    ASSERT_EQ(full["frames"][i]["number"], n);
    EXPECT_EQ(f["lod"], lod);
    EXPECT_EQ(full["frames"][i]["lod"], lod);
    EXPECT_FALSE(f["degraded"].get<bool>());
    EXPECT_FALSE(full["frames"][i]["degraded"].get<bool>());
    // Both runs saw the same gaze for this frame.
    EXPECT_EQ(f["gaze_px"], full["frames"][i]["gaze_px"]);
    auto a = wallFrame(fov_out, data.geometry, n);
    auto b = wallFrame(full_out, data.geometry, n);
    ASSERT_TRUE(a && b);

    std::vector<wall::Rect> levels;
    for (const json& v : f["viewports"]) levels.push_back(viewportRect(v));
    ASSERT_EQ(levels.size(), 3u);
    // The fovea less its seam band on its inner sides must equal the full-resolution frame
    // exactly, right up to the wall's edge where it lies on one.
    const wall::Rect exact = lessInnerBand(levels[0], band, data.geometry);
    auto c = pixels::compareImages(viewOf(*a), viewOf(*b), {exact, {}});
    ASSERT_TRUE(c) << c.error().message();
    // Not vacuous: the model covers a good part of the fovea in the reference.
    size_t model_px = 0;
    const uint32_t background = b->pixel(0, 0);
    for (int y = exact.y; y < exact.bottom(); ++y) {
      for (int x = exact.x; x < exact.right(); ++x) model_px += b->pixel(x, y) != background;
    }
    EXPECT_GT(model_px, c->pixels / 20) << "the model is hardly in the fovea";
    // Level 0 draws with the whole wall's projection on a plane-sized framebuffer
    // (render::ViewRequest::plane_frustum), so its pixels are the full-resolution render's.
    EXPECT_EQ(c->differing, 0u) << "fovea " << exact.x << "," << exact.y << " " << exact.width
                                << "x" << exact.height << ": " << c->differing << " of "
                                << c->pixels << " pixels differ";
    std::string rings;
    for (size_t k = 1; k < levels.size(); ++k) {
      auto r = pixels::compareImages(viewOf(*a), viewOf(*b), {levels[k], levels[k - 1]});
      ASSERT_TRUE(r) << r.error().message();
      rings += fmt::format("  ring {}: PSNR {:.2f} dB, SSIM {:.4f} ({} px, {} differ)", k,
                           r->psnr_db, r->ssim, r->pixels, r->differing);
    }
    fmt::print("frame {}: fovea {} px compared exactly ({} on the model): {} differ{}\n", n,
               c->pixels, model_px, c->differing, rings);
  }
}

INSTANTIATE_TEST_SUITE_P(Lod, FoveatedStack, ::testing::Values("cluster", "exact"),
                         [](const ::testing::TestParamInfo<const char*>& p) {
                           return std::string(p.param);
                         });

}  // namespace
}  // namespace metawall::testing

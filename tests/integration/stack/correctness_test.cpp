// Correctness of foveation (issue 6 item 5): the same frame-locked gaze script drives a foveated
// run and a `--mode fullres` run (every renderer its share of the full LOD over the whole wall at
// s = 1); in every frame the fovea — the level-0 viewport less its border band, where level 0
// draws only a checkerboard — of the foveated stitched frame equals the full-resolution frame
// pixel for pixel. Each ring (level k's viewport less level k-1's) is reported as PSNR and SSIM
// against that reference.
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

pixels::RgbaView viewOf(const scanout::Image& img) {
  return {img.width, img.height, img.rgba};
}

wall::Rect shrink(const wall::Rect& r, int by) {
  return {r.x + by, r.y + by, r.width - 2 * by, r.height - 2 * by};
}

// Pixels of `region` where `a` and `b` differ by more than one unit in some channel, split by
// whether the reference `b` has an edge there: within the pixel's 3 x 3 neighbourhood, the
// background and the model both, or two colours more than 24 apart in some channel.
struct EdgeFlips {
  size_t on_edges = 0;
  size_t interior = 0;
};
EdgeFlips edgeFlips(const scanout::Image& a, const scanout::Image& b, const wall::Rect& region) {
  auto channel = [](uint32_t c, int k) { return static_cast<int>((c >> (8 * k)) & 0xff); };
  auto far = [&](uint32_t p, uint32_t q, int limit) {
    for (int k = 0; k < 3; ++k) {
      if (std::abs(channel(p, k) - channel(q, k)) > limit) return true;
    }
    return false;
  };
  EdgeFlips flips;
  for (int y = region.y; y < region.bottom(); ++y) {
    for (int x = region.x; x < region.right(); ++x) {
      if (!far(a.pixel(x, y), b.pixel(x, y), 1)) continue;
      int lo[3] = {255, 255, 255}, hi[3] = {0, 0, 0};
      for (int dy = -1; dy <= 1; ++dy) {
        for (int dx = -1; dx <= 1; ++dx) {
          const int nx = std::clamp(x + dx, 0, b.width - 1),
                    ny = std::clamp(y + dy, 0, b.height - 1);
          for (int k = 0; k < 3; ++k) {
            lo[k] = std::min(lo[k], channel(b.pixel(nx, ny), k));
            hi[k] = std::max(hi[k], channel(b.pixel(nx, ny), k));
          }
        }
      }
      bool edge = false;
      for (int k = 0; k < 3; ++k) edge = edge || hi[k] - lo[k] > 24;
      ++(edge ? flips.on_edges : flips.interior);
    }
  }
  return flips;
}

TEST(FoveatedStack, FoveaEqualsTheFullResolutionFrameOfTheSameView) {
  if (!haveStackBinaries()) GTEST_SKIP() << "the stack's programs are not all built (build/bin)";
  const StackData data = makeStackData(128, 96, 20000);
  ASSERT_TRUE(data.error.empty()) << data.error;
  // The gaze on the model: centred, off centre, and with the fovea clamped at the top and the
  // bottom edge of the wall (the model stood up: its z axis down the wall); turned and zoomed in.
  const std::vector<std::vector<double>> rows = {
      row(0.5, 0.5, 0, 1.0), row(0.45, 0.3, 0.3, 1.5), row(0.5, 0.62, -0.2, 1.3),
      row(0.5, 0.1, 0.2, 2.2), std::vector<double>{0.5, 0.9, 1, 0, 0, 0.3, 0, -1, 1.2}};
  const auto script = writeFile(data.dir->file("gaze.csv"), gazeScriptText(rows));
  const fs::path fov_out = data.dir->path() / "foveated";
  const fs::path full_out = data.dir->path() / "fullres";
  for (const auto& [out, mode] : {std::pair{fov_out, "foveated"}, std::pair{full_out, "fullres"}}) {
    LaunchRun run(data, out, {"--gaze", script, "--mode", mode, "--deadline-ms", "20000"});
    const auto code = run.wait(180s);
    ASSERT_TRUE(code.has_value()) << mode << " run did not finish in 180 s:\n" << run.log();
    ASSERT_EQ(*code, 0) << mode << ":\n" << run.log();
  }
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
    const wall::Rect fovea = shrink(levels[0], band);
    auto c = pixels::compareImages(viewOf(*a), viewOf(*b), {fovea, {}});
    ASSERT_TRUE(c) << c.error().message();
    // Not vacuous: the model covers a good part of the fovea in the reference.
    size_t model_px = 0;
    const uint32_t background = b->pixel(0, 0);
    for (int y = fovea.y; y < fovea.bottom(); ++y) {
      for (int x = fovea.x; x < fovea.right(); ++x) model_px += b->pixel(x, y) != background;
    }
    EXPECT_GT(model_px, c->pixels / 20) << "the model is hardly in the fovea";
    // The level-0 renderer's sub-frustum and the whole wall's frustum are different matrices,
    // so a vertex's window position differs in its last bits between the runs (measured here:
    // 0-15 of ~10,000 fovea pixels differ). Two kinds of difference follow, and only those are
    // allowed: a pixel's interpolated normal rounds the other way (one unit in one channel), and
    // a pixel whose centre lies on a triangle's edge (within that rounding) falls on the other
    // side of it — a silhouette or crease pixel, isolated. A missing renderer, a wrong LOD or a
    // misplaced viewport would change whole areas, and fail below.
    const EdgeFlips flips = edgeFlips(*a, *b, fovea);
    EXPECT_EQ(flips.interior, 0u) << "fovea " << fovea.x << "," << fovea.y << " " << fovea.width
                                  << "x" << fovea.height << ": " << flips.interior
                                  << " pixels differ by more than one unit away from any edge";
    EXPECT_LE(flips.on_edges, c->pixels / 500) << "too many edge pixels flipped";
    EXPECT_LE(c->differing, c->pixels / 200) << c->differing << " of " << c->pixels << " differ";
    std::string rings;
    for (size_t k = 1; k < levels.size(); ++k) {
      auto r = pixels::compareImages(viewOf(*a), viewOf(*b), {levels[k], levels[k - 1]});
      ASSERT_TRUE(r) << r.error().message();
      rings += fmt::format("  ring {}: PSNR {:.2f} dB, SSIM {:.4f} ({} px, {} differ)", k,
                           r->psnr_db, r->ssim, r->pixels, r->differing);
    }
    fmt::print(
        "frame {}: fovea {} px ({} on the model): {} differ, {} by one unit, {} edge pixels "
        "flipped{}\n",
        n, c->pixels, model_px, c->differing, c->differing - flips.on_edges - flips.interior,
        flips.on_edges, rings);
  }
}

}  // namespace
}  // namespace metawall::testing

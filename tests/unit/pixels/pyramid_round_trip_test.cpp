// Encode -> validate -> composite of a whole foveated frame (docs/ARCHITECTURE.md data flow steps
// 5–7): a 3-level pyramid — fovea s = 1 inside s = 2 inside s = 3 — on a 3 × 3 wall of small tiles,
// with the inner region stencilled out of the outer levels, gives on every tile the foveated image
// computed directly from the renderers' images.
#include <gtest/gtest.h>

#include <ostream>
#include <random>
#include <string>
#include <vector>

#include "metawall/core/int_math.h"
#include "metawall/pixels/composite.h"
#include "metawall/pixels/compositor.h"
#include "metawall/pixels/fragment_codec.h"
#include "test_fragments.h"

namespace metawall::pixels {
namespace {

constexpr int kW = 10, kH = 6;  // tile = viewport size
constexpr uint32_t kBackground = packRgba(1, 2, 3);
constexpr uint32_t kGarbage = packRgba(255, 0, 255);  // colour of pixels that must never show

struct Renderer {
  int level;
  ViewportPlacement placement;
  ViewportImage image;
};

bool footprintInside(const ViewportPlacement& p, int i, int j, const wall::Rect& region) {
  return region.contains({p.x + p.scale * i, p.y + p.scale * j, p.scale, p.scale});
}

wall::Rect footprint(const ViewportPlacement& p) {
  return {p.x, p.y, p.scale * kW, p.scale * kH};
}

// Renderers 0 and 1 share level 0 (two partitions of the fovea), 2 draws level 1, 3 level 2.
// Each level has its own colour (red channel) and depth band; colours also encode the renderer
// pixel so that replication errors show. Finer levels are nearer, as the renderer's push-back of
// coarse depth makes them (docs/ARCHITECTURE.md step 5). The last level overhangs the wall's
// top-left edge.
std::vector<Renderer> makeRenderers(uint32_t seed) {
  const ViewportPlacement l0{14, 5, 1}, l1{8, 3, 2}, l2{-2, -1, 3};
  std::vector<Renderer> rs;
  rs.push_back({0, l0, ViewportImage(kW, kH)});
  rs.push_back({0, l0, ViewportImage(kW, kH)});
  rs.push_back({1, l1, ViewportImage(kW, kH)});
  rs.push_back({2, l2, ViewportImage(kW, kH)});
  std::mt19937 rng(seed);
  for (size_t r = 0; r < rs.size(); ++r) {
    Renderer& ren = rs[r];
    const uint8_t red = static_cast<uint8_t>(40 + 50 * r);
    const wall::Rect inner = ren.level == 1 ? footprint(l0) : footprint(l1);
    for (int j = 0; j < kH; ++j) {
      for (int i = 0; i < kW; ++i) {
        const uint32_t colour = packRgba(red, static_cast<uint8_t>(i), static_cast<uint8_t>(j));
        if (ren.level == 0) {
          // Each partition draws about 60% of the fovea; some pixels neither draws.
          if (rng() % 10 < 6) ren.image.set(i, j, colour, 1000 + rng() % 8);
          continue;
        }
        if (footprintInside(ren.placement, i, j, inner)) {
          // Stencilled out: never drawn, so the depth is cleared; whatever colour the buffer holds
          // there must not be sent.
          ren.image.set(i, j, kGarbage, kFarDepth);
        } else if (rng() % 20 == 0) {
          ren.image.set(i, j, kGarbage, kFarDepth);  // never drawn
        } else {
          ren.image.set(i, j, colour, 1000u * static_cast<uint32_t>(ren.level + 1));
        }
      }
    }
  }
  return rs;
}

// The foveated image, pixel by pixel: the finest level with a drawn, non-stencilled pixel over
// the wall pixel wins; within a level the nearest partition, the lower renderer id on ties.
uint32_t expectedPixel(const std::vector<Renderer>& rs, int X, int Y) {
  for (int level = 0; level <= 2; ++level) {
    bool found = false;
    uint32_t best_depth = 0, best_colour = 0;
    for (const Renderer& r : rs) {
      if (r.level != level) continue;
      const int i = core::floorDiv(X - r.placement.x, r.placement.scale);
      const int j = core::floorDiv(Y - r.placement.y, r.placement.scale);
      if (i < 0 || i >= kW || j < 0 || j >= kH || r.image.vacant(i, j)) continue;
      const size_t k = static_cast<size_t>(j * kW + i);
      const uint32_t d = r.image.depth()[k];
      if (!found || d < best_depth) {
        found = true;
        best_depth = d;
        best_colour = r.image.rgba()[k];
      }
    }
    if (found) return best_colour;
  }
  return kBackground;
}

enum class Layout { kOnePerTile, kOnePerRow, kCheckerboard };

struct Case {
  Layout layout;
  int bezel;
};

// Which compositor scans out tile (col, row).
int compositorOf(Layout layout, int col, int row) {
  switch (layout) {
    case Layout::kOnePerTile:
      return row * 3 + col;
    case Layout::kOnePerRow:
      return row;
    case Layout::kCheckerboard:
      return (col + row) % 2;  // non-adjacent tiles: runs must skip the columns between them
  }
  return 0;
}

void PrintTo(const Case& c, std::ostream* os) {
  *os << "layout " << static_cast<int>(c.layout) << ", bezel " << c.bezel;
}

class PyramidRoundTrip : public ::testing::TestWithParam<Case> {};

TEST_P(PyramidRoundTrip, CompositedTilesShowTheFoveatedImage) {
  const Case c = GetParam();
  wall::WallGeometry g;
  g.columns = 3;
  g.rows = 3;
  g.tile_width_px = kW;
  g.tile_height_px = kH;
  g.bezel_x_px = c.bezel;
  g.bezel_y_px = c.bezel / 2;

  for (uint32_t seed = 1; seed <= 5; ++seed) {
    const std::vector<Renderer> renderers = makeRenderers(seed);

    // Route: every renderer encodes one fragment per compositor; every compositor validates
    // what it receives, as from the network.
    const int compositors =
        c.layout == Layout::kOnePerTile ? 9 : (c.layout == Layout::kOnePerRow ? 3 : 2);
    std::vector<std::vector<wall::Rect>> tiles_of(static_cast<size_t>(compositors));
    for (int row = 0; row < 3; ++row) {
      for (int col = 0; col < 3; ++col) {
        tiles_of[static_cast<size_t>(compositorOf(c.layout, col, row))].push_back(
            g.tileRect(col, row));
      }
    }
    FragmentEncoder encoder;
    std::vector<std::vector<v1::Fragment>> received(static_cast<size_t>(compositors));
    for (size_t r = 0; r < renderers.size(); ++r) {
      for (int k = 0; k < compositors; ++k) {
        v1::Fragment& f = received[static_cast<size_t>(k)].emplace_back();
        encoder.encode(renderers[r].image, renderers[r].placement, tiles_of[static_cast<size_t>(k)],
                       f);
        f.set_renderer_id(static_cast<uint32_t>(r));
        f.set_level(static_cast<uint32_t>(renderers[r].level));
        std::string wire;
        ASSERT_TRUE(f.SerializeToString(&wire));
        ASSERT_TRUE(f.ParseFromString(wire));
        const core::Status valid = validateFragment(f, {kW, kH});
        ASSERT_TRUE(valid.ok()) << valid.error().message();
      }
    }

    // Composite: each compositor, its tiles, fragments in renderer-id order.
    Compositor compositor({2, 2});
    for (int k = 0; k < compositors; ++k) {
      std::vector<const v1::Fragment*> order;
      for (const v1::Fragment& f : received[static_cast<size_t>(k)]) order.push_back(&f);
      std::vector<TileBuffer> buffers;
      for (const wall::Rect& rect : tiles_of[static_cast<size_t>(k)]) {
        buffers.emplace_back(rect.width, rect.height);
      }
      std::vector<CompositeTarget> targets;
      for (size_t t = 0; t < buffers.size(); ++t) {
        targets.push_back({tiles_of[static_cast<size_t>(k)][t], &buffers[t], order});
      }
      compositor.compositeFrame(targets, kBackground);

      for (size_t t = 0; t < buffers.size(); ++t) {
        const wall::Rect& rect = tiles_of[static_cast<size_t>(k)][t];
        for (int y = 0; y < kH; ++y) {
          for (int x = 0; x < kW; ++x) {
            const uint32_t want = expectedPixel(renderers, rect.x + x, rect.y + y);
            ASSERT_EQ(buffers[t].rgbaAt(x, y), want)
                << "seed " << seed << ", wall pixel (" << rect.x + x << ", " << rect.y + y << ")";
          }
        }
      }
    }
  }
}

std::string caseName(const ::testing::TestParamInfo<Case>& param) {
  const char* names[] = {"OnePerTile", "OnePerRow", "Checkerboard"};
  return std::string(names[static_cast<int>(param.param.layout)]) +
         (param.param.bezel ? "WithBezels" : "");
}

INSTANTIATE_TEST_SUITE_P(
    Layouts, PyramidRoundTrip,
    ::testing::Values(Case{Layout::kOnePerTile, 0}, Case{Layout::kOnePerRow, 0},
                      Case{Layout::kCheckerboard, 0}, Case{Layout::kOnePerTile, 2},
                      Case{Layout::kOnePerRow, 2}, Case{Layout::kCheckerboard, 2}),
    caseName);

// The same frame with no stencil on the outer levels would show them through the fovea's holes:
// the test above would notice a compositor or encoder that ignored vacancy.
TEST(PyramidRoundTripSanity, FoveaHolesShowBackgroundNotOuterLevels) {
  const std::vector<Renderer> renderers = makeRenderers(1);
  int holes = 0;
  for (int Y = 5; Y < 11; ++Y) {
    for (int X = 14; X < 24; ++X) holes += expectedPixel(renderers, X, Y) == kBackground;
  }
  EXPECT_GT(holes, 0);
}

}  // namespace
}  // namespace metawall::pixels

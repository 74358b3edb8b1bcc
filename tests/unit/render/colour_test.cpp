// Vertex colours in the renderer: a partition with colours is shaded in them (the headlight's
// lighting times the vertex colour); kByRenderer ignores them; a partition without colours renders
// as it always did (the golden images check that).
#include <gtest/gtest.h>

#include <cmath>
#include <numbers>

#include "render_fixture.h"

namespace metawall::render {
namespace {

// A UV sphere of radius r at `centre`, all vertices `colour` (empty colors when colour is 0).
void addSphere(mesh::TriangleMesh& m, glm::vec3 centre, float r, uint32_t colour) {
  constexpr int kRings = 24, kSegments = 48;
  const auto base = static_cast<uint32_t>(m.positions.size());
  for (int i = 0; i <= kRings; ++i) {
    const double theta = std::numbers::pi * i / kRings;
    for (int j = 0; j < kSegments; ++j) {
      const double phi = 2 * std::numbers::pi * j / kSegments;
      const glm::vec3 d(static_cast<float>(std::sin(theta) * std::cos(phi)),
                        static_cast<float>(std::sin(theta) * std::sin(phi)),
                        static_cast<float>(std::cos(theta)));
      m.positions.push_back(centre + r * d);
      if (colour != 0) m.colors.push_back(colour);
    }
  }
  for (int i = 0; i < kRings; ++i) {
    for (int j = 0; j < kSegments; ++j) {
      const uint32_t a = base + static_cast<uint32_t>(i * kSegments + j);
      const uint32_t b = base + static_cast<uint32_t>(i * kSegments + (j + 1) % kSegments);
      const uint32_t c = a + kSegments, d = b + kSegments;
      // Counter-clockwise seen from outside.
      if (i != 0) m.indices.insert(m.indices.end(), {a, c, b});
      if (i != kRings - 1) m.indices.insert(m.indices.end(), {b, c, d});
    }
  }
}

constexpr uint32_t kRed = pixels::packRgba(220, 40, 30);
constexpr uint32_t kBlue = pixels::packRgba(30, 60, 230);

mesh::TriangleMesh twoSpheres(bool coloured) {
  mesh::TriangleMesh m;
  addSphere(m, {-1.5f, 0, 0}, 1.0f, coloured ? kRed : 0);
  addSphere(m, {1.5f, 0, 0}, 1.0f, coloured ? kBlue : 0);
  mesh::computeVertexNormals(m);
  return m;
}

int channel(uint32_t rgba, int c) {
  return static_cast<int>((rgba >> (8 * c)) & 0xFF);
}

class VertexColours : public ::testing::Test {
 protected:
  // Renders the whole test wall (scale 3), seen straight on (the spheres side by side along x).
  pixels::ViewportImage render(const mesh::TriangleMesh& m, ColourMode colour,
                               const std::string& prefix) {
    const auto paths = testing::writePartitions(dir_, m, 2, 64, 0, 0, prefix);
    const testing::TestWall wall(m, 0.0);
    pixels::ViewportImage composite;
    std::vector<pixels::ViewportImage> images(paths.size());
    for (size_t r = 0; r < paths.size(); ++r) {
      ViewRequest request = wall.wholeWall();
      request.colour = colour;
      request.renderer_id = static_cast<uint32_t>(r);
      EXPECT_GT(testing::renderFile(paths[r], request, images[r]).triangles_drawn, 0u);
    }
    // Nearest fragment per pixel, as the compositor keeps.
    composite = images[0];
    for (size_t r = 1; r < images.size(); ++r) {
      for (int y = 0; y < composite.height(); ++y) {
        for (int x = 0; x < composite.width(); ++x) {
          const size_t i = size_t(y) * size_t(composite.width()) + size_t(x);
          if (images[r].depth()[i] < composite.depth()[i]) {
            composite.set(x, y, images[r].rgba()[i], images[r].depth()[i]);
          }
        }
      }
    }
    return composite;
  }
  metawall::testing::TempDir dir_;
};

TEST_F(VertexColours, EachSurfaceIsShadedInItsOwnColour) {
  const pixels::ViewportImage image = render(twoSpheres(true), ColourMode::kShaded, "c");
  ASSERT_GT(image.width(), 0);
  const int w = image.width(), h = image.height();
  // The centre of each sphere faces the headlight: nearly the full colour there.
  for (auto [x, want] : {std::pair{w / 2 - w / 6, kRed}, std::pair{w / 2 + w / 6, kBlue}}) {
    SCOPED_TRACE(::testing::Message() << "pixel " << x << ", " << h / 2);
    ASSERT_FALSE(image.vacant(x, h / 2));
    const uint32_t got = image.rgba()[size_t(h / 2) * size_t(w) + size_t(x)];
    for (int c = 0; c < 3; ++c) {
      EXPECT_NEAR(channel(got, c), channel(want, c), 0.25 * channel(want, c) + 8)
          << "channel " << c;
    }
  }
  // Every drawn pixel has the hue of its sphere: red on the left half, blue on the right.
  size_t drawn = 0, wrong = 0;
  for (int y = 0; y < h; ++y) {
    for (int x = 0; x < w; ++x) {
      if (image.vacant(x, y)) continue;
      ++drawn;
      const uint32_t p = image.rgba()[size_t(y) * size_t(w) + size_t(x)];
      const bool red = channel(p, 0) > channel(p, 2);
      wrong += red != (x < w / 2);
    }
  }
  EXPECT_GT(drawn, size_t(w) * size_t(h) / 20);
  EXPECT_EQ(wrong, 0u) << "of " << drawn << " drawn pixels";
}

TEST_F(VertexColours, ByRendererIgnoresVertexColours) {
  const pixels::ViewportImage coloured = render(twoSpheres(true), ColourMode::kByRenderer, "c");
  const pixels::ViewportImage plain = render(twoSpheres(false), ColourMode::kByRenderer, "p");
  ASSERT_EQ(coloured.rgba().size(), plain.rgba().size());
  EXPECT_TRUE(std::equal(coloured.rgba().begin(), coloured.rgba().end(), plain.rgba().begin()));
}

TEST_F(VertexColours, WhiteVertexColoursShadeLikeTheDefaultTimesWhite) {
  // Without colours: bone white. With white vertex colours: the lighting alone (brighter than
  // bone white in green and blue), so the attribute is really read.
  mesh::TriangleMesh white = twoSpheres(false);
  white.colors.assign(white.positions.size(), 0xffffffffu);
  const pixels::ViewportImage lit = render(white, ColourMode::kShaded, "w");
  const pixels::ViewportImage bone = render(twoSpheres(false), ColourMode::kShaded, "b");
  const int w = lit.width(), h = lit.height();
  const size_t i = size_t(h / 2) * size_t(w) + size_t(w / 2 - w / 6);
  ASSERT_FALSE(lit.vacant(w / 2 - w / 6, h / 2));
  EXPECT_GT(channel(lit.rgba()[i], 2), channel(bone.rgba()[i], 2) + 10);
  EXPECT_GE(channel(lit.rgba()[i], 0), channel(bone.rgba()[i], 0));
}

}  // namespace
}  // namespace metawall::render

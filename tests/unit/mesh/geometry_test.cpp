// Tests of computeBounds and computeVertexNormals (triangle_mesh.h).
#include <cmath>

#include <gtest/gtest.h>
#include <glm/geometric.hpp>

#include "metawall/mesh/triangle_mesh.h"

namespace metawall::mesh {
namespace {

// A unit cube [0,1]^3, 8 vertices, 12 triangles wound counter-clockwise seen from outside.
TriangleMesh cube() {
  TriangleMesh m;
  for (int i = 0; i < 8; ++i) {
    m.positions.push_back(glm::vec3(static_cast<float>(i & 1), static_cast<float>((i >> 1) & 1),
                                    static_cast<float>((i >> 2) & 1)));
  }
  // Quads (a, b, c, d) counter-clockwise from outside.
  const uint32_t quads[6][4] = {{0, 2, 3, 1}, {4, 5, 7, 6}, {0, 1, 5, 4},
                                {2, 6, 7, 3}, {0, 4, 6, 2}, {1, 3, 7, 5}};
  for (const auto& q : quads)
    m.indices.insert(m.indices.end(), {q[0], q[1], q[2], q[0], q[2], q[3]});
  return m;
}

TEST(Bounds, EmptyMeshHasZeroBounds) {
  const Bounds b = computeBounds(TriangleMesh{});
  EXPECT_EQ(b.min, glm::vec3(0.0f));
  EXPECT_EQ(b.max, glm::vec3(0.0f));
}

TEST(Bounds, CoversEveryPosition) {
  TriangleMesh m;
  m.positions = {{1.0f, -2.0f, 3.0f}, {-4.0f, 5.0f, 0.5f}, {0.0f, 0.0f, -6.0f}};
  const Bounds b = computeBounds(m);
  EXPECT_EQ(b.min, glm::vec3(-4.0f, -2.0f, -6.0f));
  EXPECT_EQ(b.max, glm::vec3(1.0f, 5.0f, 3.0f));
}

TEST(Normals, PointOutOfAClosedCube) {
  TriangleMesh m = cube();
  computeVertexNormals(m);
  ASSERT_EQ(m.normals.size(), m.positions.size());
  for (size_t i = 0; i < m.positions.size(); ++i) {
    EXPECT_NEAR(glm::length(m.normals[i]), 1.0f, 1e-5f);
    EXPECT_GT(glm::dot(m.normals[i], m.positions[i] - glm::vec3(0.5f)), 0.0f) << "vertex " << i;
  }
}

TEST(Normals, AreWeightedByTriangleArea) {
  // Vertex 0 is shared by a large triangle facing +z and a small one facing +x.
  TriangleMesh m;
  m.positions = {{0, 0, 0}, {10, 0, 0}, {0, 10, 0}, {0, 1, 0}, {0, 0, 1}};
  m.indices = {0, 1, 2, 0, 3, 4};
  computeVertexNormals(m);
  EXPECT_GT(m.normals[0].z, 0.99f);
  EXPECT_GT(m.normals[0].x, 0.0f);
}

TEST(Normals, DegenerateOnlyVerticesGetUnitZNeverNaN) {
  TriangleMesh m;
  m.positions = {{0, 0, 0}, {1, 1, 1}, {2, 2, 2}, {5, 5, 5}};  // collinear, and an unused vertex
  m.indices = {0, 1, 2};
  computeVertexNormals(m);
  for (const glm::vec3& n : m.normals) {
    EXPECT_FALSE(std::isnan(n.x) || std::isnan(n.y) || std::isnan(n.z));
    EXPECT_EQ(n, glm::vec3(0.0f, 0.0f, 1.0f));
  }
}

}  // namespace
}  // namespace metawall::mesh

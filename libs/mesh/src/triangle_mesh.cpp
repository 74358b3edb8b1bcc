#include "metawall/mesh/triangle_mesh.h"

#include <cmath>

#include <glm/common.hpp>
#include <glm/geometric.hpp>

namespace metawall::mesh {

Bounds computeBounds(const TriangleMesh& mesh) {
  if (mesh.positions.empty()) return {};
  Bounds b{mesh.positions[0], mesh.positions[0]};
  for (const glm::vec3& p : mesh.positions) {
    b.min = glm::min(b.min, p);
    b.max = glm::max(b.max, p);
  }
  return b;
}

void computeVertexNormals(TriangleMesh& mesh) {
  // The cross product of two edges is twice the triangle's area times its unit normal, so summing
  // it weights each triangle by its area (and a zero-area triangle adds nothing). Sums are kept in
  // double: a vertex of a 9M-triangle mesh can sum many tiny, nearly cancelling vectors.
  std::vector<glm::dvec3> sum(mesh.positions.size(), glm::dvec3(0.0));
  const size_t n = mesh.positions.size();
  for (size_t t = 0; t + 2 < mesh.indices.size(); t += 3) {
    const uint32_t a = mesh.indices[t], b = mesh.indices[t + 1], c = mesh.indices[t + 2];
    if (a >= n || b >= n || c >= n) continue;  // contract says valid; stay memory-safe anyway
    const glm::dvec3 pa(mesh.positions[a]);
    const glm::dvec3 cr =
        glm::cross(glm::dvec3(mesh.positions[b]) - pa, glm::dvec3(mesh.positions[c]) - pa);
    sum[a] += cr;
    sum[b] += cr;
    sum[c] += cr;
  }
  mesh.normals.resize(n);
  for (size_t i = 0; i < n; ++i) {
    const double len = glm::length(sum[i]);
    mesh.normals[i] =
        (len > 0.0 && std::isfinite(len)) ? glm::vec3(sum[i] / len) : glm::vec3(0.0f, 0.0f, 1.0f);
  }
}

}  // namespace metawall::mesh

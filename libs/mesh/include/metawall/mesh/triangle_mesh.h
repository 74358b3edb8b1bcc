// TriangleMesh: the indexed triangle soup every stage of prep passes along (extraction, LOD,
// partitioning). Plain data, owned by value; no topology (OpenMesh is used where topology is
// needed, inside the adapters that need it).
#pragma once

#include <cstddef>
#include <cstdint>
#include <vector>

#include <glm/vec3.hpp>

namespace metawall::mesh {

struct Bounds {
  glm::vec3 min{0.0f};
  glm::vec3 max{0.0f};
};

struct TriangleMesh {
  std::vector<glm::vec3> positions;  // model units; every component finite
  std::vector<glm::vec3> normals;    // one unit normal per vertex, or empty until computed
  std::vector<uint32_t> indices;     // 3 per triangle, each < positions.size()
  // One RGBA8 colour per vertex, packed as the renderer's pixels are (R in the low byte:
  // 0xAABBGGRR, the byte order R, G, B, A in memory), or empty: no colours, the renderer's
  // default surface colour. Every stage that makes a mesh from a mesh carries them along.
  std::vector<uint32_t> colors;

  bool hasColors() const { return !colors.empty(); }

  size_t vertexCount() const { return positions.size(); }
  size_t triangleCount() const { return indices.size() / 3; }
};

// Axis-aligned bounds of all positions; {0,0} for an empty mesh.
Bounds computeBounds(const TriangleMesh& mesh);

// Fills mesh.normals with area-weighted, normalized vertex normals. Vertices of degenerate-only
// triangles get (0,0,1), never NaN.
void computeVertexNormals(TriangleMesh& mesh);

}  // namespace metawall::mesh

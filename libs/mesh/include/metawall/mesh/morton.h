// Morton (Z-order) codes: the space-filling curve that orders a level's triangles before they are
// cut into clusters and dealt to renderers (docs/ARCHITECTURE.md, "Partitioning"). Consecutive
// codes are close in space, so a run of consecutive triangles is a compact cluster. Pure functions,
// no state; safe to call from any thread.
#pragma once

#include <cstdint>
#include <vector>

#include <glm/vec3.hpp>

#include "metawall/mesh/triangle_mesh.h"

namespace metawall::mesh {

// Bits per axis of a Morton code; 3 × 21 = 63 bits fit a uint64_t.
inline constexpr int kMortonBitsPerAxis = 21;

// Returns the 63-bit Morton code of `p` (model units) inside `b`. Each axis is normalized to
// [0, 1] by b (values outside b are clamped; NaN counts as b.min) and quantized to 21 bits; bit
// 3·i of the code is bit i of x, bit 3·i+1 of y, bit 3·i+2 of z. An axis along which b has no
// positive extent (degenerate or inverted bounds) quantizes to 0. So b.min maps to 0 and b.max
// to 2^63 − 1.
uint64_t mortonCode3(glm::vec3 p, const Bounds& b);

// Returns a permutation of [0, mesh.triangleCount()): the triangle indices sorted by the Morton
// code of each triangle's centroid, ties broken by triangle index, so the result depends only on
// the mesh (deterministic across runs and thread counts). Codes are taken inside the bounds of the
// centroids, which uses the full 21 bits per axis. A triangle with a vertex index out of range,
// or a non-finite centroid, gets code 0 (its place is deterministic but meaningless; callers that
// take meshes from files validate them first). Precondition: triangleCount() < 2^32. Runs in
// O(n) time (a radix sort) with about 24 bytes per triangle of scratch memory; meshes of more
// than 2^18 triangles are sorted on up to 8 threads (std::thread::hardware_concurrency()).
std::vector<uint32_t> mortonOrderTriangles(const TriangleMesh& mesh);

}  // namespace metawall::mesh

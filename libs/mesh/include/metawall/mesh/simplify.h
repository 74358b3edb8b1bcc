// Level-of-detail simplification to a triangle budget (the LOD of a foveation level;
// docs/ARCHITECTURE.md, "LOD fraction of a level").
#pragma once

#include <cstdint>
#include <string_view>

#include "metawall/core/result.h"
#include "metawall/mesh/triangle_mesh.h"

namespace metawall::mesh {

enum class Simplifier {
  kMeshoptimizer,  // meshopt_simplify (quadric edge collapse); fast, the default
  kOpenMesh,       // OpenMesh's DecimaterT with ModQuadricT; the reference, ~35x slower
};

// Parses "meshoptimizer" or "openmesh"; anything else is an error that lists both.
core::Result<Simplifier> parseSimplifier(std::string_view text);

// "meshoptimizer" or "openmesh".
std::string_view simplifierName(Simplifier simplifier);

// Returns `mesh` simplified to target_triangles within 1% (|count - target| <= max(1% of target,
// 1 triangle)),
// with its vertex buffer compacted (only referenced vertices, in first-use order) and area-
// weighted unit normals per vertex. A target >= the input's triangle count returns the input
// unchanged (its normals computed if it has none). Deterministic: the same input gives the same
// output. Runs on the calling thread.
//
// meshoptimizer: meshopt_simplify with an unbounded error; where topology stops it short of the
// window (locked borders, non-manifold parts), meshopt_simplifySloppy finishes the job.
// OpenMesh: DecimaterT + ModQuadricT (decimate_to_faces); faces that OpenMesh's manifold kernel
// cannot hold are left out (and logged), and if the decimater stops short, meshoptimizer
// finishes as above.
//
// Errors: target 0, an empty mesh or an index out of range, and a count that cannot be brought
// into the window.
core::Result<TriangleMesh> simplifyTo(const TriangleMesh& mesh, uint64_t target_triangles,
                                      Simplifier simplifier);

}  // namespace metawall::mesh

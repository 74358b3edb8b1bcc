// Marching cubes (Lorensen & Cline 1987): the iso-surface of a scalar field as one welded,
// indexed triangle mesh, extracted slab by slab on several threads.
#pragma once

#include <functional>

#include "metawall/core/result.h"
#include "metawall/mesh/triangle_mesh.h"
#include "metawall/mesh/volume.h"

namespace metawall::mesh {

// Reports how much of a long operation is done, fraction in [0, 1], non-decreasing, the last call
// with 1. Called from the thread that started the operation, never concurrently.
using ProgressFn = std::function<void(double fraction)>;

// Extracts the surface where `field` crosses `iso`. A sample is inside when it is >= iso, so the
// surface encloses the high values; triangles wind counter-clockwise seen from outside, i.e. their
// geometric normals point towards decreasing field (out of a bone in CT, out of a solid whose
// field is a negated signed distance).
//
// Positions are in model units, voxel index times field.spacing(), shifted so that the centre of
// the grid is the origin. Vertices are welded: there is one vertex per grid edge that the surface
// crosses, shared by all cells around that edge, so a surface that does not touch the grid's
// boundary is closed (every edge has exactly two triangles; ambiguous faces are resolved the same
// way from both sides). Zero-area triangles are dropped (with their unused vertices); a vertex is
// never placed exactly on a grid point, so they are rare. Normals are left empty
// (computeVertexNormals fills them).
//
// `threads` threads (core::parallelFor; 0: one per hardware thread, the calling thread among
// them) each extract slabs of z-layers; the result
// is identical for every thread count: same vertices, same triangles, same order. Memory besides
// the output is a few slices of samples and edge-vertex ids per thread. `field.sampleSlice` is
// called concurrently for different z. `progress`, if set, is called from the calling thread
// while it extracts its own slabs.
//
// Errors: a dimension < 2, a non-finite iso value, running out of memory ("marching cubes: out of
// memory"), and an empty surface:
// "iso value 0.5 yields no surface (field range [0, 0.25])".
core::Result<TriangleMesh> extractIsosurface(const ScalarField& field, float iso, unsigned threads,
                                             ProgressFn progress = {});

}  // namespace metawall::mesh

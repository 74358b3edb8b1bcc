// Synthetic data sets: deterministic iso-surfaces of procedural fields that stand in for the
// paper's data (the Visible Human's bones, an engine block) at any size.
#pragma once

#include <cstdint>
#include <string>
#include <string_view>
#include <vector>

#include "metawall/core/result.h"
#include "metawall/mesh/marching_cubes.h"
#include "metawall/mesh/triangle_mesh.h"

namespace metawall::mesh {

// Smallest and largest triangle count makeSynthetic accepts.
inline constexpr uint64_t kMinSyntheticTriangles = 1000;
inline constexpr uint64_t kMaxSyntheticTriangles = 200'000'000;

// The names makeSynthetic accepts, sorted: "engine", "skeleton".
//  - "skeleton": a bony surface about 1.75 model units tall (metres), z up, facing -y: a hollow
//    skull with eye sockets and a jaw, a spine of separate vertebrae, ribs as curved tubes, a
//    sternum, clavicles, shoulder blades, a pelvis, and limbs of long bones with knobby ends,
//    hands and feet; smooth unions of capsules and ellipsoids.
//  - "engine": an air-cooled engine block about 1 unit long: a crankcase with a crankshaft tunnel,
//    four finned cylinder barrels with bores, finned heads, a flange with bolt holes (CSG of
//    signed distance fields).
std::vector<std::string> syntheticNames();

// Builds data set `name` with `triangles` triangles ± 5%: marching cubes of the field (inside is
// the solid; normals point out of it). A surface's triangle count grows with the square of the
// resolution, so the size is found by extracting at a small resolution (a tenth of the target for
// large targets), scaling the resolution by the square root of the ratio of counts and extracting
// again: usually twice in all for large targets, more (cheap) passes for small ones, whose counts
// are noisy. The result is the same for every thread count; normals are left empty. `threads` as
// for extractIsosurface; `progress`, if set, is called from the calling thread. A 9M-triangle
// data set takes a few seconds on two cores and about 350 MB.
//
// Errors: an unknown name ("unknown synthetic data set 'x' (engine, skeleton)"), and `triangles`
// outside [kMinSyntheticTriangles, kMaxSyntheticTriangles].
core::Result<TriangleMesh> makeSynthetic(std::string_view name, uint64_t triangles,
                                         unsigned threads, ProgressFn progress = {});

}  // namespace metawall::mesh

// Private to libs/mesh: the marching cubes case table and the cell numbering it uses.
//
// Corners of a cell (x, y, z offsets):     Edges (corner pairs):
//   0 (0,0,0)  1 (1,0,0)  2 (1,1,0)          0: 0-1   1: 1-2   2: 3-2   3: 0-3   (z = 0 face)
//   3 (0,1,0)  4 (0,0,1)  5 (1,0,1)          4: 4-5   5: 5-6   6: 7-6   7: 4-7   (z = 1 face)
//   6 (1,1,1)  7 (0,1,1)                     8: 0-4   9: 1-5  10: 2-6  11: 3-7   (along z)
#pragma once

#include <cstdint>

namespace metawall::mesh::detail {

// kTriangleTable[case][3*t + k]: edge of vertex k of triangle t, for t < 5; -1 ends the list.
// Bit i of `case` is set when corner i is inside (field >= iso). Triangles wind counter-clockwise
// seen from outside, i.e. their normals point towards decreasing field.
extern const int8_t kTriangleTable[256][16];

}  // namespace metawall::mesh::detail

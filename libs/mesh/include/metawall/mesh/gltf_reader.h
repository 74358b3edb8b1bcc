// glTF 2.0 geometry in: .gltf (JSON, buffers as data: URIs or files beside it) and .glb (binary).
// Parsed by tinygltf; images are never decoded (only geometry is read). readMeshFile (mesh_io.h)
// calls readGltfFile for .gltf and .glb.
#pragma once

#include <string>
#include <string_view>

#include "metawall/core/result.h"
#include "metawall/mesh/triangle_mesh.h"

namespace metawall::mesh {

// Reads the triangles of every mesh primitive in the default scene (all scenes when the file
// names none; the nodes that are nobody's child when it has no scenes), walking the node
// hierarchy and applying each node's transform (matrix, or translation × rotation × scale) to
// POSITION. Primitive modes TRIANGLES, TRIANGLE_STRIP and TRIANGLE_FAN are read; any other mode
// (points, lines) is refused with the mesh and primitive named. Indices may be unsigned
// byte/short/int, or absent (non-indexed). Triangles that repeat a vertex are dropped, as the
// other readers do. Each node instance gets its own copy of its primitives' vertices.
// COLOR_0, normals and texture coordinates are ignored: TriangleMesh carries positions only.
//
// Errors name the file and, where it applies, the mesh, primitive and accessor: a file that is
// not glTF, a truncated file, an accessor beyond its buffer view or a view beyond its buffer, an
// index out of range, a count that is not a multiple of 3, a non-finite position, a missing
// POSITION, sparse accessors, quantized/compressed geometry (KHR_mesh_quantization,
// KHR_draco_mesh_compression, EXT_meshopt_compression), a node cycle, no triangles at all.
core::Result<TriangleMesh> readGltfFile(const std::string& path);

// The same from bytes in memory (.glb when they start with "glTF", else .gltf JSON); `name` is
// used in errors. Buffers that refer to external files are refused (nothing is read from disk).
core::Result<TriangleMesh> readGltfMemory(std::string_view bytes, const std::string& name);

}  // namespace metawall::mesh

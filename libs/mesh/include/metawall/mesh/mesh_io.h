// Mesh files in and out. Reading goes through OpenMesh's readers (OFF, PLY, OBJ, STL) into a
// triangle soup (glTF 2.0 goes through tinygltf, gltf_reader.h); before it, a structural check of
// the file refuses what OpenMesh would read "successfully" but wrongly (truncated files, counts
// that do not match the header).
#pragma once

#include <string>

#include "metawall/core/result.h"
#include "metawall/mesh/triangle_mesh.h"

namespace metawall::mesh {

// Reads the triangles of a mesh file, by extension (case-insensitive):
//   .off  ASCII OFF (OFF, COFF, NOFF, CNOFF, STOFF headers). OpenMesh reads it as tokens, so the
//         header word must be alone on the first line, the counts on the next, no '#' comments,
//         and face colours only with COFF; other files are refused with the reason.
//   .ply  PLY, ascii or binary (either byte order), "format … 1.0"; needs vertex x, y, z and a
//         face list vertex_indices (or vertex_index)
//   .obj  Wavefront OBJ: v and f lines (f with v, v/vt, v//vn or v/vt/vn); other lines ignored
//   .stl  STL, binary or ascii (binary when the size is 84 + 50 × the header's count; ascii one
//         keyword group per line, as written by every exporter)
//   .gltf .glb  glTF 2.0, JSON or binary: the triangles of the default scene's meshes, node
//         transforms applied (readGltfFile in gltf_reader.h says what is read and refused)
// Polygons are fanned into triangles; faces that repeat a vertex are dropped. Vertices are kept
// as the file has them (STL's, which repeat per facet, are merged by position; OpenMesh's STL
// reader also drops facets whose corners coincide). Normals are left empty. Thread-safe: reads
// are serialized, because OpenMesh's readers report through std::cerr / std::clog, which are
// captured while a read runs and become part of the error message.
//
// Errors name the file and say what is wrong: a missing file, an unknown extension, a file that
// is not of its format, a truncated file (fewer elements or bytes than the header declares; for
// OBJ, which declares nothing, a line cut short), an index out of range, no triangles, a
// non-finite coordinate ("bunny.ply: vertex 17 has a non-finite coordinate").
core::Result<TriangleMesh> readMeshFile(const std::string& path);

// Writes `mesh` to `path`: binary little-endian PLY (.ply; with vertex normals when the mesh has
// one per vertex) or ASCII OFF (.off), chosen by extension. The mesh's indices must be valid.
// Written directly, not through OpenMesh, so that any triangle soup (also non-manifold) is
// written as it is. Errors: unknown extension, I/O failures.
core::Status writeMeshFile(const std::string& path, const TriangleMesh& mesh);

}  // namespace metawall::mesh

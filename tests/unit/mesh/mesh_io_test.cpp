// Tests of readMeshFile / writeMeshFile (mesh_io.h): every format reads a cube, and truncated,
// garbage or non-finite files are refused with an error that names the file.
#include "metawall/mesh/mesh_io.h"

#include <stdlib.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <limits>
#include <random>
#include <string>
#include <vector>

#include <fmt/format.h>
#include <gtest/gtest.h>
#include <glm/geometric.hpp>

#include "temp_dir.h"

namespace metawall::mesh {
namespace {

namespace fs = std::filesystem;

using metawall::testing::TempDir;
using metawall::testing::writeFile;

// The unit cube: vertex i is (i&1, i>>1&1, i>>2&1); six quads counter-clockwise from outside.
constexpr int kQuads[6][4] = {{0, 2, 3, 1}, {4, 5, 7, 6}, {0, 1, 5, 4},
                              {2, 6, 7, 3}, {0, 4, 6, 2}, {1, 3, 7, 5}};

glm::vec3 corner(int i) {
  return glm::vec3(static_cast<float>(i & 1), static_cast<float>((i >> 1) & 1),
                   static_cast<float>((i >> 2) & 1));
}

std::vector<std::array<int, 3>> cubeTriangles() {
  std::vector<std::array<int, 3>> t;
  for (const auto& q : kQuads) {
    t.push_back({q[0], q[1], q[2]});
    t.push_back({q[0], q[2], q[3]});
  }
  return t;
}

// Ends without a newline, and every index is one digit, so that every shorter prefix is invalid.
std::string cubeOff() {
  std::string s = "OFF\n8 6 12\n";
  for (int i = 0; i < 8; ++i) {
    const glm::vec3 p = corner(i);
    s += fmt::format("{} {} {}\n", p.x, p.y, p.z);
  }
  for (int f = 0; f < 6; ++f) {
    s += fmt::format("4 {} {} {} {}{}", kQuads[f][0], kQuads[f][1], kQuads[f][2], kQuads[f][3],
                     f < 5 ? "\n" : "");
  }
  return s;
}

std::string cubePlyAscii() {
  std::string s =
      "ply\nformat ascii 1.0\ncomment cube\nelement vertex 8\nproperty float x\nproperty float y\n"
      "property float z\nelement face 12\nproperty list uchar int vertex_indices\nend_header\n";
  for (int i = 0; i < 8; ++i) {
    const glm::vec3 p = corner(i);
    s += fmt::format("{} {} {}\n", p.x, p.y, p.z);
  }
  const auto tris = cubeTriangles();
  for (size_t t = 0; t < tris.size(); ++t) {
    s += fmt::format("3 {} {} {}{}", tris[t][0], tris[t][1], tris[t][2],
                     t + 1 < tris.size() ? "\n" : "");
  }
  return s;
}

template <class T>
void put(std::string& s, T v, bool big = false) {
  char b[sizeof(T)];
  std::memcpy(b, &v, sizeof(T));
  if (big) std::reverse(b, b + sizeof(T));
  s.append(b, sizeof(T));
}

std::string cubePlyBinary(bool big, float poison = 0.0f, int poison_vertex = -1) {
  std::string s = fmt::format(
      "ply\nformat {} 1.0\nelement vertex 8\nproperty float x\nproperty float y\nproperty float z\n"
      "element face 12\nproperty list uchar int vertex_indices\nend_header\n",
      big ? "binary_big_endian" : "binary_little_endian");
  for (int i = 0; i < 8; ++i) {
    const glm::vec3 p = corner(i);
    put(s, i == poison_vertex ? poison : p.x, big);
    put(s, p.y, big);
    put(s, p.z, big);
  }
  for (const auto& t : cubeTriangles()) {
    s.push_back(3);
    for (int v : t) put(s, static_cast<int32_t>(v), big);
  }
  return s;
}

std::string cubeObj() {
  std::string s = "# cube\no cube\n";
  for (int i = 0; i < 8; ++i) {
    const glm::vec3 p = corner(i);
    s += fmt::format("v {} {} {}\n", p.x, p.y, p.z);
  }
  s += "vt 0 0\nvn 0 0 1\n";
  for (int f = 0; f < 6; ++f) {
    // Mix the reference forms: v, v/vt, v//vn, v/vt/vn.
    s += fmt::format("f {} {}/1 {}//1 {}/1/1\n", kQuads[f][0] + 1, kQuads[f][1] + 1,
                     kQuads[f][2] + 1, kQuads[f][3] + 1);
  }
  return s;
}

glm::vec3 triangleNormal(int a, int b, int c) {
  return glm::normalize(glm::cross(corner(b) - corner(a), corner(c) - corner(a)));
}

std::string cubeStlAscii() {
  std::string s = "solid cube\n";
  for (const auto& t : cubeTriangles()) {
    const glm::vec3 n = triangleNormal(t[0], t[1], t[2]);
    s += fmt::format("  facet normal {} {} {}\n    outer loop\n", n.x, n.y, n.z);
    for (int v : t) {
      const glm::vec3 p = corner(v);
      s += fmt::format("      vertex {} {} {}\n", p.x, p.y, p.z);
    }
    s += "    endloop\n  endfacet\n";
  }
  return s + "endsolid\n";
}

std::string cubeStlBinary() {
  std::string s(80, '\0');
  std::memcpy(s.data(), "metawall test cube", 18);
  const auto tris = cubeTriangles();
  put(s, static_cast<uint32_t>(tris.size()));
  for (const auto& t : tris) {
    const glm::vec3 n = triangleNormal(t[0], t[1], t[2]);
    put(s, n.x), put(s, n.y), put(s, n.z);
    for (int v : t) {
      const glm::vec3 p = corner(v);
      put(s, p.x), put(s, p.y), put(s, p.z);
    }
    put(s, static_cast<uint16_t>(0));
  }
  return s;
}

// Checks that `m` is the unit cube: 12 triangles over valid indices, area 6, volume +1 (so the
// winding came through as written: outward).
void expectCube(const core::Result<TriangleMesh>& m) {
  ASSERT_TRUE(m.ok()) << m.error().message();
  EXPECT_EQ(m->triangleCount(), 12u);
  EXPECT_EQ(m->vertexCount(), 8u);
  EXPECT_TRUE(m->normals.empty());
  double area = 0.0, volume = 0.0;
  for (size_t t = 0; t < m->indices.size(); t += 3) {
    for (int k = 0; k < 3; ++k) ASSERT_LT(m->indices[t + static_cast<size_t>(k)], m->vertexCount());
    const glm::vec3 a = m->positions[m->indices[t]], b = m->positions[m->indices[t + 1]],
                    c = m->positions[m->indices[t + 2]];
    area += 0.5 * glm::length(glm::cross(b - a, c - a));
    volume += glm::dot(a, glm::cross(b, c)) / 6.0;
  }
  EXPECT_NEAR(area, 6.0, 1e-5);
  EXPECT_NEAR(volume, 1.0, 1e-5);
  const Bounds b = computeBounds(*m);
  EXPECT_EQ(b.min, glm::vec3(0.0f));
  EXPECT_EQ(b.max, glm::vec3(1.0f));
}

void expectRefusedNaming(const core::Result<TriangleMesh>& m, const std::string& path,
                         const std::string& what = "") {
  ASSERT_FALSE(m.ok()) << path << " was accepted";
  EXPECT_NE(m.error().message().find(path), std::string::npos) << m.error().message();
  if (!what.empty()) {
    EXPECT_NE(m.error().message().find(what), std::string::npos) << m.error().message();
  }
}

TEST(MeshIo, ReadsAsciiOffAndTriangulatesQuads) {
  TempDir dir;
  expectCube(readMeshFile(writeFile(dir.file("cube.off"), cubeOff())));
}

TEST(MeshIo, ReadsAsciiPly) {
  TempDir dir;
  expectCube(readMeshFile(writeFile(dir.file("cube.ply"), cubePlyAscii())));
}

TEST(MeshIo, ReadsBinaryPlyOfEitherByteOrder) {
  TempDir dir;
  expectCube(readMeshFile(writeFile(dir.file("le.ply"), cubePlyBinary(false))));
  expectCube(readMeshFile(writeFile(dir.file("be.ply"), cubePlyBinary(true))));
}

TEST(MeshIo, ReadsObjWithEveryReferenceForm) {
  TempDir dir;
  expectCube(readMeshFile(writeFile(dir.file("cube.obj"), cubeObj())));
}

TEST(MeshIo, ReadsAsciiAndBinaryStl) {
  TempDir dir;
  expectCube(readMeshFile(writeFile(dir.file("ascii.stl"), cubeStlAscii())));
  expectCube(readMeshFile(writeFile(dir.file("binary.stl"), cubeStlBinary())));
}

TEST(MeshIo, ExtensionIsCaseInsensitive) {
  TempDir dir;
  expectCube(readMeshFile(writeFile(dir.file("CUBE.PLY"), cubePlyBinary(false))));
}

// Every prefix of the file, except the ones that only drop trailing whitespace.
void expectEveryPrefixRefused(const TempDir& dir, const std::string& name,
                              const std::string& bytes) {
  size_t end = bytes.size();
  while (end > 0 && std::isspace(static_cast<unsigned char>(bytes[end - 1]))) --end;
  const std::string path = dir.file(name);
  for (size_t n = 0; n < end; ++n) {
    writeFile(path, bytes.substr(0, n));
    const auto m = readMeshFile(path);
    ASSERT_FALSE(m.ok()) << name << " cut to " << n << " of " << bytes.size()
                         << " bytes was accepted";
    ASSERT_NE(m.error().message().find(path), std::string::npos) << m.error().message();
  }
}

TEST(MeshIo, RefusesEveryTruncationOfOff) {
  TempDir dir;
  expectEveryPrefixRefused(dir, "cut.off", cubeOff());
}

TEST(MeshIo, RefusesEveryTruncationOfBinaryPly) {
  TempDir dir;
  expectEveryPrefixRefused(dir, "cut.ply", cubePlyBinary(false));
}

TEST(MeshIo, RefusesEveryTruncationOfBinaryStl) {
  TempDir dir;
  expectEveryPrefixRefused(dir, "cut.stl", cubeStlBinary());
}

TEST(MeshIo, RefusesEveryTruncationOfAsciiPly) {
  TempDir dir;
  expectEveryPrefixRefused(dir, "cut.ply", cubePlyAscii());
}

TEST(MeshIo, RefusesTruncatedAsciiStl) {
  TempDir dir;
  const std::string bytes = cubeStlAscii();
  for (double f : {0.05, 0.3, 0.5, 0.77, 0.95, 0.99}) {
    const size_t n = static_cast<size_t>(f * static_cast<double>(bytes.size()));
    const std::string path = writeFile(dir.file("cut.stl"), bytes.substr(0, n));
    expectRefusedNaming(readMeshFile(path), path);
  }
}

// OBJ declares no counts: a file cut at the end of a line is a valid, smaller OBJ. A cut inside a
// vertex or face line is refused.
TEST(MeshIo, RefusesObjCutInsideALine) {
  TempDir dir;
  const std::string bytes = cubeObj();
  const size_t v = bytes.find("v 1 0 0");
  const size_t f = bytes.find("f 2 4/1");
  for (size_t n : {v + 5, v + 6, f + 2, f + 7, f + 8, f + 10, f + 11, f + 15, f + 17}) {
    const std::string path = writeFile(dir.file("cut.obj"), bytes.substr(0, n));
    expectRefusedNaming(readMeshFile(path), path);
  }
}

TEST(MeshIo, RefusesGarbageOfEveryExtension) {
  TempDir dir;
  std::mt19937 rng(7);
  std::string junk(4096, '\0');
  for (char& c : junk) c = static_cast<char>(rng() & 0xff);
  for (const char* ext : {"off", "ply", "obj", "stl"}) {
    const std::string path = writeFile(dir.file(std::string("junk.") + ext), junk);
    expectRefusedNaming(readMeshFile(path), path);
  }
}

TEST(MeshIo, RefusesNonFiniteCoordinates) {
  TempDir dir;
  const std::string nan_path = writeFile(
      dir.file("nan.ply"), cubePlyBinary(false, std::numeric_limits<float>::quiet_NaN(), 5));
  expectRefusedNaming(readMeshFile(nan_path), nan_path, "vertex 5 has a non-finite coordinate");
  const std::string inf_path = writeFile(
      dir.file("inf.ply"), cubePlyBinary(true, std::numeric_limits<float>::infinity(), 2));
  expectRefusedNaming(readMeshFile(inf_path), inf_path, "vertex 2 has a non-finite coordinate");
  std::string off = cubeOff();
  off.replace(off.find("1 0 0\n"), 5, "1 nan 0");
  const std::string off_path = writeFile(dir.file("nan.off"), off);
  expectRefusedNaming(readMeshFile(off_path), off_path, "vertex 1 has a non-finite coordinate");
  std::string ply = cubePlyAscii();
  ply.replace(ply.find("0 1 1\n"), 5, "0 1 inf");
  const std::string ply_path = writeFile(dir.file("inf.ply"), ply);
  expectRefusedNaming(readMeshFile(ply_path), ply_path, "vertex 6 has a non-finite coordinate");
}

TEST(MeshIo, RefusesMissingFilesUnknownExtensionsAndEmptyMeshes) {
  TempDir dir;
  expectRefusedNaming(readMeshFile(dir.file("absent.ply")), dir.file("absent.ply"), "no such file");
  const std::string xyz = writeFile(dir.file("cube.xyz"), cubeOff());
  expectRefusedNaming(readMeshFile(xyz), xyz, "unknown mesh file extension");
  const std::string empty = writeFile(dir.file("empty.off"), "");
  expectRefusedNaming(readMeshFile(empty), empty);
  const std::string no_faces =
      writeFile(dir.file("points.off"), "OFF\n3 0 0\n0 0 0\n1 0 0\n0 1 0\n");
  expectRefusedNaming(readMeshFile(no_faces), no_faces, "no triangles");
}

TEST(MeshIo, RefusesIndicesOutOfRange) {
  TempDir dir;
  const std::string off =
      writeFile(dir.file("bad.off"), "OFF\n3 1 0\n0 0 0\n1 0 0\n0 1 0\n3 0 1 3\n");
  expectRefusedNaming(readMeshFile(off), off, "vertex '3' of 3");
  const std::string obj = writeFile(dir.file("bad.obj"), "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 4\n");
  expectRefusedNaming(readMeshFile(obj), obj, "vertex 4");
}

TEST(MeshIo, RefusesOffThatOpenMeshWouldMisread) {
  TempDir dir;
  const std::string comment = writeFile(
      dir.file("comment.off"), "OFF\n# made by hand\n3 1 0\n0 0 0\n1 0 0\n0 1 0\n3 0 1 2\n");
  expectRefusedNaming(readMeshFile(comment), comment, "comments are not supported");
  const std::string inline_counts =
      writeFile(dir.file("inline.off"), "OFF 3 1 0\n0 0 0\n1 0 0\n0 1 0\n3 0 1 2\n");
  expectRefusedNaming(readMeshFile(inline_counts), inline_counts,
                      "counts must be on the line after");
  const std::string colours =
      writeFile(dir.file("colours.off"), "OFF\n3 1 0\n0 0 0\n1 0 0\n0 1 0\n3 0 1 2 255 0 0\n");
  expectRefusedNaming(readMeshFile(colours), colours, "COFF");
}

TEST(MeshIo, RefusesOffWithFewerFacesThanDeclared) {
  TempDir dir;
  std::string off = cubeOff();
  off.replace(off.find("8 6 12"), 6, "8 7 12");
  const std::string path = writeFile(dir.file("short.off"), off);
  expectRefusedNaming(readMeshFile(path), path, "truncated");
}

TEST(MeshIo, WritesPlyAndOffThatReadBack) {
  TempDir dir;
  TriangleMesh cube;
  for (int i = 0; i < 8; ++i)
    cube.positions.push_back(corner(i) * 0.1f + glm::vec3(1e-3f, -2.5f, 7.0f));
  for (const auto& t : cubeTriangles()) {
    for (int v : t) cube.indices.push_back(static_cast<uint32_t>(v));
  }
  for (const char* name : {"out.ply", "out.off"}) {
    const std::string path = dir.file(name);
    ASSERT_TRUE(writeMeshFile(path, cube).ok());
    const auto back = readMeshFile(path);
    ASSERT_TRUE(back.ok()) << back.error().message();
    EXPECT_EQ(back->positions, cube.positions) << name;
    EXPECT_EQ(back->indices, cube.indices) << name;
  }
  computeVertexNormals(cube);
  ASSERT_TRUE(writeMeshFile(dir.file("normals.ply"), cube).ok());
  EXPECT_TRUE(readMeshFile(dir.file("normals.ply")).ok());
  EXPECT_FALSE(writeMeshFile(dir.file("out.stl"), cube).ok());
}

}  // namespace
}  // namespace metawall::mesh

// Tests of the glTF 2.0 reader (gltf_reader.h, through readMeshFile for .gltf and .glb): the
// files are built here, as JSON with a base64 data: URI buffer and as binary glTF, and every
// refusal names the file and what is wrong.
#include "metawall/mesh/gltf_reader.h"

#include <array>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <limits>
#include <string>
#include <vector>

#include <fmt/format.h>
#include <gtest/gtest.h>

#include "metawall/mesh/mesh_io.h"
#include "temp_dir.h"

namespace metawall::mesh {
namespace {

using metawall::testing::TempDir;
using metawall::testing::writeFile;

constexpr int kU8 = 5121;
constexpr int kU16 = 5123;
constexpr int kU32 = 5125;
constexpr int kFloat = 5126;

std::string base64(const std::string& in) {
  static const char* k = "ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";
  std::string out;
  size_t i = 0;
  for (; i + 2 < in.size(); i += 3) {
    const uint32_t v = uint32_t(uint8_t(in[i])) << 16 | uint32_t(uint8_t(in[i + 1])) << 8 |
                       uint32_t(uint8_t(in[i + 2]));
    out += {k[v >> 18], k[(v >> 12) & 63], k[(v >> 6) & 63], k[v & 63]};
  }
  if (i + 1 == in.size()) {
    const uint32_t v = uint32_t(uint8_t(in[i])) << 16;
    out += {k[v >> 18], k[(v >> 12) & 63], '=', '='};
  } else if (i + 2 == in.size()) {
    const uint32_t v = uint32_t(uint8_t(in[i])) << 16 | uint32_t(uint8_t(in[i + 1])) << 8;
    out += {k[v >> 18], k[(v >> 12) & 63], k[(v >> 6) & 63], '='};
  }
  return out;
}

void putU32(std::string& s, uint32_t v) {
  for (int b = 0; b < 4; ++b) s += char((v >> (8 * b)) & 0xff);
}

// Builds a glTF document: one buffer, views and accessors appended by the helpers, meshes and
// nodes given as JSON by the test.
struct Gltf {
  std::string bin;
  std::vector<std::string> views;
  std::vector<std::string> accessors;
  std::vector<std::string> meshes;
  std::vector<std::string> nodes;
  std::string scenes = R"("scene": 0, "scenes": [{"nodes": [0]}])";

  int view(const std::string& bytes) {
    while (bin.size() % 4 != 0) bin += '\0';
    views.push_back(fmt::format(R"({{"buffer": 0, "byteOffset": {}, "byteLength": {}}})",
                                bin.size(), bytes.size()));
    bin += bytes;
    return int(views.size()) - 1;
  }
  int accessor(int view_index, int component, size_t count, const char* type) {
    accessors.push_back(fmt::format(R"({{"bufferView": {}, "componentType": {}, "count": {}, )"
                                    R"("type": "{}"}})",
                                    view_index, component, count, type));
    return int(accessors.size()) - 1;
  }
  int positions(const std::vector<std::array<float, 3>>& p) {
    std::string bytes(p.size() * 12, '\0');
    std::memcpy(bytes.data(), p.data(), bytes.size());
    return accessor(view(bytes), kFloat, p.size(), "VEC3");
  }
  int indices(const std::vector<uint32_t>& idx, int component) {
    std::string bytes;
    for (uint32_t i : idx) {
      bytes += char(i & 0xff);
      if (component != kU8) bytes += char((i >> 8) & 0xff);
      if (component == kU32) bytes += {char((i >> 16) & 0xff), char((i >> 24) & 0xff)};
    }
    return accessor(view(bytes), component, idx.size(), "SCALAR");
  }
  std::string document(const std::string& buffer_uri) const {
    auto join = [](const std::vector<std::string>& v) {
      std::string s;
      for (size_t i = 0; i < v.size(); ++i) s += (i ? ", " : "") + v[i];
      return s;
    };
    return fmt::format(
        R"({{"asset": {{"version": "2.0"}}, {}, "nodes": [{}], "meshes": [{}], )"
        R"("accessors": [{}], "bufferViews": [{}], "buffers": [{{"byteLength": {}{}}}]}})",
        scenes, join(nodes), join(meshes), join(accessors), join(views), bin.size(), buffer_uri);
  }
  std::string gltf() const {
    return document(R"(, "uri": "data:application/octet-stream;base64,)" + base64(bin) + "\"");
  }
  std::string glb() const {
    std::string json = document("");
    while (json.size() % 4 != 0) json += ' ';
    std::string b = bin;
    while (b.size() % 4 != 0) b += '\0';
    std::string out = "glTF";
    putU32(out, 2);
    putU32(out, uint32_t(12 + 8 + json.size() + 8 + b.size()));
    putU32(out, uint32_t(json.size()));
    putU32(out, 0x4E4F534A);
    out += json;
    putU32(out, uint32_t(b.size()));
    putU32(out, 0x004E4942);
    out += b;
    return out;
  }
};

const std::vector<std::array<float, 3>> kTriangle = {{0, 0, 0}, {1, 0, 0}, {0, 1, 0}};

// One mesh of one primitive, one node holding it.
Gltf simple(const std::vector<std::array<float, 3>>& p, const std::string& primitive_extra) {
  Gltf g;
  const int pos = g.positions(p);
  g.meshes.push_back(
      fmt::format(R"({{"name": "part", "primitives": [{{"attributes": {{"POSITION": {}}}{}}}]}})",
                  pos, primitive_extra));
  g.nodes.push_back(R"({"mesh": 0})");
  return g;
}

class GltfReader : public ::testing::Test {
 protected:
  core::Result<TriangleMesh> readAs(const std::string& name, const std::string& bytes) {
    return readMeshFile(writeFile(dir_.file(name), bytes));
  }
  // Reads both forms; they must agree.
  TriangleMesh readBoth(const Gltf& g) {
    auto a = readAs("m.gltf", g.gltf());
    auto b = readAs("m.glb", g.glb());
    EXPECT_TRUE(a) << (a ? "" : a.error().message());
    EXPECT_TRUE(b) << (b ? "" : b.error().message());
    if (!a || !b) return {};
    EXPECT_EQ(a->indices, b->indices);
    EXPECT_EQ(a->positions, b->positions);
    return *a;
  }
  // Both forms are refused with an error that names the file and contains `what`.
  void expectRefused(const Gltf& g, const std::string& what) {
    for (const char* name : {"bad.gltf", "bad.glb"}) {
      auto r = readAs(name, std::string(name).ends_with(".glb") ? g.glb() : g.gltf());
      ASSERT_FALSE(r) << name << " was read";
      EXPECT_NE(r.error().message().find(dir_.file(name)), std::string::npos)
          << r.error().message();
      EXPECT_NE(r.error().message().find(what), std::string::npos) << r.error().message();
    }
  }
  TempDir dir_;
};

void expectNear(const glm::vec3& got, glm::vec3 want) {
  EXPECT_NEAR(got.x, want.x, 1e-5f);
  EXPECT_NEAR(got.y, want.y, 1e-5f);
  EXPECT_NEAR(got.z, want.z, 1e-5f);
}

TEST_F(GltfReader, TwoNodeSceneAppliesTheChildsAndTheParentsTransforms) {
  Gltf g;
  const int pos = g.positions(kTriangle);
  const int idx = g.indices({0, 1, 2}, kU16);
  g.meshes.push_back(fmt::format(
      R"({{"primitives": [{{"attributes": {{"POSITION": {}}}, "indices": {}, "mode": 4}}]}})", pos,
      idx));
  const double h = std::sqrt(0.5);
  // The parent turns 90° about z; the child scales by 2, then moves by (1, 2, 3).
  g.nodes.push_back(fmt::format(R"({{"rotation": [0, 0, {}, {}], "children": [1]}})", h, h));
  g.nodes.push_back(R"({"translation": [1, 2, 3], "scale": [2, 2, 2], "mesh": 0})");
  const TriangleMesh m = readBoth(g);
  ASSERT_EQ(m.positions.size(), 3u);
  EXPECT_EQ(m.indices, (std::vector<uint32_t>{0, 1, 2}));
  // p -> Rz90(2p + (1, 2, 3)); Rz90 takes (x, y) to (-y, x).
  expectNear(m.positions[0], {-2, 1, 3});
  expectNear(m.positions[1], {-2, 3, 3});
  expectNear(m.positions[2], {-4, 1, 3});
  EXPECT_TRUE(m.normals.empty());
}

TEST_F(GltfReader, MatrixNodesAndInstancesEachGetTheirOwnVertices) {
  Gltf g = simple(kTriangle, "");
  g.nodes[0] = R"({"children": [1, 2]})";
  g.nodes.push_back(R"({"mesh": 0, "matrix": [1,0,0,0, 0,1,0,0, 0,0,1,0, 10,0,0,1]})");
  g.nodes.push_back(R"({"mesh": 0})");
  const TriangleMesh m = readBoth(g);
  ASSERT_EQ(m.positions.size(), 6u);
  EXPECT_EQ(m.indices, (std::vector<uint32_t>{0, 1, 2, 3, 4, 5}));
  expectNear(m.positions[1], {11, 0, 0});
  expectNear(m.positions[4], {1, 0, 0});
}

TEST_F(GltfReader, AMirroringTransformKeepsTheWindingCounterClockwise) {
  Gltf g = simple(kTriangle, "");
  g.nodes[0] = R"({"mesh": 0, "scale": [-1, 1, 1]})";
  const TriangleMesh m = readBoth(g);
  EXPECT_EQ(m.indices, (std::vector<uint32_t>{0, 2, 1}));
  expectNear(m.positions[1], {-1, 0, 0});
}

TEST_F(GltfReader, NonIndexedTrianglesUseTheVerticesInOrder) {
  Gltf g = simple({{0, 0, 0}, {1, 0, 0}, {0, 1, 0}, {0, 0, 1}, {1, 0, 1}, {0, 1, 1}}, "");
  const TriangleMesh m = readBoth(g);
  EXPECT_EQ(m.positions.size(), 6u);
  EXPECT_EQ(m.indices, (std::vector<uint32_t>{0, 1, 2, 3, 4, 5}));
  expectNear(m.positions[5], {0, 1, 1});
}

TEST_F(GltfReader, IndicesOfEveryComponentType) {
  for (int component : {kU8, kU16, kU32}) {
    SCOPED_TRACE(component);
    Gltf g;
    const int pos = g.positions({{0, 0, 0}, {1, 0, 0}, {1, 1, 0}, {0, 1, 0}});
    const int idx = g.indices({0, 1, 2, 0, 2, 3}, component);
    g.meshes.push_back(fmt::format(
        R"({{"primitives": [{{"attributes": {{"POSITION": {}, "COLOR_0": {}}}, "indices": {}}}]}})",
        pos, pos, idx));
    g.nodes.push_back(R"({"mesh": 0})");
    const TriangleMesh m = readBoth(g);
    EXPECT_EQ(m.positions.size(), 4u);
    EXPECT_EQ(m.indices, (std::vector<uint32_t>{0, 1, 2, 0, 2, 3}));
  }
}

TEST_F(GltfReader, StripsAndFansBecomeTriangles) {
  const std::vector<std::array<float, 3>> quad = {{0, 0, 0}, {1, 0, 0}, {0, 1, 0}, {1, 1, 0}};
  const TriangleMesh strip = readBoth(simple(quad, R"(, "mode": 5)"));
  EXPECT_EQ(strip.indices, (std::vector<uint32_t>{0, 1, 2, 2, 1, 3}));
  const TriangleMesh fan = readBoth(simple(quad, R"(, "mode": 6)"));
  EXPECT_EQ(fan.indices, (std::vector<uint32_t>{0, 1, 2, 0, 2, 3}));
}

TEST_F(GltfReader, ReadsAllScenesWhenThereIsNoDefaultAndExternalBuffers) {
  Gltf g = simple(kTriangle, "");
  g.nodes.push_back(R"({"mesh": 0, "translation": [0, 0, 5]})");
  g.scenes = R"("scenes": [{"nodes": [0]}, {"nodes": [1]}])";
  EXPECT_EQ(readBoth(g).positions.size(), 6u);
  // A .gltf whose buffer is a file beside it.
  writeFile(dir_.file("m.bin"), g.bin);
  auto r = readAs("ext.gltf", g.document(R"(, "uri": "m.bin")"));
  ASSERT_TRUE(r) << r.error().message();
  EXPECT_EQ(r->positions.size(), 6u);
  // From memory, no file is read.
  auto mem = readGltfMemory(g.document(R"(, "uri": "m.bin")"), "mem.gltf");
  ASSERT_FALSE(mem);
  EXPECT_NE(mem.error().message().find("mem.gltf"), std::string::npos);
}

TEST_F(GltfReader, RefusesAnIndexOutOfRange) {
  Gltf g;
  const int pos = g.positions(kTriangle);
  const int idx = g.indices({0, 1, 7}, kU8);
  g.meshes.push_back(fmt::format(
      R"({{"name": "hull", "primitives": [{{"attributes": {{"POSITION": {}}}, "indices": {}}}]}})",
      pos, idx));
  g.nodes.push_back(R"({"mesh": 0})");
  expectRefused(g, "mesh 'hull' (mesh 0), primitive 0: accessor 1 (indices): index 2 is 7");
}

TEST_F(GltfReader, RefusesATruncatedGlbAtEveryLength) {
  const std::string glb = simple(kTriangle, "").glb();
  for (size_t n = 0; n < glb.size(); n += (n < 40 ? 1 : 7)) {
    auto r = readAs("cut.glb", glb.substr(0, n));
    ASSERT_FALSE(r) << n << " bytes were read";
    EXPECT_NE(r.error().message().find("cut.glb"), std::string::npos) << r.error().message();
  }
  auto r = readAs("cut.glb", glb.substr(0, glb.size() - 4));
  ASSERT_FALSE(r);
  EXPECT_NE(r.error().message().find("truncated"), std::string::npos) << r.error().message();
}

TEST_F(GltfReader, RefusesANonFinitePosition) {
  const float nan = std::numeric_limits<float>::quiet_NaN();
  expectRefused(simple({{0, 0, 0}, {1, nan, 0}, {0, 1, 0}}, ""),
                "accessor 0 (POSITION): vertex 1 has a non-finite coordinate");
  const float inf = std::numeric_limits<float>::infinity();
  expectRefused(simple({{0, 0, 0}, {1, 0, 0}, {0, 1, inf}}, ""), "vertex 2 has a non-finite");
}

TEST_F(GltfReader, RefusesAnAccessorBeyondItsBufferView) {
  Gltf g = simple(kTriangle, "");
  g.accessors[0] = R"({"bufferView": 0, "componentType": 5126, "count": 4, "type": "VEC3"})";
  expectRefused(g, "accessor 0 (POSITION) (4 elements from byte 0) goes beyond its buffer view");
  g.accessors[0] =
      R"({"bufferView": 0, "byteOffset": 4, "componentType": 5126, "count": 3, "type": "VEC3"})";
  expectRefused(g, "goes beyond its buffer view 0 of 36 bytes");
}

TEST_F(GltfReader, RefusesAMissingPositionAndWrongCounts) {
  Gltf g = simple(kTriangle, "");
  g.meshes[0] = R"({"primitives": [{"attributes": {"NORMAL": 0}}]})";
  expectRefused(g, "mesh 0, primitive 0: has no POSITION attribute");
  expectRefused(simple({{0, 0, 0}, {1, 0, 0}, {0, 1, 0}, {1, 1, 0}}, ""),
                "4 vertices (non-indexed) are not a multiple of 3");
}

TEST_F(GltfReader, RefusesPointsAndLines) {
  expectRefused(simple(kTriangle, R"(, "mode": 0)"),
                "mesh 'part' (mesh 0), primitive 0: mode 0 (POINTS) is not supported");
  expectRefused(simple(kTriangle, R"(, "mode": 1)"), "mode 1 (LINES) is not supported");
}

TEST_F(GltfReader, RefusesNoTrianglesCyclesAndGarbage) {
  Gltf g = simple(kTriangle, "");
  g.scenes = R"("scene": 0, "scenes": [{"nodes": []}])";
  expectRefused(g, "the file has no triangles");
  // Only degenerate triangles.
  g = Gltf();
  const int pos = g.positions(kTriangle);
  const int idx = g.indices({0, 0, 1, 2, 2, 2}, kU8);
  g.meshes.push_back(fmt::format(
      R"({{"primitives": [{{"attributes": {{"POSITION": {}}}, "indices": {}}}]}})", pos, idx));
  g.nodes.push_back(R"({"mesh": 0})");
  expectRefused(g, "no triangles");
  g = simple(kTriangle, "");
  g.nodes[0] = R"({"mesh": 0, "children": [0]})";
  expectRefused(g, "node 0 is reached twice");
  g = simple(kTriangle, "");
  g.nodes[0] = R"({"mesh": 3})";
  expectRefused(g, "node 0 refers to mesh 3 of 1");
  for (const char* name : {"junk.gltf", "junk.glb"}) {
    auto r = readAs(name, "{\"asset\": {\"version\": \"2.0\"}, \"nodes\": [");
    ASSERT_FALSE(r);
    EXPECT_NE(r.error().message().find(name), std::string::npos) << r.error().message();
  }
  auto deep = readAs("deep.gltf", std::string(100000, '[') + std::string(100000, ']'));
  ASSERT_FALSE(deep);
  EXPECT_NE(deep.error().message().find("nested deeper"), std::string::npos);
  auto empty = readAs("empty.glb", "");
  ASSERT_FALSE(empty);
  EXPECT_NE(empty.error().message().find("empty"), std::string::npos);
}

}  // namespace
// COLOR_0 (glTF 2.0 3.7.2.1): VEC3 or VEC4 of float, or of normalized unsigned bytes or shorts,
// becomes one RGBA8 (0xAABBGGRR) per vertex; alpha is 255 for VEC3.
TEST_F(GltfReader, ReadsColor0OfEveryComponentTypeAsRgba8) {
  struct Case {
    int component;
    const char* type;
    std::string bytes;
    uint32_t want0, want1, want2;
  };
  auto floats = [](std::initializer_list<float> f) {
    std::string b(f.size() * 4, '\0');
    std::memcpy(b.data(), std::data(f), b.size());
    return b;
  };
  auto shorts = [](std::initializer_list<uint16_t> v) {
    std::string b;
    for (uint16_t x : v) b += {char(x & 0xff), char(x >> 8)};
    return b;
  };
  const std::vector<Case> cases = {
      {kFloat, "VEC3", floats({1, 0, 0, 0, 1, 0, 0, 0, 0.5f}), 0xff0000ffu, 0xff00ff00u,
       0xff800000u},
      {kFloat, "VEC4", floats({1, 0, 0, 0.5f, 0, 1, 0, 1, 0, 0, 1, 0}), 0x800000ffu, 0xff00ff00u,
       0x00ff0000u},
      {kU8, "VEC4", std::string("\x10\x20\x30\x40\xff\x00\x00\xff\x00\x00\xff\x80", 12),
       0x40302010u, 0xff0000ffu, 0x80ff0000u},
      {kU8, "VEC3", std::string("\x10\x20\x30\x00\xff\x00\x00\x00\xff", 9), 0xff302010u,
       0xff00ff00u, 0xffff0000u},
      {kU16, "VEC3", shorts({65535, 0, 0, 0, 65535, 0, 0, 0, 32896}), 0xff0000ffu, 0xff00ff00u,
       0xff800000u},
  };
  for (const Case& c : cases) {
    SCOPED_TRACE(::testing::Message() << c.component << " " << c.type);
    Gltf g;
    const int pos = g.positions(kTriangle);
    const int view = g.view(c.bytes);
    g.accessors.push_back(fmt::format(
        R"({{"bufferView": {}, "componentType": {}, "count": 3, "type": "{}"{}}})", view,
        c.component, c.type, c.component == kFloat ? "" : R"(, "normalized": true)"));
    const int col = int(g.accessors.size()) - 1;
    g.meshes.push_back(fmt::format(
        R"({{"primitives": [{{"attributes": {{"POSITION": {}, "COLOR_0": {}}}}}]}})", pos, col));
    g.nodes.push_back(R"({"mesh": 0})");
    const TriangleMesh m = readBoth(g);
    ASSERT_EQ(m.colors.size(), 3u);
    EXPECT_EQ(m.colors[0], c.want0);
    EXPECT_EQ(m.colors[1], c.want1);
    EXPECT_EQ(m.colors[2], c.want2);
  }
}

TEST_F(GltfReader, WithoutColor0ThereAreNoColoursAndAPrimitiveWithoutThemIsWhite) {
  EXPECT_TRUE(readBoth(simple(kTriangle, "")).colors.empty());
  Gltf g;
  const int pos = g.positions(kTriangle);
  std::string rgb(9, '\0');
  rgb[0] = rgb[4] = rgb[8] = '\xff';
  const int view = g.view(rgb);
  g.accessors.push_back(fmt::format(
      R"({{"bufferView": {}, "componentType": {}, "count": 3, "type": "VEC3", "normalized": true}})",
      view, kU8));
  const int col = int(g.accessors.size()) - 1;
  g.meshes.push_back(fmt::format(R"({{"primitives": [{{"attributes": {{"POSITION": {}}}}}, )"
                                 R"({{"attributes": {{"POSITION": {}, "COLOR_0": {}}}}}]}})",
                                 pos, pos, col));
  g.nodes.push_back(R"({"mesh": 0})");
  const TriangleMesh m = readBoth(g);
  ASSERT_EQ(m.positions.size(), 6u);
  EXPECT_EQ(m.colors, (std::vector<uint32_t>{0xffffffffu, 0xffffffffu, 0xffffffffu, 0xff0000ffu,
                                             0xff00ff00u, 0xffff0000u}));
}

TEST_F(GltfReader, RefusesBadColor0) {
  Gltf g;
  const int pos = g.positions(kTriangle);
  const int view = g.view(std::string(8, '\x7f'));
  g.accessors.push_back(fmt::format(
      R"({{"bufferView": {}, "componentType": {}, "count": 2, "type": "VEC4", "normalized": true}})",
      view, kU8));
  g.meshes.push_back(
      fmt::format(R"({{"primitives": [{{"attributes": {{"POSITION": {}, "COLOR_0": {}}}}}]}})", pos,
                  int(g.accessors.size()) - 1));
  g.nodes.push_back(R"({"mesh": 0})");
  expectRefused(g, "(COLOR_0) has 2 elements, POSITION has 3");

  Gltf h;
  const int pos2 = h.positions(kTriangle);
  const int view2 = h.view(std::string(12, '\x7f'));
  h.accessors.push_back(fmt::format(
      R"({{"bufferView": {}, "componentType": {}, "count": 3, "type": "VEC4"}})", view2, kU8));
  h.meshes.push_back(
      fmt::format(R"({{"primitives": [{{"attributes": {{"POSITION": {}, "COLOR_0": {}}}}}]}})",
                  pos2, int(h.accessors.size()) - 1));
  h.nodes.push_back(R"({"mesh": 0})");
  expectRefused(h, "integer colours must be normalized");
}

}  // namespace metawall::mesh

#include "metawall/mesh/gltf_reader.h"

#include <algorithm>
#include <cerrno>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <exception>
#include <filesystem>
#include <fstream>
#include <limits>
#include <string>
#include <vector>

#include <fmt/format.h>
#include <glm/gtc/matrix_transform.hpp>
#include <glm/gtc/quaternion.hpp>
#include <glm/gtc/type_ptr.hpp>
#include <glm/mat4x4.hpp>
#include <glm/matrix.hpp>

// tinygltf (Debian libtinygltf-dev) is compiled here, in this one translation unit, without its
// image decoders: only geometry is read, images are skipped (see skipImage), and nlohmann json
// comes from the system (nlohmann-json3-dev). It is a system header, so our warnings stay quiet.
#define TINYGLTF_IMPLEMENTATION
#define TINYGLTF_NO_STB_IMAGE
#define TINYGLTF_NO_STB_IMAGE_WRITE
#define TINYGLTF_NO_EXTERNAL_IMAGE
#include <tiny_gltf.h>

#include "metawall/core/text.h"

namespace metawall::mesh {
namespace {

using core::Error;
using core::Result;
using core::Status;

// JSON nested deeper than this is refused before tinygltf sees it: its conversion of extras and
// extensions recurses per level, and no glTF file needs more than a handful.
constexpr int kMaxJsonDepth = 64;

// Images are not decoded; tinygltf needs a loader that accepts them.
bool skipImage(tinygltf::Image*, const int, std::string*, std::string*, int, int,
               const unsigned char*, int, void*) {
  return true;
}

// File access for buffers given by URI: regular files only (no FIFOs or devices that block or
// never end), no path expansion. `user_data` is null when no files may be read at all.
bool fileExists(const std::string& path, void* user_data) {
  std::error_code ec;
  return user_data != nullptr && std::filesystem::is_regular_file(path, ec);
}

std::string expandNothing(const std::string& path, void*) {
  return path;
}

bool readRegularFile(std::vector<unsigned char>* out, std::string* err, const std::string& path,
                     void* user_data) {
  std::error_code ec;
  if (user_data == nullptr || !std::filesystem::is_regular_file(path, ec)) {
    if (err) *err += fmt::format("'{}' is not a regular file that may be read\n", path);
    return false;
  }
  std::ifstream f(path, std::ios::binary);
  if (!f) {
    if (err) *err += fmt::format("cannot open '{}'\n", path);
    return false;
  }
  out->assign(std::istreambuf_iterator<char>(f), std::istreambuf_iterator<char>());
  if (f.bad()) {
    if (err) *err += fmt::format("cannot read '{}'\n", path);
    return false;
  }
  return true;
}

bool writeNothing(std::string* err, const std::string&, const std::vector<unsigned char>&, void*) {
  if (err) *err += "writing is not supported\n";
  return false;
}

// Depth of [ and { nesting in JSON text, outside strings.
bool jsonTooDeep(std::string_view json) {
  int depth = 0;
  bool in_string = false;
  for (size_t i = 0; i < json.size(); ++i) {
    const char c = json[i];
    if (in_string) {
      if (c == '\\') {
        ++i;
      } else if (c == '"') {
        in_string = false;
      }
    } else if (c == '"') {
      in_string = true;
    } else if (c == '[' || c == '{') {
      if (++depth > kMaxJsonDepth) return true;
    } else if (c == ']' || c == '}') {
      --depth;
    }
  }
  return false;
}

uint32_t readU32(const unsigned char* p) {
  return uint32_t(p[0]) | uint32_t(p[1]) << 8 | uint32_t(p[2]) << 16 | uint32_t(p[3]) << 24;
}

float readF32(const unsigned char* p) {
  const uint32_t u = readU32(p);
  float f;
  std::memcpy(&f, &u, sizeof f);
  return f;
}

const char* modeName(int mode) {
  switch (mode) {
    case TINYGLTF_MODE_POINTS:
      return "POINTS";
    case TINYGLTF_MODE_LINE:
      return "LINES";
    case TINYGLTF_MODE_LINE_LOOP:
      return "LINE_LOOP";
    case TINYGLTF_MODE_LINE_STRIP:
      return "LINE_STRIP";
    default:
      return "unknown";
  }
}

// The bytes of one accessor's elements: element i starts at data + i * stride.
struct AccessorView {
  const unsigned char* data = nullptr;
  size_t stride = 0;
  size_t count = 0;
};

class Reader {
 public:
  explicit Reader(const tinygltf::Model& model) : m_(model) {}

  Result<TriangleMesh> read() {
    for (const std::string& ext : m_.extensionsRequired) {
      if (ext == "KHR_draco_mesh_compression" || ext == "EXT_meshopt_compression" ||
          ext == "KHR_mesh_quantization" || ext == "EXT_mesh_gpu_instancing") {
        return Error(fmt::format("the file requires extension {}, which is not supported", ext));
      }
    }
    std::vector<std::vector<int>> roots;
    if (m_.defaultScene >= 0) {
      if (size_t(m_.defaultScene) >= m_.scenes.size())
        return Error(fmt::format("the default scene {} is not one of the {} scenes",
                                 m_.defaultScene, m_.scenes.size()));
      roots.push_back(m_.scenes[size_t(m_.defaultScene)].nodes);
    } else if (!m_.scenes.empty()) {
      for (const auto& s : m_.scenes) roots.push_back(s.nodes);
    } else {
      // No scene: the nodes that are nobody's child.
      std::vector<char> is_child(m_.nodes.size(), 0);
      for (const auto& n : m_.nodes) {
        for (int c : n.children) {
          if (c >= 0 && size_t(c) < m_.nodes.size()) is_child[size_t(c)] = 1;
        }
      }
      roots.emplace_back();
      for (size_t i = 0; i < m_.nodes.size(); ++i) {
        if (!is_child[i]) roots.back().push_back(int(i));
      }
    }
    for (size_t s = 0; s < roots.size(); ++s) {
      if (auto st = walkScene(roots[s], s); !st) return st.error();
    }
    if (out_.indices.empty()) return Error("the file has no triangles");
    return std::move(out_);
  }

 private:
  Status walkScene(const std::vector<int>& roots, size_t scene) {
    // Iterative depth-first walk; a node reached twice is a cycle or a node with two parents
    // (both invalid glTF), refused rather than followed.
    std::vector<char> seen(m_.nodes.size(), 0);
    struct Item {
      int node;
      glm::dmat4 parent;
    };
    std::vector<Item> stack;
    for (auto it = roots.rbegin(); it != roots.rend(); ++it) stack.push_back({*it, glm::dmat4(1)});
    while (!stack.empty()) {
      const Item item = stack.back();
      stack.pop_back();
      if (item.node < 0 || size_t(item.node) >= m_.nodes.size())
        return Error(
            fmt::format("scene {} refers to node {} of {}", scene, item.node, m_.nodes.size()));
      const size_t ni = size_t(item.node);
      if (seen[ni])
        return Error(fmt::format("node {} is reached twice (a cycle, or two parents)", ni));
      seen[ni] = 1;
      const tinygltf::Node& node = m_.nodes[ni];
      auto local = localTransform(node, ni);
      if (!local) return local.error();
      const glm::dmat4 world = item.parent * *local;
      if (node.mesh >= 0) {
        if (auto st = addMesh(node.mesh, world, ni); !st) return st.error();
      }
      for (auto it = node.children.rbegin(); it != node.children.rend(); ++it) {
        if (*it < 0 || size_t(*it) >= m_.nodes.size())
          return Error(fmt::format("node {} has child {} of {} nodes", ni, *it, m_.nodes.size()));
        stack.push_back({*it, world});
      }
    }
    return {};
  }

  static Result<glm::dmat4> localTransform(const tinygltf::Node& n, size_t ni) {
    const auto bad = [&](const char* what, size_t want, size_t got) {
      return Error(fmt::format("node {}: {} has {} numbers, not {}", ni, what, got, want));
    };
    if (!n.matrix.empty()) {
      if (n.matrix.size() != 16) return bad("matrix", 16, n.matrix.size());
      return glm::make_mat4(n.matrix.data());  // glTF's matrices are column-major, as glm's
    }
    if (!n.translation.empty() && n.translation.size() != 3)
      return bad("translation", 3, n.translation.size());
    if (!n.rotation.empty() && n.rotation.size() != 4) return bad("rotation", 4, n.rotation.size());
    if (!n.scale.empty() && n.scale.size() != 3) return bad("scale", 3, n.scale.size());
    glm::dmat4 m(1);
    if (!n.translation.empty())
      m = glm::translate(m, glm::dvec3(n.translation[0], n.translation[1], n.translation[2]));
    if (!n.rotation.empty()) {
      // glTF stores x, y, z, w; glm's constructor takes w first.
      m = m *
          glm::mat4_cast(glm::dquat(n.rotation[3], n.rotation[0], n.rotation[1], n.rotation[2]));
    }
    if (!n.scale.empty()) m = glm::scale(m, glm::dvec3(n.scale[0], n.scale[1], n.scale[2]));
    return m;
  }

  // Checks that accessor `index` lies in its buffer view and the view in its buffer, and that it
  // has the type and a component type of those given.
  Result<AccessorView> view(int index, int type, std::initializer_list<int> component_types,
                            const char* role) const {
    const auto err = [&](const std::string& what) {
      return Error(fmt::format("accessor {} ({}) {}", index, role, what));
    };
    if (index < 0 || size_t(index) >= m_.accessors.size())
      return Error(fmt::format("accessor {} ({}) is not one of the {} accessors", index, role,
                               m_.accessors.size()));
    const tinygltf::Accessor& a = m_.accessors[size_t(index)];
    if (a.sparse.isSparse) return err("is sparse, which is not supported");
    if (a.type != type) return err(fmt::format("has type {}, expected {}", a.type, type));
    if (std::find(component_types.begin(), component_types.end(), a.componentType) ==
        component_types.end())
      return err(fmt::format("has unsupported component type {}", a.componentType));
    if (a.count == 0) return err("has no elements");
    if (a.bufferView < 0 || size_t(a.bufferView) >= m_.bufferViews.size())
      return err(fmt::format("has no buffer view (bufferView {} of {})", a.bufferView,
                             m_.bufferViews.size()));
    const tinygltf::BufferView& bv = m_.bufferViews[size_t(a.bufferView)];
    if (bv.buffer < 0 || size_t(bv.buffer) >= m_.buffers.size())
      return err(fmt::format("is in buffer view {}, whose buffer {} is not one of the {} buffers",
                             a.bufferView, bv.buffer, m_.buffers.size()));
    const size_t buffer_size = m_.buffers[size_t(bv.buffer)].data.size();
    if (bv.byteOffset > buffer_size || bv.byteLength > buffer_size - bv.byteOffset)
      return err(
          fmt::format("is in buffer view {} (bytes {} + {}), beyond its buffer {} of {} "
                      "bytes",
                      a.bufferView, bv.byteOffset, bv.byteLength, bv.buffer, buffer_size));
    const size_t element = size_t(tinygltf::GetComponentSizeInBytes(uint32_t(a.componentType))) *
                           size_t(tinygltf::GetNumComponentsInType(uint32_t(a.type)));
    const size_t stride = bv.byteStride != 0 ? bv.byteStride : element;
    if (stride < element)
      return err(
          fmt::format("has a byte stride of {}, less than its {}-byte elements", stride, element));
    if (a.byteOffset > bv.byteLength || element > bv.byteLength - a.byteOffset ||
        (a.count - 1) > (bv.byteLength - a.byteOffset - element) / stride)
      return err(
          fmt::format("({} elements from byte {}) goes beyond its buffer view {} of {} bytes",
                      a.count, a.byteOffset, a.bufferView, bv.byteLength));
    AccessorView v;
    v.data = m_.buffers[size_t(bv.buffer)].data.data() + bv.byteOffset + a.byteOffset;
    v.stride = stride;
    v.count = a.count;
    return v;
  }

  Status addMesh(int mesh_index, const glm::dmat4& world, size_t node) {
    if (size_t(mesh_index) >= m_.meshes.size())
      return Error(
          fmt::format("node {} refers to mesh {} of {}", node, mesh_index, m_.meshes.size()));
    const tinygltf::Mesh& mesh = m_.meshes[size_t(mesh_index)];
    for (size_t p = 0; p < mesh.primitives.size(); ++p) {
      const std::string where = mesh.name.empty()
                                    ? fmt::format("mesh {}, primitive {}", mesh_index, p)
                                    : fmt::format("mesh '{}' (mesh {}), primitive {}",
                                                  mesh.name.substr(0, 80), mesh_index, p);
      if (auto st = addPrimitive(mesh.primitives[p], world); !st) return st.error().context(where);
    }
    return {};
  }

  Status addPrimitive(const tinygltf::Primitive& prim, const glm::dmat4& world) {
    const int mode = prim.mode;
    if (mode != TINYGLTF_MODE_TRIANGLES && mode != TINYGLTF_MODE_TRIANGLE_STRIP &&
        mode != TINYGLTF_MODE_TRIANGLE_FAN) {
      return Error(
          fmt::format("mode {} ({}) is not supported: only triangles (TRIANGLES, "
                      "TRIANGLE_STRIP, TRIANGLE_FAN) are read",
                      mode, modeName(mode)));
    }
    const auto pos_it = prim.attributes.find("POSITION");
    if (pos_it == prim.attributes.end()) return Error("has no POSITION attribute");
    // NORMAL and TEXCOORD_n are ignored (normals are computed later); COLOR_0 is read below.
    auto pv = view(pos_it->second, TINYGLTF_TYPE_VEC3, {TINYGLTF_COMPONENT_TYPE_FLOAT}, "POSITION");
    if (!pv) return pv.error();
    const size_t nv = pv->count;
    if (nv >= UINT32_MAX - out_.positions.size())
      return Error("the file has more vertices than 32-bit indices hold");

    // Corner indices, local to this primitive.
    std::vector<uint32_t> corners;
    if (prim.indices >= 0) {
      auto iv = view(prim.indices, TINYGLTF_TYPE_SCALAR,
                     {TINYGLTF_COMPONENT_TYPE_UNSIGNED_BYTE, TINYGLTF_COMPONENT_TYPE_UNSIGNED_SHORT,
                      TINYGLTF_COMPONENT_TYPE_UNSIGNED_INT},
                     "indices");
      if (!iv) return iv.error();
      const int ct = m_.accessors[size_t(prim.indices)].componentType;
      corners.resize(iv->count);
      for (size_t i = 0; i < iv->count; ++i) {
        const unsigned char* e = iv->data + i * iv->stride;
        const uint32_t v = ct == TINYGLTF_COMPONENT_TYPE_UNSIGNED_BYTE ? uint32_t(e[0])
                           : ct == TINYGLTF_COMPONENT_TYPE_UNSIGNED_SHORT
                               ? uint32_t(e[0] | e[1] << 8)
                               : readU32(e);
        if (v >= nv)
          return Error(
              fmt::format("accessor {} (indices): index {} is {}, but POSITION has {} "
                          "vertices",
                          prim.indices, i, v, nv));
        corners[i] = v;
      }
    } else {
      corners.resize(nv);
      for (size_t i = 0; i < nv; ++i) corners[i] = uint32_t(i);
    }
    const char* counted = prim.indices >= 0 ? "indices" : "vertices (non-indexed)";
    if (mode == TINYGLTF_MODE_TRIANGLES && corners.size() % 3 != 0)
      return Error(
          fmt::format("{} {} are not a multiple of 3 (TRIANGLES)", corners.size(), counted));
    if (mode != TINYGLTF_MODE_TRIANGLES && corners.size() < 3)
      return Error(
          fmt::format("{} {} are too few for a triangle strip or fan", corners.size(), counted));

    std::vector<glm::vec3> positions(nv);
    for (size_t i = 0; i < nv; ++i) {
      const unsigned char* e = pv->data + i * pv->stride;
      const glm::dvec4 local(readF32(e), readF32(e + 4), readF32(e + 8), 1.0);
      if (!std::isfinite(local.x) || !std::isfinite(local.y) || !std::isfinite(local.z))
        return Error(fmt::format("accessor {} (POSITION): vertex {} has a non-finite coordinate",
                                 pos_it->second, i));
      const glm::vec3 p(world * local);
      if (!std::isfinite(p.x) || !std::isfinite(p.y) || !std::isfinite(p.z))
        return Error(fmt::format("vertex {} is not finite after its node's transform", i));
      positions[i] = p;
    }

    // A transform that mirrors flips the winding (glTF: clockwise when the determinant is
    // negative); swapping two corners keeps every triangle counter-clockwise from outside.
    const bool flip = glm::determinant(world) < 0;
    const auto base = uint32_t(out_.positions.size());
    std::vector<uint32_t> tris;
    const auto add = [&](uint32_t a, uint32_t b, uint32_t c) {
      if (a == b || b == c || a == c) return;  // degenerate, as the other readers drop them
      if (flip) std::swap(b, c);
      tris.insert(tris.end(), {base + a, base + b, base + c});
    };
    if (mode == TINYGLTF_MODE_TRIANGLES) {
      for (size_t i = 0; i + 2 < corners.size(); i += 3)
        add(corners[i], corners[i + 1], corners[i + 2]);
    } else if (mode == TINYGLTF_MODE_TRIANGLE_STRIP) {
      for (size_t i = 0; i + 2 < corners.size(); ++i) {
        if (i % 2 == 0) {
          add(corners[i], corners[i + 1], corners[i + 2]);
        } else {
          add(corners[i + 1], corners[i], corners[i + 2]);
        }
      }
    } else {
      for (size_t i = 1; i + 1 < corners.size(); ++i) add(corners[0], corners[i], corners[i + 1]);
    }
    std::vector<uint32_t> colors;
    if (const auto col_it = prim.attributes.find("COLOR_0"); col_it != prim.attributes.end()) {
      auto c = readColors(col_it->second, nv);
      if (!c) return c.error();
      colors = std::move(*c);
    }
    // Once any primitive has colours, the vertices of those without are white (glTF's default
    // for a missing COLOR_0 multiplies the material by 1).
    if (!colors.empty() && !coloured_) {
      out_.colors.assign(out_.positions.size(), kWhite);
      coloured_ = true;
    }
    if (coloured_) {
      if (colors.empty()) colors.assign(nv, kWhite);
      out_.colors.insert(out_.colors.end(), colors.begin(), colors.end());
    }
    out_.positions.insert(out_.positions.end(), positions.begin(), positions.end());
    out_.indices.insert(out_.indices.end(), tris.begin(), tris.end());
    return {};
  }

  static constexpr uint32_t kWhite = 0xffffffffu;

  // COLOR_0 as RGBA8 (0xAABBGGRR): VEC3 or VEC4 of float, normalized unsigned byte or short.
  // Linear glTF colours are stored as they are (no sRGB conversion): the renderer multiplies its
  // lighting by them as it does with its default colour.
  Result<std::vector<uint32_t>> readColors(int accessor, size_t nv) const {
    if (accessor < 0 || size_t(accessor) >= m_.accessors.size())
      return Error(fmt::format("accessor {} (COLOR_0) is not one of the {} accessors", accessor,
                               m_.accessors.size()));
    const tinygltf::Accessor& a = m_.accessors[size_t(accessor)];
    const int type = a.type == TINYGLTF_TYPE_VEC4 ? TINYGLTF_TYPE_VEC4 : TINYGLTF_TYPE_VEC3;
    auto cv = view(accessor, type,
                   {TINYGLTF_COMPONENT_TYPE_FLOAT, TINYGLTF_COMPONENT_TYPE_UNSIGNED_BYTE,
                    TINYGLTF_COMPONENT_TYPE_UNSIGNED_SHORT},
                   "COLOR_0");
    if (!cv) return cv.error();
    if (cv->count != nv)
      return Error(fmt::format("accessor {} (COLOR_0) has {} elements, POSITION has {}", accessor,
                               cv->count, nv));
    if (a.componentType != TINYGLTF_COMPONENT_TYPE_FLOAT && !a.normalized)
      return Error(fmt::format(
          "accessor {} (COLOR_0): integer colours must be normalized (glTF 2.0, 3.7.2.1)",
          accessor));
    const int components = type == TINYGLTF_TYPE_VEC4 ? 4 : 3;
    std::vector<uint32_t> out(nv);
    for (size_t i = 0; i < nv; ++i) {
      const unsigned char* e = cv->data + i * cv->stride;
      uint32_t rgba = 0;
      for (int k = 0; k < 4; ++k) {
        uint32_t byte = 255;
        if (k < components) {
          if (a.componentType == TINYGLTF_COMPONENT_TYPE_UNSIGNED_BYTE) {
            byte = e[k];
          } else if (a.componentType == TINYGLTF_COMPONENT_TYPE_UNSIGNED_SHORT) {
            const uint32_t v = uint32_t(e[2 * k] | e[2 * k + 1] << 8);
            byte = (v * 255 + 32767) / 65535;
          } else {
            const float f = readF32(e + 4 * k);
            if (!std::isfinite(f))
              return Error(fmt::format("accessor {} (COLOR_0): vertex {} has a non-finite colour",
                                       accessor, i));
            byte = f <= 0 ? 0 : f >= 1 ? 255 : uint32_t(std::lround(f * 255.0f));
          }
        }
        rgba |= byte << (8 * k);
      }
      out[i] = rgba;
    }
    return out;
  }

  const tinygltf::Model& m_;
  TriangleMesh out_;
  bool coloured_ = false;  // some primitive so far had COLOR_0: out_.colors is one per vertex
};

// `base_dir` empty: no external files may be read.
Result<TriangleMesh> parse(std::string_view bytes, const std::string& name,
                           const std::string& base_dir, bool files) {
  if (bytes.empty()) return Error(name + ": empty file");
  if (bytes.size() > std::numeric_limits<uint32_t>::max())
    return Error(name + ": larger than 4 GiB, which glTF cannot be");
  const bool binary = bytes.size() >= 4 && bytes.substr(0, 4) == "glTF";
  std::string_view json = bytes;
  if (binary) {
    if (bytes.size() < 20) return Error(name + ": truncated glTF binary (no complete header)");
    const auto* u = reinterpret_cast<const unsigned char*>(bytes.data());
    const uint32_t length = readU32(u + 8);
    const uint32_t json_length = readU32(u + 12);
    if (length > bytes.size())
      return Error(
          fmt::format("{}: truncated glTF binary: the header declares {} bytes, the file "
                      "has {}",
                      name, length, bytes.size()));
    if (json_length > bytes.size() - 20)
      return Error(
          fmt::format("{}: truncated glTF binary: the JSON chunk declares {} bytes, {} "
                      "follow",
                      name, json_length, bytes.size() - 20));
    json = bytes.substr(20, json_length);
  }
  if (jsonTooDeep(json))
    return Error(fmt::format("{}: JSON nested deeper than {} levels", name, kMaxJsonDepth));

  tinygltf::TinyGLTF loader;
  loader.SetImageLoader(skipImage, nullptr);
  static int allow = 1;
  loader.SetFsCallbacks(tinygltf::FsCallbacks{fileExists, expandNothing, readRegularFile,
                                              writeNothing, files ? &allow : nullptr});
  tinygltf::Model model;
  std::string err;
  std::string warn;
  bool ok = false;
  try {
    if (binary) {
      ok = loader.LoadBinaryFromMemory(&model, &err, &warn,
                                       reinterpret_cast<const unsigned char*>(bytes.data()),
                                       static_cast<unsigned int>(bytes.size()), base_dir);
    } else {
      ok = loader.LoadASCIIFromString(&model, &err, &warn, bytes.data(),
                                      static_cast<unsigned int>(bytes.size()), base_dir);
    }
  } catch (const std::exception& ex) {
    ok = false;
    err = ex.what();
  }
  if (!ok) {
    std::replace(err.begin(), err.end(), '\n', ' ');
    const std::string_view said = core::trim(err);
    return Error(fmt::format("{}: not a valid glTF {} file{}{}", name, binary ? "binary" : "JSON",
                             said.empty() ? "" : ": ", said.substr(0, 400)));
  }
  auto mesh = Reader(model).read();
  if (!mesh) return mesh.error().context(name);
  return mesh;
}

}  // namespace

Result<TriangleMesh> readGltfFile(const std::string& path) {
  std::error_code ec;
  if (!std::filesystem::exists(path, ec)) return Error(path + ": no such file");
  if (!std::filesystem::is_regular_file(path, ec)) return Error(path + ": not a regular file");
  std::ifstream f(path, std::ios::binary);
  if (!f) return Error(fmt::format("{}: cannot open: {}", path, std::strerror(errno)));
  std::string data((std::istreambuf_iterator<char>(f)), std::istreambuf_iterator<char>());
  if (f.bad()) return Error(fmt::format("{}: read error", path));
  std::string dir = std::filesystem::path(path).parent_path().string();
  if (dir.empty()) dir = ".";
  return parse(data, path, dir, true);
}

Result<TriangleMesh> readGltfMemory(std::string_view bytes, const std::string& name) {
  return parse(bytes, name, "", false);
}

}  // namespace metawall::mesh

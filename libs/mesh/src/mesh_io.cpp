#include "metawall/mesh/mesh_io.h"

#include <algorithm>
#include <bit>
#include <cerrno>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <iostream>
#include <memory>
#include <mutex>
#include <optional>
#include <sstream>
#include <string_view>
#include <vector>

#include <fmt/format.h>

// OpenMesh's headers are not warning-clean under our flags; MeshIO.hh must come before any
// mesh kernel header (here: none; the importer below writes straight into a TriangleMesh).
#pragma GCC diagnostic push
#pragma GCC diagnostic ignored "-Wshadow"
#pragma GCC diagnostic ignored "-Wpedantic"
#pragma GCC diagnostic ignored "-Wunused-parameter"
#pragma GCC diagnostic ignored "-Wdeprecated-copy"
#pragma GCC diagnostic ignored "-Wnon-virtual-dtor"
#include <OpenMesh/Core/IO/MeshIO.hh>
#include <OpenMesh/Core/IO/importer/BaseImporter.hh>
#pragma GCC diagnostic pop

#include "metawall/core/text.h"
#include "metawall/mesh/gltf_reader.h"

namespace metawall::mesh {
namespace {

using core::Error;
using core::Result;
using core::Status;

using core::splitWords;
using core::trim;

// Mesh files written by other programs may sign their numbers with '+'.
std::optional<double> parseNumber(std::string_view t) {
  return core::parseDouble(t, core::PlusSign::kAccepted);
}

bool isNumber(std::string_view t) {
  return parseNumber(t).has_value();
}

std::optional<long long> parseInt(std::string_view t) {
  return core::parseInt<long long>(t, core::PlusSign::kAccepted);
}

// Splits text into lines, counting them from 1; the last line need not end with a newline.
class Lines {
 public:
  explicit Lines(std::string_view text) : text_(text) {}
  bool next(std::string_view& line) {
    if (pos_ >= text_.size()) return false;
    const size_t end = text_.find('\n', pos_);
    const size_t stop = end == std::string_view::npos ? text_.size() : end;
    line = text_.substr(pos_, stop - pos_);
    pos_ = end == std::string_view::npos ? text_.size() : end + 1;
    ++number_;
    return true;
  }
  int number() const { return number_; }
  // Offset of the first byte after the last line returned.
  size_t position() const { return pos_; }

 private:
  std::string_view text_;
  size_t pos_ = 0;
  int number_ = 0;
};

// What the structural check expects OpenMesh to deliver.
struct Expected {
  uint64_t vertices = 0;
  uint64_t triangles = 0;  // sum over faces of (corners - 2)
  bool exact = true;       // false where the reader itself may drop faces (STL)
};

// ---- OFF --------------------------------------------------------------------------------------
// OpenMesh's OFF reader takes the first line as the header, then reads whitespace-separated
// tokens: no comments, counts on their own line, and in plain OFF nothing after a face's indices
// (face colours need COFF). What it would misread is refused here, with the reason.

Result<Expected> checkOff(std::string_view text) {
  Lines lines(text);
  std::string_view line;
  std::vector<std::string_view> words;
  auto nextData = [&]() {
    while (lines.next(line)) {
      words = splitWords(line);
      if (words.empty()) continue;
      return true;
    }
    return false;
  };
  if (!nextData()) return Error("empty file");
  if (lines.number() != 1) return Error("the first line must be the OFF header");
  const std::string_view magic = words[0];
  if (magic.size() < 3 || magic.substr(magic.size() - 3) != "OFF") {
    return Error(
        fmt::format("not an OFF file (first word '{}', expected OFF)", magic.substr(0, 40)));
  }
  std::string_view prefix = magic.substr(0, magic.size() - 3);
  if (prefix.starts_with("ST")) prefix.remove_prefix(2);
  const bool colours = prefix.starts_with("C");
  if (colours) prefix.remove_prefix(1);
  if (prefix.starts_with("N")) prefix.remove_prefix(1);
  if (!prefix.empty()) {
    return Error(
        fmt::format("OFF variant '{}' is not supported (OFF, COFF, NOFF, CNOFF, STOFF)", magic));
  }
  if (words.size() > 1) {
    if (words[1] == "BINARY")
      return Error("binary OFF is not supported; use ASCII OFF or binary PLY");
    return Error("line 1: the counts must be on the line after the OFF header");
  }
  auto checkComment = [&]() -> Result<bool> {
    if (words[0].front() == '#') {
      return Error(
          fmt::format("line {}: comments are not supported after the header (OpenMesh's OFF reader "
                      "cannot skip them); remove the line",
                      lines.number()));
    }
    return true;
  };
  if (!nextData()) return Error("truncated: the file ends before the vertex and face counts");
  if (auto c = checkComment(); !c) return c.error();
  auto nv = words.size() >= 2 ? parseInt(words[0]) : std::nullopt;
  auto nf = words.size() >= 2 ? parseInt(words[1]) : std::nullopt;
  if (!nv || !nf || *nv < 0 || *nf < 0 || *nv >= (1LL << 32)) {
    return Error(fmt::format("line {}: expected the vertex and face counts", lines.number()));
  }
  Expected e;
  e.vertices = static_cast<uint64_t>(*nv);
  for (long long i = 0; i < *nv; ++i) {
    if (!nextData()) {
      return Error(fmt::format(
          "truncated: the header declares {} vertices but the file ends after {}", *nv, i));
    }
    if (auto c = checkComment(); !c) return c.error();
    if (words.size() < 3)
      return Error(fmt::format("line {}: vertex {} needs 3 numbers", lines.number(), i));
    for (int k = 0; k < 3; ++k) {
      auto x = parseNumber(words[static_cast<size_t>(k)]);
      if (!x) return Error(fmt::format("line {}: vertex {} needs 3 numbers", lines.number(), i));
      if (!std::isfinite(*x))
        return Error(
            fmt::format("line {}: vertex {} has a non-finite coordinate", lines.number(), i));
    }
  }
  for (long long i = 0; i < *nf; ++i) {
    if (!nextData()) {
      return Error(fmt::format("truncated: the header declares {} faces but the file ends after {}",
                               *nf, i));
    }
    if (auto c = checkComment(); !c) return c.error();
    auto k = parseInt(words[0]);
    if (!k || *k < 1 || static_cast<long long>(words.size()) < 1 + *k) {
      return Error(
          fmt::format("line {}: face {} is incomplete (a count, then that many vertex indices)",
                      lines.number(), i));
    }
    if (!colours && static_cast<long long>(words.size()) > 1 + *k) {
      return Error(fmt::format(
          "line {}: face {} has more values than its {} indices (face colours need a COFF header)",
          lines.number(), i, *k));
    }
    for (long long j = 1; j <= *k; ++j) {
      auto v = parseInt(words[static_cast<size_t>(j)]);
      if (!v || *v < 0 || *v >= *nv) {
        return Error(fmt::format("line {}: face {} refers to vertex '{}' of {}", lines.number(), i,
                                 words[static_cast<size_t>(j)], *nv));
      }
    }
    if (*k >= 3) e.triangles += static_cast<uint64_t>(*k - 2);
  }
  return e;
}

// ---- PLY --------------------------------------------------------------------------------------

struct PlyProperty {
  std::string name;
  int size = 0;        // bytes of a scalar, or of a list's items
  int count_size = 0;  // bytes of a list's count; 0 for scalars
  bool count_signed = false;
};

struct PlyElement {
  std::string name;
  uint64_t count = 0;
  std::vector<PlyProperty> props;
};

int plyTypeSize(std::string_view t, bool* is_signed = nullptr) {
  struct T {
    const char* name;
    int size;
    bool sign;
  };
  static constexpr T kTypes[] = {
      {"char", 1, true},  {"int8", 1, true},    {"uchar", 1, false},  {"uint8", 1, false},
      {"short", 2, true}, {"int16", 2, true},   {"ushort", 2, false}, {"uint16", 2, false},
      {"int", 4, true},   {"int32", 4, true},   {"uint", 4, false},   {"uint32", 4, false},
      {"float", 4, true}, {"float32", 4, true}, {"double", 8, true},  {"float64", 8, true}};
  for (const T& type : kTypes) {
    if (t == type.name) {
      if (is_signed) *is_signed = type.sign;
      return type.size;
    }
  }
  return 0;
}

Result<Expected> checkPly(std::string_view text) {
  Lines lines(text);
  std::string_view line;
  if (!lines.next(line) || trim(line) != "ply")
    return Error("not a PLY file (the first line must be 'ply')");
  enum class Format { kNone, kAscii, kLittle, kBig } format = Format::kNone;
  std::vector<PlyElement> elements;
  bool ended = false;
  while (lines.next(line)) {
    const auto words = splitWords(line);
    if (words.empty()) continue;
    const std::string_view kw = words[0];
    if (kw == "end_header") {
      ended = true;
      break;
    }
    if (kw == "comment" || kw == "obj_info") continue;
    if (kw == "format") {
      // OpenMesh's header parser loops forever on some malformed format lines: accept only the
      // canonical one.
      if (words.size() != 3 || words[2] != "1.0") {
        return Error(fmt::format(
            "line {}: expected 'format ascii|binary_little_endian|binary_big_endian 1.0'",
            lines.number()));
      }
      if (words[1] == "ascii") {
        format = Format::kAscii;
      } else if (words[1] == "binary_little_endian") {
        format = Format::kLittle;
      } else if (words[1] == "binary_big_endian") {
        format = Format::kBig;
      } else {
        return Error(fmt::format("line {}: unknown format '{}'", lines.number(), words[1]));
      }
    } else if (kw == "element") {
      auto n = words.size() == 3 ? parseInt(words[2]) : std::nullopt;
      if (!n || *n < 0)
        return Error(fmt::format("line {}: expected 'element NAME COUNT'", lines.number()));
      elements.push_back({std::string(words[1]), static_cast<uint64_t>(*n), {}});
    } else if (kw == "property") {
      if (elements.empty())
        return Error(fmt::format("line {}: property before any element", lines.number()));
      PlyProperty p;
      if (words.size() == 5 && words[1] == "list") {
        p.count_size = plyTypeSize(words[2], &p.count_signed);
        p.size = plyTypeSize(words[3]);
        p.name = std::string(words[4]);
        if (p.count_size == 0 || p.size == 0 || words[2].starts_with("f") || words[2] == "double") {
          return Error(
              fmt::format("line {}: bad list types '{} {}'", lines.number(), words[2], words[3]));
        }
      } else if (words.size() == 3) {
        p.size = plyTypeSize(words[1]);
        p.name = std::string(words[2]);
        if (p.size == 0)
          return Error(fmt::format("line {}: unknown type '{}'", lines.number(), words[1]));
      } else {
        return Error(fmt::format(
            "line {}: expected 'property TYPE NAME' or 'property list T T NAME'", lines.number()));
      }
      elements.back().props.push_back(p);
    } else {
      return Error(
          fmt::format("line {}: unknown header keyword '{}'", lines.number(), kw.substr(0, 40)));
    }
  }
  if (!ended) return Error("truncated: the header has no end_header");
  if (format == Format::kNone) return Error("the header has no format line");
  const size_t data = lines.position();  // just after the end_header line

  const PlyElement* vertex = nullptr;
  const PlyElement* face = nullptr;
  size_t face_list = 0;
  for (const auto& el : elements) {
    if (el.name == "vertex") vertex = &el;
    if (el.name == "face") {
      face = &el;
      for (size_t i = 0; i < el.props.size(); ++i) {
        if (el.props[i].count_size > 0 &&
            (el.props[i].name == "vertex_indices" || el.props[i].name == "vertex_index")) {
          face_list = i + 1;
        }
      }
    }
  }
  if (!vertex) return Error("the header has no vertex element");
  for (const char* axis : {"x", "y", "z"}) {
    if (std::none_of(vertex->props.begin(), vertex->props.end(),
                     [&](const PlyProperty& p) { return p.name == axis && p.count_size == 0; })) {
      return Error(fmt::format("the vertex element has no property {}", axis));
    }
  }
  if (!face || face_list == 0)
    return Error("the header has no face element with a vertex_indices list");

  Expected e;
  e.vertices = vertex->count;
  if (format == Format::kAscii) {
    // Values are whitespace-separated tokens; lines do not matter.
    size_t pos = data;
    auto token = [&](std::string_view& t) {
      const size_t start = std::min(text.find_first_not_of(core::kAsciiSpace, pos), text.size());
      pos = std::min(text.find_first_of(core::kAsciiSpace, start), text.size());
      t = text.substr(start, pos - start);
      return pos > start;
    };
    std::string_view t;
    for (const auto& el : elements) {
      for (uint64_t i = 0; i < el.count; ++i) {
        for (size_t p = 0; p < el.props.size(); ++p) {
          const PlyProperty& prop = el.props[p];
          auto fail = [&] {
            return Error(
                fmt::format("truncated or malformed: {} {} of {} (property {}) is incomplete",
                            el.name, i, el.count, prop.name));
          };
          if (prop.count_size == 0) {
            if (!token(t)) return fail();
            auto x = parseNumber(t);
            if (!x) return fail();
            if (&el == vertex && !std::isfinite(*x)) {
              return Error(fmt::format("vertex {} has a non-finite {}", i,
                                       prop.name == "x" || prop.name == "y" || prop.name == "z"
                                           ? "coordinate"
                                           : prop.name));
            }
            continue;
          }
          if (!token(t)) return fail();
          auto k = parseInt(t);
          if (!k || *k < 0) return fail();
          for (long long j = 0; j < *k; ++j) {
            if (!token(t) || !isNumber(t)) return fail();
          }
          if (&el == face && p + 1 == face_list && *k >= 3)
            e.triangles += static_cast<uint64_t>(*k - 2);
        }
      }
    }
    return e;
  }

  // Binary: walk the elements byte by byte; the file must hold all of them.
  const bool big = format == Format::kBig;
  auto readCount = [&](size_t at, const PlyProperty& p) -> long long {
    uint8_t b[4] = {0, 0, 0, 0};
    std::memcpy(b, text.data() + at, static_cast<size_t>(p.count_size));
    uint32_t v = 0;
    for (int i = 0; i < p.count_size; ++i) {
      const int byte = big ? i : p.count_size - 1 - i;
      v = (v << 8) | b[byte];
    }
    if (p.count_signed) {
      if (p.count_size == 1) return static_cast<int8_t>(v);
      if (p.count_size == 2) return static_cast<int16_t>(v);
      return static_cast<int32_t>(v);
    }
    return static_cast<long long>(v);
  };
  uint64_t pos = data;
  const uint64_t size = text.size();
  for (const auto& el : elements) {
    const bool fixed = std::all_of(el.props.begin(), el.props.end(),
                                   [](const PlyProperty& p) { return p.count_size == 0; });
    if (fixed) {
      uint64_t stride = 0;
      for (const auto& p : el.props) stride += static_cast<uint64_t>(p.size);
      if (stride != 0 && (size - pos) / stride < el.count) {
        return Error(
            fmt::format("truncated: the header declares {} {}s ({} bytes) but only {} bytes follow",
                        el.count, el.name, el.count * stride, size - pos));
      }
      pos += stride * el.count;
      continue;
    }
    for (uint64_t i = 0; i < el.count; ++i) {
      for (size_t p = 0; p < el.props.size(); ++p) {
        const PlyProperty& prop = el.props[p];
        if (prop.count_size == 0) {
          pos += static_cast<uint64_t>(prop.size);
          continue;
        }
        if (pos + static_cast<uint64_t>(prop.count_size) > size) {
          return Error(
              fmt::format("truncated: the file ends in {} {} of {}", el.name, i, el.count));
        }
        const long long k = readCount(static_cast<size_t>(pos), prop);
        if (k < 0) return Error(fmt::format("{} {} has a negative list length", el.name, i));
        pos += static_cast<uint64_t>(prop.count_size) +
               static_cast<uint64_t>(k) * static_cast<uint64_t>(prop.size);
        if (&el == face && p + 1 == face_list && k >= 3)
          e.triangles += static_cast<uint64_t>(k - 2);
      }
      if (pos > size)
        return Error(fmt::format("truncated: the file ends in {} {} of {}", el.name, i, el.count));
    }
  }
  if (pos > size) return Error("truncated: the file ends before the last element");
  return e;
}

// ---- STL --------------------------------------------------------------------------------------

Result<Expected> checkStl(std::string_view text) {
  Expected e;
  e.exact = false;  // OpenMesh drops facets whose corners coincide
  if (text.size() >= 84) {
    uint32_t n;
    std::memcpy(&n, text.data() + 80, 4);
    if constexpr (std::endian::native == std::endian::big) n = __builtin_bswap32(n);
    if (84 + 50 * static_cast<uint64_t>(n) == text.size()) {
      e.triangles = n;
      return e;
    }
  }
  const std::string_view head = trim(text.substr(0, std::min<size_t>(text.size(), 256)));
  if (!(head.size() >= 5 && core::lowerAscii(head.substr(0, 5)) == "solid")) {
    uint32_t n = 0;
    if (text.size() >= 84) std::memcpy(&n, text.data() + 80, 4);
    return Error(
        fmt::format("neither binary STL ({} bytes, but 84 + 50 × {} triangles = {} expected) nor "
                    "ascii STL (no 'solid' at "
                    "the start)",
                    text.size(), n, 84 + 50 * static_cast<uint64_t>(n)));
  }
  // ASCII, line by line as OpenMesh reads it: "solid NAME", then per facet the lines
  // "facet normal x y z", "outer loop", three "vertex x y z", "endloop", "endfacet"; "endsolid".
  Lines lines(text);
  std::string_view line;
  lines.next(line);  // solid NAME
  auto next = [&](std::vector<std::string_view>& words) {
    while (lines.next(line)) {
      words = splitWords(line);
      if (!words.empty()) return true;
    }
    return false;
  };
  std::vector<std::string_view> w;
  uint64_t facets = 0;
  while (true) {
    if (!next(w))
      return Error(
          fmt::format("truncated: the file ends after {} facets without endsolid", facets));
    if (core::lowerAscii(w[0]) == "endsolid") break;
    auto bad = [&](const char* what) {
      return Error(fmt::format("line {}: facet {}: expected {} (truncated or malformed)",
                               lines.number(), facets, what));
    };
    if (w.size() != 5 || core::lowerAscii(w[0]) != "facet" || core::lowerAscii(w[1]) != "normal" ||
        !parseNumber(w[2]) || !parseNumber(w[3]) || !parseNumber(w[4])) {
      return bad("'facet normal x y z' or 'endsolid'");
    }
    if (!next(w) || w.size() != 2 || core::lowerAscii(w[0]) != "outer" ||
        core::lowerAscii(w[1]) != "loop")
      return bad("'outer loop'");
    for (int v = 0; v < 3; ++v) {
      if (!next(w) || w.size() != 4 || core::lowerAscii(w[0]) != "vertex")
        return bad("'vertex x y z'");
      for (int i = 1; i <= 3; ++i) {
        auto x = parseNumber(w[static_cast<size_t>(i)]);
        if (!x) return bad("'vertex x y z'");
        if (!std::isfinite(*x)) {
          return Error(
              fmt::format("line {}: facet {} has a non-finite coordinate", lines.number(), facets));
        }
      }
    }
    if (!next(w) || w.size() != 1 || core::lowerAscii(w[0]) != "endloop") return bad("'endloop'");
    if (!next(w) || w.size() != 1 || core::lowerAscii(w[0]) != "endfacet") return bad("'endfacet'");
    ++facets;
  }
  e.triangles = facets;
  return e;
}

// ---- OBJ --------------------------------------------------------------------------------------

// v, v/vt, v//vn or v/vt/vn, each part an integer.
bool isObjRef(std::string_view ref) {
  std::string_view parts[3];
  int n = 0;
  while (n < 3) {
    const size_t slash = ref.find('/');
    parts[n++] = ref.substr(0, slash);
    if (slash == std::string_view::npos) break;
    ref.remove_prefix(slash + 1);
    if (n == 3) return false;  // a fourth part
  }
  if (!parseInt(parts[0])) return false;
  if (n == 2) return parseInt(parts[1]).has_value();
  if (n == 3) return (parts[1].empty() || parseInt(parts[1])) && parseInt(parts[2]);
  return true;
}

Result<Expected> checkObj(std::string_view text) {
  Expected e;
  Lines lines(text);
  std::string_view line;
  uint64_t faces = 0;
  struct Ref {
    long long index;
    int line;
  };
  std::vector<Ref> positive;  // checked against the final vertex count
  while (lines.next(line)) {
    const auto words = splitWords(line);
    if (words.empty()) continue;
    if (words[0] == "v") {
      if (words.size() < 4 || !isNumber(words[1]) || !isNumber(words[2]) || !isNumber(words[3])) {
        return Error(fmt::format("line {}: vertex {} needs 3 numbers (truncated or malformed)",
                                 lines.number(), e.vertices));
      }
      for (int k = 1; k <= 3; ++k) {
        if (!std::isfinite(*parseNumber(words[static_cast<size_t>(k)]))) {
          return Error(fmt::format("line {}: vertex {} has a non-finite coordinate", lines.number(),
                                   e.vertices));
        }
      }
      ++e.vertices;
    } else if (words[0] == "f") {
      if (words.size() < 4) {
        return Error(
            fmt::format("line {}: face {} needs at least 3 vertices (truncated or malformed)",
                        lines.number(), faces + 1));
      }
      for (size_t i = 1; i < words.size(); ++i) {
        const std::string_view ref = words[i];
        auto v = parseInt(ref.substr(0, ref.find('/')));
        if (!v || *v == 0 || (*v < 0 && static_cast<uint64_t>(-*v) > e.vertices) ||
            !isObjRef(ref)) {
          return Error(fmt::format("line {}: face {} has a bad vertex reference '{}'",
                                   lines.number(), faces + 1, ref));
        }
        if (*v > 0) positive.push_back({*v, lines.number()});
      }
      e.triangles += words.size() - 3;
      ++faces;
    }
  }
  for (const Ref& r : positive) {
    if (static_cast<uint64_t>(r.index) > e.vertices) {
      return Error(fmt::format("line {}: a face refers to vertex {} but the file has {}", r.line,
                               r.index, e.vertices));
    }
  }
  return e;
}

// ---- OpenMesh adapter ------------------------------------------------------------------------

// Receives what an OpenMesh reader reads and keeps a triangle soup: no topology, so that
// non-manifold input (common in scans and STL) loses nothing.
class SoupImporter final : public OpenMesh::IO::BaseImporter {
 public:
  using VH = OpenMesh::VertexHandle;
  using FH = OpenMesh::FaceHandle;
  using HH = OpenMesh::HalfedgeHandle;
  using EH = OpenMesh::EdgeHandle;

  std::vector<glm::vec3> positions;
  std::vector<uint32_t> indices;
  std::vector<uint32_t> colors;  // RGBA8 (0xAABBGGRR) per vertex once any vertex has one
  uint64_t faces = 0;
  uint64_t dropped = 0;  // triangles that repeat a vertex
  std::string bad;       // first bad face, if any

  VH add_vertex(const OpenMesh::Vec3f& p) override {
    positions.emplace_back(p[0], p[1], p[2]);
    return VH(static_cast<int>(positions.size() - 1));
  }
  VH add_vertex(const OpenMesh::Vec3d& p) override {
    positions.emplace_back(static_cast<float>(p[0]), static_cast<float>(p[1]),
                           static_cast<float>(p[2]));
    return VH(static_cast<int>(positions.size() - 1));
  }
  VH add_vertex() override { return add_vertex(OpenMesh::Vec3f(0.0f, 0.0f, 0.0f)); }
  void set_point(VH vh, const OpenMesh::Vec3f& p) override {
    if (vh.idx() >= 0 && static_cast<size_t>(vh.idx()) < positions.size()) {
      positions[static_cast<size_t>(vh.idx())] = glm::vec3(p[0], p[1], p[2]);
    }
  }
  FH add_face(const VHandles& v) override {
    const uint64_t face = faces++;
    for (const VH& h : v) {
      if (h.idx() < 0 || static_cast<size_t>(h.idx()) >= positions.size()) {
        if (bad.empty()) {
          bad = fmt::format("face {} refers to vertex {} of {}", face, h.idx(), positions.size());
        }
        return FH(static_cast<int>(face));
      }
    }
    for (size_t i = 1; i + 1 < v.size(); ++i) {
      const uint32_t a = static_cast<uint32_t>(v[0].idx()), b = static_cast<uint32_t>(v[i].idx()),
                     c = static_cast<uint32_t>(v[i + 1].idx());
      if (a == b || b == c || a == c) {
        ++dropped;
        continue;
      }
      indices.insert(indices.end(), {a, b, c});
    }
    return FH(static_cast<int>(face));
  }
  void reserve(unsigned int nv, unsigned int, unsigned int nf) override {
    positions.reserve(nv);
    indices.reserve(3 * static_cast<size_t>(nf));
  }
  size_t n_vertices() const override { return positions.size(); }
  size_t n_faces() const override { return faces; }
  size_t n_edges() const override { return 0; }

  // Everything else a reader may hand over (colours, normals, texture coordinates, topology) is
  // not part of a TriangleMesh.
  HH add_edge(VH, VH) override { return HH(); }
  FH add_face(HH) override { return FH(); }
  void add_face_texcoords(FH, VH, const std::vector<OpenMesh::Vec2f>&) override {}
  void add_face_texcoords(FH, VH, const std::vector<OpenMesh::Vec3f>&) override {}
  void set_face_texindex(FH, int) override {}
  void set_halfedge(VH, HH) override {}
  void set_normal(VH, const OpenMesh::Vec3f&) override {}
  void set_normal(VH, const OpenMesh::Vec3d&) override {}
  // Vertex colours (PLY red/green/blue[/alpha], bytes or floats in [0, 1]).
  void set_color(VH vh, const OpenMesh::Vec3uc& c) override { setColor(vh, c[0], c[1], c[2], 255); }
  void set_color(VH vh, const OpenMesh::Vec4uc& c) override {
    setColor(vh, c[0], c[1], c[2], c[3]);
  }
  void set_color(VH vh, const OpenMesh::Vec3f& c) override {
    setColor(vh, unitToByte(c[0]), unitToByte(c[1]), unitToByte(c[2]), 255);
  }
  void set_color(VH vh, const OpenMesh::Vec4f& c) override {
    setColor(vh, unitToByte(c[0]), unitToByte(c[1]), unitToByte(c[2]), unitToByte(c[3]));
  }
  static uint8_t unitToByte(float v) {
    if (!(v > 0.0f)) return 0;  // NaN too
    if (v >= 1.0f) return 255;
    return static_cast<uint8_t>(std::lround(v * 255.0f));
  }
  void setColor(VH vh, uint8_t r, uint8_t g, uint8_t b, uint8_t a) {
    if (vh.idx() < 0 || static_cast<size_t>(vh.idx()) >= positions.size()) return;
    // Vertices without a colour of their own (none in a well-formed PLY) stay opaque white.
    if (colors.size() < positions.size()) colors.resize(positions.size(), 0xffffffffu);
    colors[static_cast<size_t>(vh.idx())] =
        uint32_t{r} | uint32_t{g} << 8 | uint32_t{b} << 16 | uint32_t{a} << 24;
  }
  void set_texcoord(VH, const OpenMesh::Vec2f&) override {}
  void set_status(VH, const OpenMesh::Attributes::StatusInfo&) override {}
  void set_next(HH, HH) override {}
  void set_face(HH, FH) override {}
  void request_face_texcoords2D() override {}
  void set_texcoord(HH, const OpenMesh::Vec2f&) override {}
  void set_texcoord(VH, const OpenMesh::Vec3f&) override {}
  void set_texcoord(HH, const OpenMesh::Vec3f&) override {}
  void set_status(HH, const OpenMesh::Attributes::StatusInfo&) override {}
  void set_color(EH, const OpenMesh::Vec3uc&) override {}
  void set_color(EH, const OpenMesh::Vec4uc&) override {}
  void set_color(EH, const OpenMesh::Vec3f&) override {}
  void set_color(EH, const OpenMesh::Vec4f&) override {}
  void set_status(EH, const OpenMesh::Attributes::StatusInfo&) override {}
  void set_normal(FH, const OpenMesh::Vec3f&) override {}
  void set_normal(FH, const OpenMesh::Vec3d&) override {}
  void set_color(FH, const OpenMesh::Vec3uc&) override {}
  void set_color(FH, const OpenMesh::Vec4uc&) override {}
  void set_color(FH, const OpenMesh::Vec3f&) override {}
  void set_color(FH, const OpenMesh::Vec4f&) override {}
  void set_status(FH, const OpenMesh::Attributes::StatusInfo&) override {}
  void add_texture_information(int, std::string) override {}
};

// OpenMesh's readers write to std::cerr / std::clog (omerr, omlog). While one runs, both are
// redirected into a buffer so that the messages become part of our error instead of noise on
// the terminal; the mutex keeps concurrent reads from swapping the buffers under each other.
std::mutex g_read_mutex;

class CaptureStreams {
 public:
  CaptureStreams() : err_(std::cerr.rdbuf(buf_.rdbuf())), log_(std::clog.rdbuf(buf_.rdbuf())) {}
  ~CaptureStreams() {
    std::cerr.rdbuf(err_);
    std::clog.rdbuf(log_);
  }
  CaptureStreams(const CaptureStreams&) = delete;
  CaptureStreams& operator=(const CaptureStreams&) = delete;
  std::string text() const {
    std::string s = buf_.str();
    std::replace(s.begin(), s.end(), '\n', ' ');
    return std::string(trim(s));
  }

 private:
  std::ostringstream buf_;
  std::streambuf* err_;
  std::streambuf* log_;
};

Result<std::string> readWholeFile(const std::string& path) {
  std::error_code ec;
  if (!std::filesystem::exists(path, ec)) return Error(path + ": no such file");
  if (std::filesystem::is_directory(path, ec)) return Error(path + ": is a directory");
  std::unique_ptr<std::FILE, int (*)(std::FILE*)> f(std::fopen(path.c_str(), "rb"), &std::fclose);
  if (!f) return Error(fmt::format("{}: cannot open: {}", path, std::strerror(errno)));
  std::string data;
  char buf[1 << 16];
  size_t n;
  while ((n = std::fread(buf, 1, sizeof(buf), f.get())) > 0) data.append(buf, n);
  if (std::ferror(f.get()))
    return Error(fmt::format("{}: read error: {}", path, std::strerror(errno)));
  return data;
}

Status writeAll(std::FILE* f, const void* data, size_t n) {
  if (n > 0 && std::fwrite(data, 1, n, f) != n) return Error(std::strerror(errno));
  return {};
}

}  // namespace

Result<TriangleMesh> readMeshFile(const std::string& path) {
  const std::string ext = core::lowerAscii(std::filesystem::path(path).extension().string());
  if (ext == ".gltf" || ext == ".glb") return readGltfFile(path);
  Result<Expected> (*check)(std::string_view) = nullptr;
  if (ext == ".off") check = checkOff;
  if (ext == ".ply") check = checkPly;
  if (ext == ".obj") check = checkObj;
  if (ext == ".stl") check = checkStl;
  if (!check) {
    return Error(fmt::format(
        "{}: unknown mesh file extension '{}' (.off, .ply, .obj, .stl, .gltf, .glb)", path, ext));
  }
  Expected expected;
  {
    auto text = readWholeFile(path);
    if (!text) return text.error();
    if (text->empty()) return Error(path + ": empty file");
    auto e = check(*text);
    if (!e) return e.error().context(path);
    expected = *e;
  }
  if (expected.triangles == 0) return Error(path + ": the file has no triangles");

  SoupImporter importer;
  bool ok = false;
  std::string messages;
  {
    std::lock_guard lock(g_read_mutex);
    CaptureStreams capture;
    try {
      OpenMesh::IO::Options opt;
      if (ext == ".ply") opt += OpenMesh::IO::Options::VertexColor;
      ok = OpenMesh::IO::IOManager().read(path, importer, opt);
    } catch (const std::exception& ex) {
      ok = false;
      messages = ex.what();
    }
    if (messages.empty()) messages = capture.text();
  }
  const std::string said = messages.empty() ? "" : fmt::format(" (OpenMesh: {})", messages);
  if (!ok) return Error(fmt::format("{}: OpenMesh cannot read the file{}", path, said));
  if (!importer.bad.empty()) return Error(fmt::format("{}: {}", path, importer.bad));
  const uint64_t got = importer.indices.size() / 3;
  if (expected.exact ? got + importer.dropped != expected.triangles : got > expected.triangles) {
    return Error(
        fmt::format("{}: read {} of the {} triangles the file declares (truncated or malformed?){}",
                    path, got + importer.dropped, expected.triangles, said));
  }
  if (expected.exact && importer.positions.size() != expected.vertices) {
    return Error(fmt::format("{}: read {} of the {} vertices the file declares{}", path,
                             importer.positions.size(), expected.vertices, said));
  }
  if (got == 0) return Error(path + ": the file has no triangles (only degenerate faces)");
  for (size_t i = 0; i < importer.positions.size(); ++i) {
    const glm::vec3& p = importer.positions[i];
    if (!std::isfinite(p.x) || !std::isfinite(p.y) || !std::isfinite(p.z)) {
      return Error(fmt::format("{}: vertex {} has a non-finite coordinate", path, i));
    }
  }
  if (importer.positions.size() >= UINT32_MAX) {
    return Error(fmt::format("{}: {} vertices are more than 32-bit indices hold", path,
                             importer.positions.size()));
  }
  TriangleMesh mesh;
  mesh.positions = std::move(importer.positions);
  mesh.indices = std::move(importer.indices);
  if (!importer.colors.empty()) {
    importer.colors.resize(mesh.positions.size(), 0xffffffffu);
    mesh.colors = std::move(importer.colors);
  }
  return mesh;
}

Status writeMeshFile(const std::string& path, const TriangleMesh& mesh) {
  const std::string ext = core::lowerAscii(std::filesystem::path(path).extension().string());
  if (ext != ".ply" && ext != ".off") {
    return Error(fmt::format("{}: cannot write extension '{}' (.ply, .off)", path, ext));
  }
  std::unique_ptr<std::FILE, int (*)(std::FILE*)> f(std::fopen(path.c_str(), "wb"), &std::fclose);
  if (!f) return Error(fmt::format("{}: cannot create: {}", path, std::strerror(errno)));
  auto fail = [&](const Error& e) { return e.context(path + ": write failed"); };
  const size_t nv = mesh.positions.size(), nt = mesh.triangleCount();
  std::string out;
  auto flush = [&]() -> Status {
    auto s = writeAll(f.get(), out.data(), out.size());
    out.clear();
    return s;
  };
  if (ext == ".off") {
    out = fmt::format("OFF\n{} {} 0\n", nv, nt);
    for (const glm::vec3& p : mesh.positions) {
      fmt::format_to(std::back_inserter(out), "{} {} {}\n", p.x, p.y, p.z);
      if (out.size() > (1 << 20)) {
        if (auto s = flush(); !s) return fail(s.error());
      }
    }
    for (size_t t = 0; t < nt; ++t) {
      fmt::format_to(std::back_inserter(out), "3 {} {} {}\n", mesh.indices[3 * t],
                     mesh.indices[3 * t + 1], mesh.indices[3 * t + 2]);
      if (out.size() > (1 << 20)) {
        if (auto s = flush(); !s) return fail(s.error());
      }
    }
  } else {
    static_assert(std::endian::native == std::endian::little,
                  "PLY writer assumes a little-endian host");
    const bool normals = mesh.normals.size() == nv && nv > 0;
    out = fmt::format(
        "ply\nformat binary_little_endian 1.0\ncomment metawall\nelement vertex {}\n"
        "property float x\nproperty float y\nproperty float z\n{}element face {}\n"
        "property list uchar int vertex_indices\nend_header\n",
        nv, normals ? "property float nx\nproperty float ny\nproperty float nz\n" : "", nt);
    for (size_t i = 0; i < nv; ++i) {
      out.append(reinterpret_cast<const char*>(&mesh.positions[i]), sizeof(glm::vec3));
      if (normals) out.append(reinterpret_cast<const char*>(&mesh.normals[i]), sizeof(glm::vec3));
      if (out.size() > (1 << 20)) {
        if (auto s = flush(); !s) return fail(s.error());
      }
    }
    for (size_t t = 0; t < nt; ++t) {
      out.push_back(3);
      out.append(reinterpret_cast<const char*>(&mesh.indices[3 * t]), 3 * sizeof(uint32_t));
      if (out.size() > (1 << 20)) {
        if (auto s = flush(); !s) return fail(s.error());
      }
    }
  }
  if (auto s = flush(); !s) return fail(s.error());
  if (std::fflush(f.get()) != 0) return fail(Error(std::strerror(errno)));
  return {};
}

}  // namespace metawall::mesh

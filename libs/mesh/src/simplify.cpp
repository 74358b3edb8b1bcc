// GCC (with the sanitizers) warns that OpenMesh's PropertyT<Vec3f>::push_back copies an
// uninitialized vector — a false positive inside libstdc++'s construct_at, where a pragma around
// the OpenMesh includes does not reach; hence for the whole file.
#pragma GCC diagnostic ignored "-Wmaybe-uninitialized"

#include "metawall/mesh/simplify.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <new>
#include <vector>

#include <fmt/format.h>
#include <meshoptimizer.h>

#include "metawall/core/log.h"

#pragma GCC diagnostic push
#pragma GCC diagnostic ignored "-Wshadow"
#pragma GCC diagnostic ignored "-Wpedantic"
#pragma GCC diagnostic ignored "-Wunused-parameter"
#pragma GCC diagnostic ignored "-Wdeprecated-copy"
#pragma GCC diagnostic ignored "-Wnon-virtual-dtor"
#pragma GCC diagnostic ignored "-Wsign-compare"
#include <OpenMesh/Core/IO/MeshIO.hh>
#include <OpenMesh/Core/Mesh/TriMesh_ArrayKernelT.hh>
#include <OpenMesh/Tools/Decimater/DecimaterT.hh>
#include <OpenMesh/Tools/Decimater/ModQuadricT.hh>
#pragma GCC diagnostic pop

namespace metawall::mesh {
namespace {

using core::Error;
using core::Result;

struct Window {
  uint64_t lo, hi;
  bool contains(uint64_t n) const { return n >= lo && n <= hi; }
};

Window windowOf(uint64_t target) {
  // 1% rounded down, but at least one triangle (a collapse removes two).
  const uint64_t slack = std::max<uint64_t>(1, target / 100);
  return {target - slack, target + slack};
}

// Keeps only referenced vertices (first-use order), then computes normals. `colors` (one per
// position, or empty) follow their vertices.
TriangleMesh finish(const std::vector<glm::vec3>& positions, const std::vector<uint32_t>& colors,
                    std::vector<uint32_t> indices) {
  TriangleMesh out;
  std::vector<uint32_t> remap(positions.size());
  const size_t used = meshopt_optimizeVertexFetchRemap(remap.data(), indices.data(), indices.size(),
                                                       positions.size());
  out.positions.resize(used);
  meshopt_remapVertexBuffer(out.positions.data(), positions.data(), positions.size(),
                            sizeof(glm::vec3), remap.data());
  if (colors.size() == positions.size()) {
    out.colors.resize(used);
    meshopt_remapVertexBuffer(out.colors.data(), colors.data(), colors.size(), sizeof(uint32_t),
                              remap.data());
  }
  meshopt_remapIndexBuffer(indices.data(), indices.data(), indices.size(), remap.data());
  out.indices = std::move(indices);
  computeVertexNormals(out);
  return out;
}

// meshoptimizer on `indices` over `positions`; the result's indices still refer to `positions`.
Result<std::vector<uint32_t>> meshoptIndices(const std::vector<glm::vec3>& positions,
                                             const std::vector<uint32_t>& indices,
                                             uint64_t target) {
  const Window win = windowOf(target);
  const float* pos = &positions[0].x;
  const size_t nv = positions.size();
  const float no_limit = std::numeric_limits<float>::max();
  std::vector<uint32_t> dst(indices.size());
  size_t n =
      meshopt_simplify(dst.data(), indices.data(), indices.size(), pos, nv, sizeof(glm::vec3),
                       static_cast<size_t>(target) * 3, no_limit, 0, nullptr);
  // Edge collapses remove two triangles at a time and stop at or just below the target; a small
  // undershoot out of the window is retried with the target raised by the overshoot.
  for (int retry = 0; retry < 3 && n / 3 < win.lo; ++retry) {
    const uint64_t raised = target + (target - n / 3);
    n = meshopt_simplify(dst.data(), indices.data(), indices.size(), pos, nv, sizeof(glm::vec3),
                         static_cast<size_t>(raised) * 3, no_limit, 0, nullptr);
  }
  dst.resize(n);
  if (win.contains(n / 3)) return dst;
  if (n / 3 > win.hi) {
    // Topology stopped the collapses: finish with the sloppy (vertex clustering) simplifier,
    // searching the target it is given, because it lands at or below that target by a margin
    // that depends on its grid.
    MW_DEBUG(
        "meshopt_simplify stopped at {} triangles (target {}); finishing with "
        "meshopt_simplifySloppy",
        n / 3, target);
    std::vector<uint32_t> sloppy(dst.size());
    uint64_t ask_lo = win.lo, ask_hi = n / 3;
    uint64_t ask = win.hi;
    std::vector<uint32_t> best;
    uint64_t best_miss = std::numeric_limits<uint64_t>::max();
    for (int it = 0; it < 24; ++it) {
      const size_t m =
          meshopt_simplifySloppy(sloppy.data(), dst.data(), dst.size(), pos, nv, sizeof(glm::vec3),
                                 static_cast<size_t>(ask) * 3, no_limit, nullptr);
      const uint64_t got = m / 3;
      const uint64_t miss = got < target ? target - got : got - target;
      if (miss < best_miss) {
        best_miss = miss;
        best.assign(sloppy.begin(), sloppy.begin() + static_cast<std::ptrdiff_t>(m));
      }
      if (win.contains(got)) break;
      if (got < win.lo) {
        ask_lo = ask + 1;
      } else {
        ask_hi = ask - 1;
      }
      if (ask_lo > ask_hi) break;
      ask = ask_lo + (ask_hi - ask_lo) / 2;
    }
    if (win.contains(best.size() / 3)) return best;
    // Sloppy's grid is too coarse a control here; collapse the rest of the way from just above.
    if (best.size() / 3 > win.hi) {
      std::vector<uint32_t> again(best.size());
      const size_t m =
          meshopt_simplify(again.data(), best.data(), best.size(), pos, nv, sizeof(glm::vec3),
                           static_cast<size_t>(target) * 3, no_limit, 0, nullptr);
      again.resize(m);
      if (win.contains(m / 3)) return again;
    }
    return Error(fmt::format("meshoptimizer could not bring {} triangles to {} ± 1% (closest {})",
                             indices.size() / 3, target, best.size() / 3));
  }
  return Error(
      fmt::format("meshoptimizer undershot: {} triangles for a target of {}", n / 3, target));
}

using OmMesh = OpenMesh::TriMesh_ArrayKernelT<>;

Result<TriangleMesh> simplifyOpenMesh(const TriangleMesh& mesh, uint64_t target) {
  OmMesh om;
  om.reserve(mesh.positions.size(), mesh.indices.size() / 2 + 16, mesh.triangleCount());
  // The colours ride along as a vertex property: garbage_collection keeps properties with their
  // vertices. A collapse keeps one of the edge's two vertices, never blends them.
  const bool colored = mesh.colors.size() == mesh.positions.size();
  OpenMesh::VPropHandleT<uint32_t> color_prop;
  if (colored) om.add_property(color_prop);
  std::vector<OmMesh::VertexHandle> vh;
  vh.reserve(mesh.positions.size());
  for (const glm::vec3& p : mesh.positions)
    vh.push_back(om.add_vertex(OmMesh::Point(p.x, p.y, p.z)));
  if (colored) {
    for (size_t v = 0; v < vh.size(); ++v) om.property(color_prop, vh[v]) = mesh.colors[v];
  }
  uint64_t skipped = 0;
  {
    // add_face reports every non-manifold face on omerr; they are counted instead.
    omerr().disable();
    for (size_t t = 0; t < mesh.indices.size(); t += 3) {
      const auto f =
          om.add_face(vh[mesh.indices[t]], vh[mesh.indices[t + 1]], vh[mesh.indices[t + 2]]);
      if (!f.is_valid()) ++skipped;
    }
    omerr().enable();
  }
  if (skipped > 0) {
    MW_WARN("openmesh: {} of {} triangles are non-manifold and were left out of the decimation",
            skipped, mesh.triangleCount());
  }
  {
    OpenMesh::Decimater::DecimaterT<OmMesh> decimater(om);
    OpenMesh::Decimater::ModQuadricT<OmMesh>::Handle quadric;
    decimater.add(quadric);
    decimater.module(quadric).unset_max_err();
    if (!decimater.initialize()) return Error("openmesh: the decimater did not initialize");
    decimater.decimate_to_faces(0, static_cast<size_t>(target));
    // While the decimater lives: it owns the status flags that mark what was collapsed, and
    // releases them when it goes.
    om.garbage_collection();
  }
  std::vector<glm::vec3> positions;
  std::vector<uint32_t> colors;
  positions.reserve(om.n_vertices());
  for (const auto v : om.vertices()) {
    const auto& p = om.point(v);
    positions.emplace_back(p[0], p[1], p[2]);
    if (colored) colors.push_back(om.property(color_prop, v));
  }
  std::vector<uint32_t> indices;
  indices.reserve(3 * om.n_faces());
  for (const auto f : om.faces()) {
    for (const auto v : om.fv_range(f)) indices.push_back(static_cast<uint32_t>(v.idx()));
  }
  const Window win = windowOf(target);
  if (!win.contains(indices.size() / 3)) {
    MW_WARN("openmesh: the decimater stopped at {} triangles (target {}); meshoptimizer finishes",
            indices.size() / 3, target);
    auto rest = meshoptIndices(positions, indices, target);
    if (!rest) return rest.error().context("openmesh");
    indices = std::move(*rest);
  }
  return finish(positions, colors, std::move(indices));
}

}  // namespace

Result<Simplifier> parseSimplifier(std::string_view text) {
  if (text == "meshoptimizer") return Simplifier::kMeshoptimizer;
  if (text == "openmesh") return Simplifier::kOpenMesh;
  return Error(fmt::format("unknown simplifier '{}' (meshoptimizer, openmesh)", text));
}

std::string_view simplifierName(Simplifier simplifier) {
  return simplifier == Simplifier::kOpenMesh ? "openmesh" : "meshoptimizer";
}

Result<TriangleMesh> simplifyTo(const TriangleMesh& mesh, uint64_t target_triangles,
                                Simplifier simplifier) {
  if (target_triangles == 0) return Error("simplify: the target must be at least 1 triangle");
  if (mesh.indices.empty() || mesh.indices.size() % 3 != 0) {
    return Error("simplify: the mesh has no triangles");
  }
  const size_t nv = mesh.positions.size();
  if (mesh.hasColors() && mesh.colors.size() != nv) {
    return Error(fmt::format("simplify: {} colours for {} vertices", mesh.colors.size(), nv));
  }
  for (uint32_t v : mesh.indices) {
    if (v >= nv)
      return Error(fmt::format("simplify: index {} is out of range ({} vertices)", v, nv));
  }
  if (target_triangles >= mesh.triangleCount()) {
    TriangleMesh copy = mesh;
    if (copy.normals.size() != copy.positions.size()) computeVertexNormals(copy);
    return copy;
  }
  try {
    if (simplifier == Simplifier::kOpenMesh) return simplifyOpenMesh(mesh, target_triangles);
    auto indices = meshoptIndices(mesh.positions, mesh.indices, target_triangles);
    if (!indices) return indices.error().context("simplify");
    return finish(mesh.positions, mesh.colors, std::move(*indices));
  } catch (const std::bad_alloc&) {
    return Error(fmt::format("simplify: out of memory for {} triangles", mesh.triangleCount()));
  }
}

}  // namespace metawall::mesh

#include "pipeline.h"

#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <future>
#include <new>
#include <optional>
#include <set>

#include <fmt/format.h>
#include <fmt/ranges.h>
#include <google/protobuf/text_format.h>

#include "interrupt.h"
#include "metawall/core/parallel_for.h"
#include "metawall/dataset/dataset.h"
#include "metawall/mesh/cluster_lod.h"
#include "metawall/mesh/dicom_series.h"
#include "metawall/mesh/image_stack.h"
#include "metawall/mesh/marching_cubes.h"
#include "metawall/mesh/memory_estimate.h"
#include "metawall/mesh/mesh_io.h"
#include "metawall/mesh/partition_file.h"
#include "metawall/mesh/synthetic.h"
#include "metawall/mesh/volume.h"
#include "metawall/wall/from_wall_file.h"
#include "metawall/wall/planner.h"
#include "metawall/wall/wall_file.h"
#include "plan_table.h"
#include "progress.h"
#include "system_memory.h"

namespace metawall::prep {
namespace {

namespace fs = std::filesystem;
using core::Error;
using core::Result;
using core::Status;

// Removes the staging directory unless it was renamed into place, on an error here and on a
// signal (interrupt.h) alike.
class StagingDir {
 public:
  explicit StagingDir(fs::path path) : on_interrupt_(std::move(path)) {}
  ~StagingDir() {
    if (!committed_) {
      std::error_code ec;
      fs::remove_all(path(), ec);
    }
  }
  StagingDir(const StagingDir&) = delete;
  StagingDir& operator=(const StagingDir&) = delete;
  const fs::path& path() const { return on_interrupt_.path(); }
  void committed() { committed_ = true; }

 private:
  RemoveOnInterrupt on_interrupt_;
  bool committed_ = false;
};

// What kind of file (or folder) --volume names.
enum class VolumeKind { kRaw, kNrrd, kDicom, kImageStack };

VolumeKind volumeKind(const PrepOptions& o) {
  if (o.dicom) return VolumeKind::kDicom;
  std::error_code ec;
  if (fs::is_directory(o.volume_path, ec)) {
    return mesh::isImageStackDir(o.volume_path) ? VolumeKind::kImageStack : VolumeKind::kDicom;
  }
  const std::string ext = fs::path(o.volume_path).extension().string();
  return ext == ".nrrd" || ext == ".nhdr" ? VolumeKind::kNrrd : VolumeKind::kRaw;
}

// The first entry of `dir` that a data set does not have ("notes.txt", "fullres/x.bin"), or
// "no manifest.textproto" when that is missing; nullopt for a data set.
std::optional<std::string> notADataSet(const fs::path& dir) {
  bool manifest = false;
  std::error_code ec;
  for (fs::directory_iterator it(dir, ec), end; !ec && it != end; it.increment(ec)) {
    const std::string name = it->path().filename().string();
    const fs::file_type type = it->symlink_status(ec).type();
    if (name == dataset::kManifestFile && type == fs::file_type::regular) {
      manifest = true;
      continue;
    }
    if (!wall::parseViewMode(name) || type != fs::file_type::directory) {
      return name;
    }
    for (fs::directory_iterator part(it->path(), ec); !ec && part != end; part.increment(ec)) {
      const std::string file = part->path().filename().string();
      const bool renderer = file.starts_with("renderer_") && file.ends_with(".mwpart") &&
                            file.size() > 16 &&
                            file.find_first_not_of("0123456789", 9) == file.size() - 7;
      if (!renderer || part->symlink_status(ec).type() != fs::file_type::regular) {
        return name + "/" + file;
      }
    }
    if (ec) break;
  }
  if (ec) return fmt::format("cannot list it: {}", ec.message());
  if (!manifest) return "no manifest.textproto";
  return std::nullopt;
}

// Checks the job's estimated memory (mesh/memory_estimate.h) before anything is read: a volume's
// from its declared dims (raw: the flags; NRRD: the header, which is all that is read), against
// --max-memory and MemAvailable; a synthetic one's from its triangle count, against MemAvailable.
// A mesh file's size is known only once it is read (checkMeshMemory).
Status checkSourceMemory(const PrepOptions& o, unsigned threads) {
  mesh::MemoryLimits limits;
  limits.available_bytes = memAvailableBytes();
  if (o.source == PrepOptions::Source::kVolume) {
    glm::ivec3 dims = o.dims;
    std::string what;
    const VolumeKind kind = volumeKind(o);
    if (kind == VolumeKind::kDicom) {
      // Every header is read and checked here (sizes, series, missing slices), before the pixel
      // data are allocated and before anything is written.
      auto info = mesh::scanDicomSeries(o.volume_path, o.series_uid);
      if (!info) return info.error();
      dims = info->dims;
      what = fmt::format("{}: DICOM series of {} x {} x {} voxels", o.volume_path, dims.x, dims.y,
                         dims.z);
    } else if (kind == VolumeKind::kImageStack) {
      auto info = mesh::scanImageStack(o.volume_path, o.stack_spacing);
      if (!info) return info.error();
      dims = info->dims;
      what = fmt::format("{}: image stack of {} x {} x {} voxels", o.volume_path, dims.x, dims.y,
                         dims.z);
    } else if (kind == VolumeKind::kNrrd) {
      auto info = mesh::readNrrdInfo(o.volume_path);
      if (!info) return info.error();
      dims = info->dims;
      what = fmt::format("{}: sizes {} {} {} ({} voxels of {}, {})", o.volume_path, dims.x, dims.y,
                         dims.z,
                         withCommas(static_cast<uint64_t>(dims.x) * static_cast<uint64_t>(dims.y) *
                                    static_cast<uint64_t>(dims.z)),
                         info->type, info->encoding);
    } else {
      what = fmt::format("{}: --dims {},{},{}", o.volume_path, dims.x, dims.y, dims.z);
    }
    limits.cap_bytes = o.max_memory;
    limits.cap_name = "--max-memory";
    limits.cap_hint = "; raise --max-memory if the machine has the memory to spare";
    return mesh::checkMemory(what, mesh::estimateVolumeMemory(dims, threads), limits);
  }
  if (o.source == PrepOptions::Source::kSynthetic) {
    return mesh::checkMemory(
        fmt::format("--synthetic {} --triangles {}", o.synthetic_name, withCommas(o.triangles)),
        mesh::estimateMeshMemory(o.triangles), limits);
  }
  return {};
}

// Checks the LOD build of the source mesh, now that its size is known, against MemAvailable (to
// which the mesh already held counts).
Status checkMeshMemory(const mesh::TriangleMesh& m, const std::string& source) {
  mesh::MemoryLimits limits;
  if (auto available = memAvailableBytes()) {
    const uint64_t held =
        m.vertexCount() * sizeof(glm::vec3) + m.triangleCount() * 3 * sizeof(uint32_t);
    limits.available_bytes = *available + held;
  }
  return mesh::checkMemory(fmt::format("{}: {} triangles", source, withCommas(m.triangleCount())),
                           mesh::estimateMeshMemory(m.triangleCount()), limits);
}

Result<mesh::TriangleMesh> loadSource(const PrepOptions& o, unsigned threads, std::string& source) {
  if (o.source == PrepOptions::Source::kMesh) {
    StageProgress stage("read mesh", o.quiet);
    auto m = mesh::readMeshFile(o.mesh_path);
    if (!m) return m.error();
    stage.finish(m->triangleCount(), "triangles");
    source = "mesh:" + fs::path(o.mesh_path).filename().string();
    return m;
  }
  if (o.source == PrepOptions::Source::kVolume) {
    StageProgress read("read volume", o.quiet);
    Result<mesh::Volume> volume = Error("");
    const VolumeKind kind = volumeKind(o);
    if (kind == VolumeKind::kDicom) {
      auto info = mesh::scanDicomSeries(o.volume_path, o.series_uid);
      if (info) {
        volume = mesh::readDicomSeries(*info, threads);
      } else {
        volume = info.error();
      }
    } else if (kind == VolumeKind::kImageStack) {
      volume = mesh::readImageStack(o.volume_path, o.stack_spacing, threads);
    } else if (kind == VolumeKind::kNrrd) {
      volume = mesh::readNrrd(o.volume_path);
    } else {
      auto type = mesh::parseVoxelType(o.voxel_type);
      if (!type) return type.error().context("--type");
      volume = mesh::readRawVolume(o.volume_path, o.dims, *type);
      // The reader knows dims and type only as its arguments; they came from these flags.
      if (!volume) {
        return volume.error().context(
            fmt::format("--dims {},{},{} --type {}", o.dims.x, o.dims.y, o.dims.z, o.voxel_type));
      }
    }
    if (!volume) return volume.error();
    const glm::ivec3 d = volume->dims();
    read.finish(
        static_cast<uint64_t>(d.x) * static_cast<uint64_t>(d.y) * static_cast<uint64_t>(d.z),
        "voxels");
    if (o.isos.empty()) return Error("a volume needs at least one --iso");
    const bool coloured = o.isos.size() > 1 || o.isos[0].has_colour;
    mesh::TriangleMesh merged;
    std::vector<std::string> values;
    for (size_t i = 0; i < o.isos.size(); ++i) {
      const IsoSurface& iso = o.isos[i];
      const std::string label =
          o.isos.size() == 1 ? std::string("marching cubes")
                             : fmt::format("marching cubes {}/{} ({}{})", i + 1, o.isos.size(),
                                           iso.value, iso.name.empty() ? "" : " " + iso.name);
      StageProgress mc(label, o.quiet);
      auto m =
          mesh::extractIsosurface(*volume, iso.value, threads, [&](double f) { mc.update(f); });
      if (!m) {
        return m.error().context(o.isos.size() == 1
                                     ? o.volume_path
                                     : fmt::format("{}: --iso {}", o.volume_path, iso.value));
      }
      mc.finish(m->triangleCount(), "triangles");
      values.push_back(fmt::format("{}", iso.value));
      if (o.isos.size() == 1 && !coloured) {
        merged = std::move(*m);
        break;
      }
      // Surfaces stay separate components: each keeps its own vertices, none is welded to
      // another's.
      const size_t base = merged.positions.size();
      if (base + m->positions.size() >= UINT32_MAX) {
        return Error(
            fmt::format("{}: the surfaces together have more vertices than 32-bit "
                        "indices hold",
                        o.volume_path));
      }
      merged.positions.insert(merged.positions.end(), m->positions.begin(), m->positions.end());
      merged.colors.insert(merged.colors.end(), m->positions.size(),
                           iso.has_colour ? iso.colour : kDefaultSurfaceColour);
      for (uint32_t v : m->indices) merged.indices.push_back(static_cast<uint32_t>(base + v));
    }
    if (merged.normals.size() != merged.positions.size()) merged.normals.clear();
    source = fmt::format("volume:{} iso={}", fs::path(o.volume_path).filename().string(),
                         fmt::join(values, ","));
    return merged;
  }
  StageProgress stage("synthetic " + o.synthetic_name, o.quiet);
  auto m = mesh::makeSynthetic(o.synthetic_name, o.triangles, threads,
                               [&](double f) { stage.update(f); });
  if (!m) {
    return m.error().context(
        fmt::format("--synthetic {} --triangles {}", o.synthetic_name, o.triangles));
  }
  stage.finish(m->triangleCount(), "triangles");
  source = "synthetic:" + o.synthetic_name;
  return m;
}

}  // namespace

core::Result<IsoSurface> parseIsoSurface(std::string_view text) {
  const std::string all(text);
  auto bad = [&](const std::string& why) {
    return Error(fmt::format("--iso {}: {} (VALUE[:NAME][=#RRGGBB][@OPACITY])", all, why));
  };
  IsoSurface iso;
  if (const size_t at = text.find('@'); at != std::string_view::npos) {
    const std::string opacity(text.substr(at + 1));
    text = text.substr(0, at);
    char* end = nullptr;
    const double a = std::strtod(opacity.c_str(), &end);
    if (opacity.empty() || end != opacity.c_str() + opacity.size() || !(a >= 0 && a <= 1)) {
      return bad(fmt::format("opacity '{}' is not a number in [0, 1]", opacity));
    }
    if (a < 1) {
      return bad(fmt::format(
          "opacity {} < 1 is not supported: sort-last depth compositing keeps the nearest "
          "fragment of each pixel, so a translucent surface cannot be composited exactly across "
          "renderers",
          opacity));
    }
  }
  if (const size_t eq = text.find('='); eq != std::string_view::npos) {
    std::string_view c = text.substr(eq + 1);
    text = text.substr(0, eq);
    if (c.starts_with('#')) c.remove_prefix(1);
    if (c.size() != 6 || c.find_first_not_of("0123456789abcdefABCDEF") != std::string_view::npos) {
      return bad(fmt::format("colour '{}' is not #RRGGBB", std::string(c)));
    }
    const uint32_t rgb = static_cast<uint32_t>(std::stoul(std::string(c), nullptr, 16));
    iso.has_colour = true;
    iso.colour = ((rgb >> 16) & 0xff) | (rgb & 0xff00) | ((rgb & 0xff) << 16) | 0xff000000u;
  }
  if (const size_t colon = text.find(':'); colon != std::string_view::npos) {
    iso.name = std::string(text.substr(colon + 1));
    text = text.substr(0, colon);
    if (iso.name.empty()) return bad("empty name after ':'");
  }
  const std::string value(text);
  char* end = nullptr;
  iso.value = std::strtof(value.c_str(), &end);
  if (value.empty() || end != value.c_str() + value.size() || !std::isfinite(iso.value)) {
    return bad(fmt::format("value '{}' is not a number", value));
  }
  return iso;
}

namespace {

Status writeText(const fs::path& path, const std::string& text) {
  std::ofstream out(path, std::ios::binary | std::ios::trunc);
  out << text;
  out.close();
  if (!out) return Error(fmt::format("{}: cannot write", path.string()));
  return {};
}

// Writes one partition file per renderer of `ids` (parts[i] is ids[i]'s) into `dir/layout/`,
// but only for the renderers in `keep` (a node's, or all of them): the others' partitions are
// dealt all the same, since each renderer's share depends on the whole deal.
// Writes the partitions of `mode`'s layout that `keep` names and lists them in `manifest_layout`,
// which it names.
Status writeLayout(const fs::path& dir, wall::ViewMode mode, uint32_t level,
                   const std::vector<mesh::Partition>& parts, const std::vector<int>& ids,
                   const std::set<uint32_t>& keep, const mesh::ClusterHierarchy& hierarchy,
                   uint64_t fingerprint, v1::Layout& manifest_layout) {
  manifest_layout.set_name(std::string(wall::viewModeName(mode)));
  // Every renderer of the level gets the same sample of the whole level (from the first share).
  const mesh::LevelSample sample =
      parts.empty() ? mesh::LevelSample{}
                    : mesh::sampleLevel(parts[0].clusters, static_cast<uint32_t>(ids.size()));
  for (size_t i = 0; i < parts.size(); ++i) {
    if (!keep.contains(static_cast<uint32_t>(ids[i]))) continue;
    const auto& part = parts[i];
    mesh::PartitionInfo info;
    info.wall_fingerprint = fingerprint;
    info.layout = dataset::partitionLayout(mode);
    info.level = level;
    info.renderer_id = static_cast<uint32_t>(ids[i]);
    info.renderers_in_level = static_cast<uint32_t>(ids.size());
    info.level_triangles = hierarchy.triangleCount();
    const std::string name = partitionFileName(mode, info.renderer_id);
    const fs::path path = dir / name;
    if (auto s = mesh::writePartitionFile(path.string(), part, info, sample); !s) return s;
    // Re-open what was written: the manifest records the header's checksum, and a write that
    // went wrong is caught here rather than in a renderer.
    auto check = mesh::PartitionFile::open(path.string());
    if (!check) return check.error();
    uint64_t leaf_triangles = 0;
    for (const auto& c : part.clusters) leaf_triangles += c.depth == 0 ? c.triangle_count : 0;
    auto* entry = manifest_layout.add_partitions();
    entry->set_renderer_id(info.renderer_id);
    entry->set_level(level);
    entry->set_file(name);
    entry->set_triangles(part.mesh.triangleCount());
    entry->set_vertices(part.mesh.vertexCount());
    entry->set_clusters(static_cast<uint32_t>(part.clusters.size()));
    entry->set_bytes(check->sizeBytes());
    entry->set_payload_crc32(check->payloadCrc32());
    entry->set_leaf_triangles(leaf_triangles);
  }
  return {};
}

}  // namespace

Result<std::vector<uint32_t>> nodeRenderers(const v1::WallFile& wall, const std::string& wall_path,
                                            const std::vector<std::string>& nodes) {
  std::vector<uint32_t> ids;
  std::vector<std::string> hosts;  // the wall's renderer hosts, in the order the file has them
  for (const auto& r : wall.renderers()) {
    const std::string host = dataset::rendererHost(r);
    if (std::find(hosts.begin(), hosts.end(), host) == hosts.end()) hosts.push_back(host);
    if (nodes.empty() || std::find(nodes.begin(), nodes.end(), host) != nodes.end()) {
      ids.push_back(r.id());
    }
  }
  for (const std::string& node : nodes) {
    if (std::find(hosts.begin(), hosts.end(), node) == hosts.end()) {
      return Error(fmt::format(
          "--node {}: no renderer of wall '{}' ({}) runs on that host; its renderers run on: {} "
          "(a node without renderers needs no data set)",
          node, wall.name(), wall_path, fmt::join(hosts, ", ")));
    }
  }
  std::sort(ids.begin(), ids.end());
  return ids;
}

std::string partitionFileName(wall::ViewMode mode, uint32_t renderer_id) {
  return fmt::format("{}/renderer_{:02}.mwpart", wall::viewModeName(mode), renderer_id);
}

Status checkOutDir(const std::string& out_dir, bool force) {
  const fs::path out(out_dir);
  std::error_code ec;
  const fs::file_status st = fs::symlink_status(out, ec);
  if (st.type() == fs::file_type::not_found) return {};
  if (ec) return Error(fmt::format("--out: cannot read {}: {}", out_dir, ec.message()));
  if (st.type() == fs::file_type::symlink) {
    return Error(fmt::format(
        "--out: {} is a symbolic link; it is not replaced (name the directory it points to)",
        out_dir));
  }
  if (st.type() != fs::file_type::directory) {
    return Error(
        fmt::format("--out: {} exists and is not a directory; it is not replaced", out_dir));
  }
  if (fs::is_empty(out, ec) && !ec) return {};
  if (!force) return Error(fmt::format("--out: {} exists; pass --force to replace it", out_dir));
  if (auto why = notADataSet(out)) {
    return Error(fmt::format(
        "--out: {} is not a metawall data set ({}); it is not replaced, even with --force: remove "
        "it yourself or choose another --out",
        out_dir, *why));
  }
  return {};
}

namespace {

Result<v1::DatasetManifest> runPrepUnguarded(const PrepOptions& o) {
  auto wall_file = wall::loadWallFile(o.wall_path);
  if (!wall_file) return wall_file.error();
  const v1::WallFile& w = *wall_file;
  const wall::WallGeometry geometry = wall::geometryOf(w);
  const wall::AcuityModel acuity = wall::acuityOf(w);
  const std::vector<wall::LevelSpec> levels = wall::levelSpecsOf(w);
  const int renderers = w.renderers_size();
  const unsigned threads = o.threads > 0 ? o.threads : core::hardwareThreads();

  if (o.cluster_size < 1 || o.cluster_size > mesh::kMaxLodClusterTriangles) {
    return Error(fmt::format("--cluster: {} is outside 1..{}", o.cluster_size,
                             mesh::kMaxLodClusterTriangles));
  }
  // The nodes first: a host that is not the wall's is a mistake in the command, said before the
  // output is looked at or anything is read.
  auto node_ids = nodeRenderers(w, o.wall_path, o.nodes);
  if (!node_ids) return node_ids.error();
  const std::set<uint32_t> keep(node_ids->begin(), node_ids->end());
  const fs::path out = fs::absolute(o.out_dir).lexically_normal();
  if (out.filename().empty())
    return Error(fmt::format("--out: '{}' names no directory", o.out_dir));
  if (auto s = checkOutDir(out.string(), o.force); !s) return s.error();
  if (auto s = checkSourceMemory(o, threads); !s) return s.error();
  std::error_code ec;
  fs::create_directories(out.parent_path(), ec);
  if (ec)
    return Error(
        fmt::format("--out: cannot create {}: {}", out.parent_path().string(), ec.message()));
  StagingDir staging(out.parent_path() /
                     fmt::format(".{}.tmp-{}", out.filename().string(), getpid()));
  {
    // Created under the guard: a signal that removed the staging directory a moment before
    // would otherwise see it made again as the process exits.
    CommitGuard guard;
    fs::remove_all(staging.path(), ec);
    for (const wall::ViewMode mode : {wall::ViewMode::kFoveated, wall::ViewMode::kFullres}) {
      const std::string_view sub = wall::viewModeName(mode);
      fs::create_directories(staging.path() / sub, ec);
      if (ec)
        return Error(
            fmt::format("cannot create {}: {}", (staging.path() / sub).string(), ec.message()));
    }
  }

  v1::DatasetManifest manifest;
  manifest.set_version(dataset::kManifestVersion);
  manifest.set_wall_name(w.name());
  const uint64_t fingerprint = wall::wallFingerprint(w);
  manifest.set_wall_fingerprint(fingerprint);
  manifest.set_simplifier(o.simplifier == mesh::Simplifier::kOpenMesh ? "openmesh"
                                                                      : "meshoptimizer");
  manifest.set_cluster_size(o.cluster_size);
  {
    std::set<std::string> seen;
    for (const std::string& node : o.nodes) {
      if (seen.insert(node).second) manifest.add_nodes(node);
    }
  }
  auto stageTime = [&](const std::string& name, double seconds) {
    auto* t = manifest.add_stage_times();
    t->set_stage(name);
    t->set_seconds(seconds);
  };

  // 1. The full-resolution mesh.
  const auto t0 = std::chrono::steady_clock::now();
  std::string source;
  auto full = loadSource(o, threads, source);
  if (!full) return full.error();
  if (auto s = checkMeshMemory(*full, source); !s) return s.error();
  manifest.set_source(source);
  stageTime("source", std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count());
  {
    StageProgress stage("normals", o.quiet);
    mesh::computeVertexNormals(*full);
    stageTime("normals", stage.finish(full->vertexCount(), "vertices"));
  }
  const mesh::Bounds bounds = mesh::computeBounds(*full);
  for (int i = 0; i < 3; ++i) {
    manifest.add_bounds_min(bounds.min[i]);
    manifest.add_bounds_max(bounds.max[i]);
  }

  // 2. One LOD per level, each simplified from the one before (cheaper than from the full mesh).
  const std::vector<double> fractions = wall::lodFractions(geometry, acuity, levels);
  std::vector<mesh::TriangleMesh> lods;
  lods.reserve(levels.size());  // lods[0] is read by the thread below while the others are added
  lods.push_back(std::move(*full));
  std::vector<uint64_t> counts{lods[0].triangleCount()};
  // Level 0's cluster hierarchy, the largest piece of work, is built meanwhile on the other
  // threads: the simplifier of the coarser LODs, and then their hierarchies, run on one thread.
  // Its progress is not shown (the other stages print theirs); its time is recorded when it is
  // collected.
  const auto h0_start = std::chrono::steady_clock::now();
  auto h0_future = std::async(std::launch::async, [&lods, &o, threads] {
    mesh::HierarchyOptions ho;
    ho.cluster_triangles = o.cluster_size;
    ho.threads = threads;
    ho.shading_weight = o.shading_weight;  // the fovea's: see HierarchyOptions::shading_weight
    return mesh::buildClusterHierarchy(lods[0], ho);
  });
  for (size_t k = 1; k < levels.size(); ++k) {
    const uint64_t target = std::max<uint64_t>(
        1, static_cast<uint64_t>(std::llround(fractions[k] * static_cast<double>(counts[0]))));
    StageProgress stage(fmt::format("LOD level {} ({:.1f}%)", k, 100.0 * fractions[k]), o.quiet);
    auto lod = mesh::simplifyTo(lods.back(), target, o.simplifier);
    if (!lod) return lod.error().context(fmt::format("LOD of level {}", k));
    stageTime(fmt::format("lod{}", k),
              stage.finish(lod->triangleCount(), "triangles", lods.back().triangleCount()));
    counts.push_back(lod->triangleCount());
    lods.push_back(std::move(*lod));
  }

  // 3. The plan for the LODs as built, then the partitions of both layouts.
  auto plan = wall::makePlanForCounts(levels, fractions, counts, renderers);
  if (!plan) return plan.error().context(o.wall_path);
  for (const auto& level : plan->levels) {
    auto* ml = manifest.add_levels();
    ml->set_level(static_cast<uint32_t>(level.level));
    ml->set_scale(static_cast<uint32_t>(level.scale));
    ml->set_lod_fraction(level.lod_fraction);
    ml->set_triangles(level.triangles);
    ml->set_vertices(lods[static_cast<size_t>(level.level)].vertexCount());
    for (int id : level.renderer_ids) ml->add_renderer_ids(static_cast<uint32_t>(id));
  }
  // 4. A cluster LOD hierarchy per level's LOD (its depth 0 is the LOD itself: the exact mode
  // draws that), dealt to the level's renderers; level 0's also to every renderer (fullres).
  // The coarser levels' first, on this thread alone (level 0's is still being built on the
  // others), then level 0's is collected.
  std::vector<mesh::ClusterHierarchy> hierarchies(plan->levels.size());
  auto record = [&](size_t k, const mesh::ClusterHierarchy& h, double seconds) {
    stageTime(fmt::format("cluster_lod{}", k), seconds);
    auto* ml = manifest.mutable_levels(static_cast<int>(k));
    ml->set_hierarchy_triangles(h.triangleCount());
    ml->set_hierarchy_depths(static_cast<uint32_t>(h.depth_triangles.size()));
  };
  for (size_t k = 1; k < plan->levels.size(); ++k) {
    StageProgress stage(fmt::format("cluster LOD level {}", k), o.quiet);
    mesh::HierarchyOptions ho;
    ho.cluster_triangles = o.cluster_size;
    ho.threads = 1;
    ho.progress = [&](double f) { stage.update(f); };
    ho.shading_weight = 0;  // the periphery: geometric error only
    auto h = mesh::buildClusterHierarchy(lods[k], ho);
    if (!h) return h.error().context(fmt::format("level {}", k));
    record(k, *h, stage.finish(h->triangleCount(), "triangles", lods[k].triangleCount()));
    hierarchies[k] = std::move(*h);
  }
  {
    StageProgress stage("cluster LOD level 0", o.quiet);
    auto h = h0_future.get();
    if (!h) return h.error().context("level 0");
    stage.finish(h->triangleCount(), "triangles", lods[0].triangleCount());
    record(0, *h,
           std::chrono::duration<double>(std::chrono::steady_clock::now() - h0_start).count());
    hierarchies[0] = std::move(*h);
  }
  {
    StageProgress stage("partitions foveated", o.quiet);
    auto* layout = manifest.add_layouts();
    uint64_t dealt = 0;
    for (const auto& level : plan->levels) {
      const auto k = static_cast<size_t>(level.level);
      auto parts = mesh::dealHierarchy(lods[k], hierarchies[k],
                                       static_cast<uint32_t>(level.renderer_ids.size()));
      if (!parts) return parts.error().context(fmt::format("foveated level {}", k));
      if (auto s =
              writeLayout(staging.path(), wall::ViewMode::kFoveated, static_cast<uint32_t>(k),
                          *parts, level.renderer_ids, keep, hierarchies[k], fingerprint, *layout);
          !s) {
        return s.error();
      }
      dealt += hierarchies[k].triangleCount();
      stage.update(static_cast<double>(level.level + 1) / static_cast<double>(plan->levels.size()));
    }
    stageTime("partitions_foveated", stage.finish(dealt, "triangles"));
  }
  {
    StageProgress stage("partitions fullres", o.quiet);
    auto* layout = manifest.add_layouts();
    std::vector<int> all(static_cast<size_t>(renderers));
    for (int i = 0; i < renderers; ++i) all[static_cast<size_t>(i)] = i;
    auto parts = mesh::dealHierarchy(lods[0], hierarchies[0], static_cast<uint32_t>(renderers));
    if (!parts) return parts.error().context("fullres");
    if (auto s = writeLayout(staging.path(), wall::ViewMode::kFullres, 0, *parts, all, keep,
                             hierarchies[0], fingerprint, *layout);
        !s) {
      return s.error();
    }
    stageTime("partitions_fullres", stage.finish(hierarchies[0].triangleCount(), "triangles"));
  }

  // 5. The manifest, then the rename that makes the data set appear whole.
  std::string text;
  google::protobuf::TextFormat::PrintToString(manifest, &text);
  if (auto s =
          writeText(staging.path() / dataset::kManifestFile,
                    "# metawall data set manifest (proto/metawall/v1/manifest.proto)\n" + text);
      !s) {
    return s.error();
  }
  // What is at `out` now is checked again: it may have changed during the run. A signal waits
  // for the renames (CommitGuard); the old data set, once aside, is removed on a signal too.
  std::optional<RemoveOnInterrupt> old_on_interrupt;
  {
    CommitGuard guard;
    if (auto s = checkOutDir(out.string(), o.force); !s) return s.error();
    if (fs::exists(fs::symlink_status(out, ec))) {
      const fs::path old =
          out.parent_path() / fmt::format(".{}.old-{}", out.filename().string(), getpid());
      fs::rename(out, old, ec);
      if (ec)
        return Error(fmt::format("cannot move the old {} aside: {}", out.string(), ec.message()));
      old_on_interrupt.emplace(old);
      fs::rename(staging.path(), out, ec);
      if (ec) {
        std::error_code ignored;
        fs::rename(old, out, ignored);
        return Error(fmt::format("cannot rename {} to {}: {}", staging.path().string(),
                                 out.string(), ec.message()));
      }
    } else {
      fs::rename(staging.path(), out, ec);
      if (ec)
        return Error(fmt::format("cannot rename {} to {}: {}", staging.path().string(),
                                 out.string(), ec.message()));
    }
    staging.committed();
  }
  if (old_on_interrupt) fs::remove_all(old_on_interrupt->path(), ec);

  if (!o.quiet) {
    fmt::print(stderr, "\n{}", formatPlanTable(w, *plan, 0.5, 0.5));
  }
  return manifest;
}

}  // namespace

Result<v1::DatasetManifest> runPrep(const PrepOptions& o) {
  // The estimates leave room but are estimates: memory that runs out anyway is an error like the
  // others (and the staging directory goes with the stack that unwinds).
  try {
    return runPrepUnguarded(o);
  } catch (const std::bad_alloc&) {
    return Error(
        "out of memory (the estimate before the run was too low for this input); free memory, "
        "or use fewer --threads");
  }
}

}  // namespace metawall::prep

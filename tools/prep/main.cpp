// metawall-prep: turns a mesh, a scalar volume or a synthetic data set into the LOD partitions a
// wall's renderers draw (docs/ARCHITECTURE.md "Interfaces"), or prints the plan for a wall.
//
//   (--iso V[:NAME][=#RRGGBB] is repeatable: several surfaces, each in its colour)
//   metawall-prep --wall FILE --out DIR (--mesh FILE | --volume FILE --dims X,Y,Z --type T --iso V
//                 | --volume FILE.nrrd --iso V | --volume DIR [--series UID] --iso V
//                 | --dicom DIR [--series UID] --iso V | --volume DIR --spacing X,Y,Z --iso V
//                 | --synthetic NAME --triangles N) [--cluster N] [--simplifier S] [--threads N]
//                 [--max-memory SIZE] [--force] [--node HOST ...]
//   metawall-prep plan --wall FILE --triangles N [--gaze X,Y] [--node HOST ...]
#include <sys/resource.h>

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <filesystem>
#include <sstream>
#include <string>
#include <vector>

#include <fmt/format.h>
#include <CLI/CLI.hpp>

#include "interrupt.h"
#include "metawall/core/exit_codes.h"
#include "metawall/core/log.h"
#include "metawall/daemon/command_line.h"
#include "metawall/mesh/image_stack.h"
#include "metawall/mesh/memory_estimate.h"
#include "metawall/mesh/synthetic.h"
#include "metawall/wall/from_wall_file.h"
#include "metawall/wall/planner.h"
#include "metawall/wall/wall_file.h"
#include "metawall/wall/wall_warnings.h"
#include "pipeline.h"
#include "plan_table.h"

namespace {

using metawall::prep::PrepOptions;

constexpr int kExitInput = metawall::core::kExitSetup;  // bad input: nothing was written

int runPlan(const std::string& wall_path, uint64_t triangles, const std::vector<double>& gaze,
            const std::vector<std::string>& nodes, const std::vector<std::string>& viewer_gazes) {
  auto w = metawall::wall::loadWallFile(wall_path);
  if (!w) {
    fmt::print(stderr, "metawall-prep: {}\n", w.error().message());
    return kExitInput;
  }
  if (auto ids = metawall::prep::nodeRenderers(*w, wall_path, nodes); !ids) {
    return metawall::daemon::usageFailed("metawall-prep", ids.error().message());
  }
  // Several viewers' split, before anything is printed: a bad --viewer is a usage error.
  std::string viewer_split;
  if (!viewer_gazes.empty()) {
    std::vector<std::pair<double, double>> gazes;
    for (const std::string& text : viewer_gazes) {
      double x = 0, y = 0;
      char comma = 0;
      std::istringstream in(text);
      if (!(in >> x >> comma >> y) || comma != ',' || !in.eof() || !(x >= 0 && x <= 1) ||
          !(y >= 0 && y <= 1)) {
        return metawall::daemon::usageFailed(
            "metawall-prep",
            fmt::format("--viewer {}: expected X,Y in [0, 1], e.g. 0.3,0.6", text));
      }
      gazes.emplace_back(x, y);
    }
    auto split = metawall::prep::formatViewerSplit(*w, gazes);
    if (!split) return metawall::daemon::usageFailed("metawall-prep", split.error().message());
    viewer_split = std::move(*split);
  }
  const auto levels = metawall::wall::levelSpecsOf(*w);
  auto plan = metawall::wall::makePlan(metawall::wall::geometryOf(*w), metawall::wall::acuityOf(*w),
                                       levels, w->renderers_size(), triangles);
  if (!plan) {
    fmt::print(stderr, "metawall-prep: {}: {}\n", wall_path, plan.error().message());
    return kExitInput;
  }
  fmt::print("{}", metawall::prep::formatPlanTable(*w, *plan, gaze[0], gaze[1]));
  fmt::print("\n{}", metawall::prep::formatNodePlan(*w, *plan, nodes));
  if (!viewer_split.empty()) fmt::print("\n{}", viewer_split);
  for (const std::string& warning : metawall::wall::wallWarnings(*w)) {
    fmt::print(stderr, "metawall-prep: {}: warning: {}\n", wall_path, warning);
  }
  return 0;
}

}  // namespace

int main(int argc, char** argv) {
  // First, before any thread exists: every thread must inherit the blocked signals.
  metawall::prep::installInterruptCleanup();
  metawall::core::initLogging("metawall-prep");
  CLI::App app{
      "metawall-prep: build a data set's LOD meshes and per-renderer partitions for a wall,\n"
      "or print the plan (levels, viewports, LOD fractions, renderers) with 'plan'."};
  app.set_version_flag("--version", std::string("metawall-prep ") + METAWALL_VERSION);

  PrepOptions o;
  std::vector<int> dims;
  std::string simplifier = "meshoptimizer";
  app.add_option("--wall", o.wall_path, "wall file (protobuf text format)")
      ->check(CLI::ExistingFile);
  app.add_option("--out", o.out_dir, "data set directory to create");
  auto* mesh_opt = app.add_option("--mesh", o.mesh_path,
                                  "mesh file: OFF, PLY, OBJ, STL or glTF 2.0 (.gltf, .glb)");
  auto* volume_opt = app.add_option(
      "--volume", o.volume_path,
      "scalar volume: raw (with --dims, --type), NRRD, a folder of a DICOM series, or a folder of "
      "greyscale PNG or TIFF slices (with --spacing)");
  std::string dicom_dir;
  auto* dicom_opt = app.add_option("--dicom", dicom_dir,
                                   "a folder of a DICOM series (as --volume DIR, never read as "
                                   "an image stack); --iso is in the rescaled units (CT: HU)");
  auto* series_opt = app.add_option(
      "--series", o.series_uid,
      "SeriesInstanceUID of the series to read where the DICOM folder holds several");
  std::vector<float> spacing;
  auto* spacing_opt = app.add_option("--spacing", spacing,
                                     "image stack voxel spacing X,Y,Z (model units; required "
                                     "for a folder of PNG or TIFF slices)")
                          ->delimiter(',')
                          ->expected(3);
  app.add_option("--dims", dims, "raw volume size in voxels, X,Y,Z")->delimiter(',')->expected(3);
  app.add_option("--type", o.voxel_type, "raw voxel type: u8, u16 or f32");
  std::vector<std::string> iso_specs;
  auto* iso_opt = app.add_option(
      "--iso", iso_specs,
      "surface to extract: VALUE[:NAME][=#RRGGBB] (repeatable: each surface extracted on its own, "
      "in its colour; plain VALUE: the default colour; @OPACITY below 1 is refused)");
  auto* synth_opt = app.add_option(
      "--synthetic", o.synthetic_name,
      fmt::format("synthetic data set: {}", fmt::join(metawall::mesh::syntheticNames(), ", ")));
  auto* tri_opt = app.add_option("--triangles", o.triangles, "triangles of the synthetic mesh");
  app.add_option("--shading-weight", o.shading_weight,
                 "level 0's cluster LOD keeps lit detail down to tau / W pixels (0: geometric "
                 "error only; the other levels always use geometric error)")
      ->capture_default_str()
      ->check(CLI::Range(0.0f, 4.0f));
  app.add_option("--cluster", o.cluster_size,
                 "triangles per cluster (1 = the paper's per-triangle modulo)")
      ->capture_default_str();
  app.add_option("--simplifier", simplifier, "LOD simplifier: meshoptimizer or openmesh")
      ->capture_default_str();
  app.add_option("--threads", o.threads, "threads for extraction (0 = all cores)");
  std::string max_memory = "4G";
  app.add_option("--max-memory", max_memory,
                 "refuse a volume whose estimated peak memory (from its declared dims) is more "
                 "than SIZE (K, M, G or T; 0: no cap; every job is also held to MemAvailable)")
      ->capture_default_str();
  app.add_flag("--force", o.force,
               "replace DIR if it is a data set (a directory holding anything else is never "
               "replaced)");
  app.add_flag("--quiet", o.quiet, "no progress lines");
  app.add_option("--node", o.nodes,
                 "write only what the renderers on HOST (renderers { host } of the wall file) "
                 "read: their partitions in both layouts and a manifest that lists just those "
                 "(repeatable; default: the whole wall)");
  mesh_opt->excludes(volume_opt)->excludes(synth_opt)->excludes(dicom_opt);
  volume_opt->excludes(synth_opt)->excludes(dicom_opt);
  dicom_opt->excludes(synth_opt);

  std::string plan_wall;
  uint64_t plan_triangles = 0;
  std::vector<double> gaze{0.5, 0.5};
  auto* plan = app.add_subcommand("plan", "print the plan for a wall without building anything");
  plan->add_option("--wall", plan_wall, "wall file")->required()->check(CLI::ExistingFile);
  plan->add_option("--triangles", plan_triangles, "triangles of the full mesh")
      ->required()
      ->check(CLI::PositiveNumber);
  plan->add_option("--gaze", gaze, "gaze for the viewports, normalized X,Y (default 0.5,0.5)")
      ->delimiter(',')
      ->expected(2);
  std::vector<std::string> plan_viewers;
  plan->add_option("--viewer", plan_viewers,
                   "a viewer's gaze, normalized X,Y (repeatable, viewer 0 first): also print how "
                   "the renderers are split between these viewers' pyramids");
  std::vector<std::string> plan_nodes;
  plan->add_option("--node", plan_nodes,
                   "show what metawall-prep --node HOST would write for these hosts only "
                   "(repeatable; default: every node)");

  if (auto code = metawall::daemon::parseCommandLine(app, argc, argv)) return *code;
  if (*plan) return runPlan(plan_wall, plan_triangles, gaze, plan_nodes, plan_viewers);

  auto usage = [&](const std::string& what) {
    return metawall::daemon::usageFailed("metawall-prep", what);
  };
  if (o.wall_path.empty()) return usage("--wall is required");
  if (o.out_dir.empty()) return usage("--out is required");
  if (*mesh_opt) {
    o.source = PrepOptions::Source::kMesh;
  } else if (*volume_opt || *dicom_opt) {
    o.source = PrepOptions::Source::kVolume;
    if (*dicom_opt) {
      o.volume_path = dicom_dir;
      o.dicom = true;
      if (!*iso_opt) return usage("--dicom needs --iso");
    } else if (!*iso_opt) {
      return usage("--volume needs --iso");
    }
    std::error_code ec;
    const bool folder = std::filesystem::is_directory(o.volume_path, ec);
    const bool stack = folder && !o.dicom && metawall::mesh::isImageStackDir(o.volume_path);
    if (o.dicom && !folder) return usage("--dicom " + o.volume_path + ": not a folder");
    if (stack) {
      if (spacing.size() != 3) {
        return usage("--volume " + o.volume_path +
                     " is a folder of PNG or TIFF slices: an image stack needs --spacing X,Y,Z");
      }
      if (!(spacing[0] > 0 && spacing[1] > 0 && spacing[2] > 0)) {
        return usage("--spacing: every component must be > 0");
      }
      o.stack_spacing = {spacing[0], spacing[1], spacing[2]};
      if (*series_opt) return usage("--series is for DICOM series, not image stacks");
    } else if (*spacing_opt) {
      return usage(
          "--spacing is for image stacks (folders of PNG or TIFF slices); a DICOM series, "
          "raw or NRRD volume gives its own");
    }
    if (*series_opt && !folder) return usage("--series is for DICOM series (folders)");
    const bool nrrd = o.volume_path.ends_with(".nrrd") || o.volume_path.ends_with(".nhdr");
    if (!nrrd && !folder) {
      if (dims.size() != 3) return usage("a raw --volume needs --dims X,Y,Z");
      if (o.voxel_type.empty()) return usage("a raw --volume needs --type u8|u16|f32");
      o.dims = {dims[0], dims[1], dims[2]};
    }
  } else if (*synth_opt) {
    o.source = PrepOptions::Source::kSynthetic;
    if (!*tri_opt) return usage("--synthetic needs --triangles N");
  } else {
    return usage(
        "say what to prepare: --mesh FILE, --volume FILE|DIR, --dicom DIR or --synthetic NAME");
  }
  for (const std::string& spec : iso_specs) {
    auto iso = metawall::prep::parseIsoSurface(spec);
    if (!iso) return usage(iso.error().message());
    o.isos.push_back(*iso);
  }
  auto bytes = metawall::mesh::parseByteSize(max_memory);
  if (!bytes) return usage("--max-memory: " + bytes.error().message());
  o.max_memory = *bytes;
  auto s = metawall::mesh::parseSimplifier(simplifier);
  if (!s) return usage("--simplifier: " + s.error().message());
  o.simplifier = *s;

  // An unknown --node is a mistake in the command line: refused with the usage code, before the
  // pipeline reads or writes anything.
  if (!o.nodes.empty()) {
    auto w = metawall::wall::loadWallFile(o.wall_path);
    if (!w) {
      fmt::print(stderr, "metawall-prep: {}\n", w.error().message());
      return kExitInput;
    }
    if (auto ids = metawall::prep::nodeRenderers(*w, o.wall_path, o.nodes); !ids) {
      return usage(ids.error().message());
    }
  }
  const auto started = std::chrono::steady_clock::now();
  auto manifest = metawall::prep::runPrep(o);
  if (!manifest) {
    fmt::print(stderr, "metawall-prep: {}\n", manifest.error().message());
    return kExitInput;
  }
  rusage usage_now{};
  getrusage(RUSAGE_SELF, &usage_now);
  if (!o.quiet) {
    // Wall clock: some stages run side by side, so their times add up to more.
    const double total =
        std::chrono::duration<double>(std::chrono::steady_clock::now() - started).count();
    fmt::print(stderr, "\nwrote {} ({:.1f} s, peak memory {:.0f} MiB)\n", o.out_dir, total,
               static_cast<double>(usage_now.ru_maxrss) / 1024.0);
    if (!manifest->nodes().empty()) {
      std::vector<uint32_t> ids;
      for (const auto& p : manifest->layouts(0).partitions()) ids.push_back(p.renderer_id());
      std::sort(ids.begin(), ids.end());
      fmt::print(stderr,
                 "for {} only: the partitions of renderers {} (both layouts); copy it to the "
                 "data set directory of {}\n",
                 fmt::join(manifest->nodes(), ", "), fmt::join(ids, ", "),
                 manifest->nodes_size() == 1 ? "that node" : "those nodes");
    }
  }
  return 0;
}

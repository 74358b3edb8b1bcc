#include "metawall/dataset/dataset.h"

#include <cerrno>
#include <cmath>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <vector>

#include <fmt/format.h>
#include <google/protobuf/io/tokenizer.h>
#include <google/protobuf/text_format.h>

#include "metawall/wall/wall_file.h"

namespace metawall::dataset {
namespace {

namespace fs = std::filesystem;

// Keeps protobuf's first parse error with its position, for the message.
class FirstError : public google::protobuf::io::ErrorCollector {
 public:
  void AddError(int line, google::protobuf::io::ColumnNumber column,
                const std::string& message) override {
    if (!message_.empty()) return;
    message_ = fmt::format("{}:{}: {}", line + 1, column + 1, message);
  }
  const std::string& message() const { return message_; }

 private:
  std::string message_;
};

}  // namespace

uint32_t partitionLayout(wall::ViewMode mode) {
  switch (mode) {
    case wall::ViewMode::kFoveated:
      return mesh::kLayoutFoveated;
    case wall::ViewMode::kFullres:
      return mesh::kLayoutFullres;
  }
  return mesh::kLayoutFoveated;  // not reached: every mode is handled above
}

core::Result<v1::DatasetManifest> loadManifest(const std::string& dataset_dir) {
  const std::string path = (fs::path(dataset_dir) / kManifestFile).string();
  std::ifstream in(path, std::ios::binary);
  if (!in) return core::Error(fmt::format("{}: cannot open: {}", path, std::strerror(errno)));
  std::stringstream text;
  text << in.rdbuf();
  if (in.bad()) return core::Error(fmt::format("{}: cannot read: {}", path, std::strerror(errno)));
  v1::DatasetManifest manifest;
  google::protobuf::TextFormat::Parser parser;
  FirstError errors;
  parser.RecordErrorsTo(&errors);
  if (!parser.ParseFromString(text.str(), &manifest)) {
    return core::Error(fmt::format(
        "{}:{}", path, errors.message().empty() ? " not a data set manifest" : errors.message()));
  }
  return manifest;
}

std::string rendererHost(const v1::Renderer& renderer) {
  return renderer.host().empty() ? std::string("127.0.0.1") : renderer.host();
}

std::string describeCoverage(const v1::DatasetManifest& manifest) {
  if (manifest.nodes().empty()) return "the whole wall";
  return fmt::format("node{} {}", manifest.nodes_size() == 1 ? "" : "s",
                     fmt::join(manifest.nodes(), ", "));
}

core::Result<wall::ModelBounds> checkManifest(const v1::DatasetManifest& manifest,
                                              const std::string& dataset_dir,
                                              const v1::WallFile& wall, wall::ViewMode mode) {
  const std::string name = (fs::path(dataset_dir) / kManifestFile).string();
  auto fail = [&](std::string what) { return core::Error(fmt::format("{}: {}", name, what)); };
  if (manifest.version() != kManifestVersion) {
    return fail(fmt::format("manifest version {}, this build reads {}{}", manifest.version(),
                            kManifestVersion,
                            manifest.version() < kManifestVersion
                                ? ": the data set predates the cluster LOD hierarchy, run "
                                  "metawall-prep again"
                                : ""));
  }
  const uint64_t fingerprint = wall::wallFingerprint(wall);
  if (manifest.wall_fingerprint() != fingerprint) {
    return fail(fmt::format(
        "data set made for wall '{}' (fingerprint {:#018x}), this is wall '{}' ({:#018x}); "
        "run metawall-prep for this wall",
        manifest.wall_name(), manifest.wall_fingerprint(), wall.name(), fingerprint));
  }

  wall::ModelBounds bounds;
  if (manifest.bounds_min_size() != 3 || manifest.bounds_max_size() != 3) {
    return fail(fmt::format("bounds_min and bounds_max must have 3 values each, got {} and {}",
                            manifest.bounds_min_size(), manifest.bounds_max_size()));
  }
  for (int i = 0; i < 3; ++i) {
    const double lo = manifest.bounds_min(i), hi = manifest.bounds_max(i);
    if (!std::isfinite(lo) || !std::isfinite(hi) || lo > hi) {
      return fail(
          fmt::format("model bounds axis {}: [{}, {}] is not a finite interval", i, lo, hi));
    }
    bounds.min[i] = lo;
    bounds.max[i] = hi;
  }

  const std::vector<uint32_t> scales = wall::levelScales(wall);
  if (mode == wall::ViewMode::kFoveated) {
    if (static_cast<size_t>(manifest.levels_size()) != scales.size()) {
      return fail(fmt::format("the data set has {} levels, the wall {}", manifest.levels_size(),
                              scales.size()));
    }
    for (int k = 0; k < manifest.levels_size(); ++k) {
      if (manifest.levels(k).scale() != scales[static_cast<size_t>(k)]) {
        return fail(fmt::format("level {} has scale {} in the data set, {} in the wall", k,
                                manifest.levels(k).scale(), scales[static_cast<size_t>(k)]));
      }
    }
  }
  return bounds;
}

core::Result<PartitionChoice> choosePartition(const v1::DatasetManifest& manifest,
                                              const std::string& dataset_dir,
                                              const v1::WallFile& wall, uint32_t renderer_id,
                                              wall::ViewMode mode, PartitionRefusal* why) {
  if (why != nullptr) *why = PartitionRefusal::kOther;
  const std::string name = (fs::path(dataset_dir) / kManifestFile).string();
  auto fail = [&](std::string what) { return core::Error(fmt::format("{}: {}", name, what)); };
  auto bounds = checkManifest(manifest, dataset_dir, wall, mode);
  if (!bounds) return bounds.error();
  PartitionChoice choice;
  choice.bounds = *bounds;
  const std::vector<uint32_t> scales = wall::levelScales(wall);

  const std::string_view layout_name = wall::viewModeName(mode);
  const v1::Layout* layout = nullptr;
  std::vector<std::string> names;
  for (const auto& l : manifest.layouts()) {
    names.push_back(l.name());
    if (l.name() == layout_name) layout = &l;
  }
  if (layout == nullptr) {
    return fail(fmt::format(
        "no layout '{}' (the data set has: {})", layout_name,
        names.empty() ? std::string("none") : fmt::format("{}", fmt::join(names, ", "))));
  }
  const v1::PartitionEntry* entry = nullptr;
  for (const auto& p : layout->partitions()) {
    if (p.renderer_id() != renderer_id) continue;
    if (entry != nullptr) {
      return fail(fmt::format("layout '{}' lists renderer {} twice", layout_name, renderer_id));
    }
    entry = &p;
  }
  if (entry == nullptr && !manifest.nodes().empty()) {
    // A node's subset: the renderer belongs to another node, which is a deployment mistake (the
    // wrong node's copy) rather than a broken data set, and the message says which is which.
    std::string host = "no host: it is not in the wall file";
    for (const auto& r : wall.renderers()) {
      if (r.id() == renderer_id) host = "host " + rendererHost(r);
    }
    if (why != nullptr) *why = PartitionRefusal::kOtherNode;
    return fail(fmt::format(
        "data set {} was written for {} and has no partition for renderer {}, which runs on {}: "
        "give this renderer the data set of its own node or the whole wall's",
        dataset_dir, describeCoverage(manifest), renderer_id, host));
  }
  if (entry == nullptr) {
    return fail(fmt::format("layout '{}' has no partition for renderer {} ({} partitions)",
                            layout_name, renderer_id, layout->partitions_size()));
  }
  if (mode == wall::ViewMode::kFoveated && entry->level() >= scales.size()) {
    return fail(fmt::format("renderer {}'s partition is of level {}, the pyramid has {} levels",
                            renderer_id, entry->level(), scales.size()));
  }
  if (mode == wall::ViewMode::kFullres && entry->level() != 0) {
    return fail(fmt::format("renderer {}'s fullres partition is of level {}, not 0", renderer_id,
                            entry->level()));
  }
  const fs::path file(entry->file());
  bool escapes = file.empty() || file.is_absolute();
  for (const auto& part : file) escapes = escapes || part == "..";
  if (escapes) {
    return fail(fmt::format("renderer {}'s partition file '{}' is not a path inside the data set",
                            renderer_id, entry->file()));
  }
  choice.entry = *entry;
  choice.path = (fs::path(dataset_dir) / file).string();
  return choice;
}

core::Result<std::vector<std::vector<PartitionChoice>>> chooseEveryLevel(
    const v1::DatasetManifest& manifest, const std::string& dataset_dir, const v1::WallFile& wall) {
  const std::string name = (fs::path(dataset_dir) / kManifestFile).string();
  if (!manifest.nodes().empty()) {
    return core::Error(fmt::format(
        "{}: several viewers need the whole wall's data set on every render node; data set {} "
        "was written for {}",
        name, dataset_dir, describeCoverage(manifest)));
  }
  auto bounds = checkManifest(manifest, dataset_dir, wall, wall::ViewMode::kFoveated);
  if (!bounds) return bounds.error();
  std::vector<std::vector<PartitionChoice>> levels;
  for (const auto& level : manifest.levels()) {
    if (level.level() != levels.size() || level.renderer_ids().empty()) {
      return core::Error(fmt::format("{}: levels[{}] is level {} with {} renderers", name,
                                     levels.size(), level.level(), level.renderer_ids_size()));
    }
    std::vector<PartitionChoice>& choices = levels.emplace_back();
    for (const uint32_t id : level.renderer_ids()) {
      auto c = choosePartition(manifest, dataset_dir, wall, id, wall::ViewMode::kFoveated);
      if (!c) return c.error();
      if (c->entry.level() != level.level()) {
        return core::Error(
            fmt::format("{}: renderer {} is listed in level {} but its partition "
                        "is of level {}",
                        name, id, level.level(), c->entry.level()));
      }
      choices.push_back(std::move(*c));
    }
  }
  return levels;
}

core::Status checkAgainstManifest(const mesh::PartitionFile& file, const v1::PartitionEntry& entry,
                                  const std::string& path) {
  if (file.sizeBytes() != entry.bytes() || file.payloadCrc32() != entry.payload_crc32()) {
    return core::Error(fmt::format(
        "{}: not the partition the manifest lists ({} bytes, CRC32 {:08x}; the manifest says {} "
        "bytes, {:08x}): the data set is inconsistent, run metawall-prep again",
        path, file.sizeBytes(), file.payloadCrc32(), entry.bytes(), entry.payload_crc32()));
  }
  return {};
}

core::Status checkPartitionFile(const PartitionChoice& choice) {
  auto file = mesh::PartitionFile::open(choice.path);
  if (!file) return file.error();
  return checkAgainstManifest(*file, choice.entry, choice.path);
}

}  // namespace metawall::dataset

#include "metawall/launch/preflight.h"

#include <algorithm>
#include <cmath>

#include <fmt/format.h>

#include "metawall/core/host_port.h"
#include "metawall/dataset/dataset.h"
#include "prep_node_hint.h"

namespace metawall::launch {

core::Status checkRunOptions(const LaunchOptions& options) {
  if (options.fps < 1 || options.fps > 1000) {
    return core::Error(fmt::format("--fps {}: must be in [1, 1000]", options.fps));
  }
  if (!std::isfinite(options.ready_timeout_s) || options.ready_timeout_s <= 0 ||
      options.ready_timeout_s > 86400) {
    return core::Error(fmt::format("--ready-timeout {}: must be a number of seconds in (0, 86400]",
                                   options.ready_timeout_s));
  }
  if (options.live && options.web) {
    if (auto hp = core::parseHostPort(options.web_listen); !hp) {
      return hp.error().context("--web-listen");
    }
  }
  return {};
}

core::Status checkScriptViewers(const v1::WallFile& wall, int viewers, const std::string& script) {
  const uint32_t allowed = std::max<uint32_t>(wall.max_viewers(), 1);
  if (viewers > 0 && static_cast<uint32_t>(viewers) > allowed) {
    return core::Error(
        fmt::format("gaze script {} has {} viewers; the wall's max_viewers is {} (wall file field "
                    "max_viewers)",
                    script, viewers, allowed));
  }
  return {};
}

core::Status checkDataset(const v1::WallFile& wall, const std::filesystem::path& dataset_dir,
                          wall::ViewMode mode) {
  auto manifest = dataset::loadManifest(dataset_dir.string());
  if (!manifest) return manifest.error();
  for (const auto& r : wall.renderers()) {
    dataset::PartitionRefusal why{};
    auto chosen =
        dataset::choosePartition(*manifest, dataset_dir.string(), wall, r.id(), mode, &why);
    if (!chosen) return withPrepNodeHint(chosen.error(), why);
  }
  // Several viewers: every renderer loads every level's partitions.
  if (mode == wall::ViewMode::kFoveated && wall.max_viewers() > 1) {
    if (auto every = dataset::chooseEveryLevel(*manifest, dataset_dir.string(), wall); !every) {
      return every.error();
    }
  }
  return {};
}

}  // namespace metawall::launch

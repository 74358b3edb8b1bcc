// What metawall-launch checks before any daemon starts (launcher.h "Order"), so that a run that
// cannot work stops at once with the first problem and its message, never with a daemon that
// fails, restarts and fails again: the run's options, and the data set against the wall (the
// renderers' own check, libs/dataset, for every renderer of the wall). The wall file
// and the gaze script are read by their own loaders (wall_file.h, handheld script.h).
//
// Threads: any; each function reads at most the data set's manifest.
#pragma once

#include <filesystem>
#include <string>

#include "metawall/core/result.h"
#include "metawall/launch/launcher.h"
#include "metawall/v1/wall.pb.h"
#include "metawall/wall/frame_view.h"

namespace metawall::launch {

// Pure: the options a run's outputs and phases depend on, each error naming its flag: --fps must
// be in [1, 1000] (wall.mp4's rate, scanout::MovieWriter's range), --ready-timeout a finite
// number of seconds in (0, 86400], and a live run's --web-listen HOST:PORT.
core::Status checkRunOptions(const LaunchOptions& options);

// Pure: a gaze script of `viewers` viewers (handheld scriptViewers: its viewer column) against
// the wall's max_viewers (0 reads as 1), each viewer a handheld of the run: "gaze script
// /s/three.csv has 3 viewers; the wall's max_viewers is 1 (wall file field max_viewers)".
// `script` names the file in the message.
core::Status checkScriptViewers(const v1::WallFile& wall, int viewers, const std::string& script);

// Reads `dataset_dir`/manifest.textproto and checks it as every renderer of `wall` will before it
// says READY=1 (dataset::loadManifest and dataset::choosePartition, one call per renderer id): a
// manifest of another format, a data set made for another wall ("data set made for wall 'x'
// (fingerprint ...), this is wall 'y' (...); run metawall-prep for this wall"), levels other than
// the wall's, no layout for `mode`, a renderer without its partition; with several viewers
// (max_viewers above 1, foveated) what dataset::chooseEveryLevel refuses, a node's data set
// among it. Errors are renderd's own, naming the manifest. The partition files themselves are
// opened by their renderers.
core::Status checkDataset(const v1::WallFile& wall, const std::filesystem::path& dataset_dir,
                          wall::ViewMode mode);

}  // namespace metawall::launch

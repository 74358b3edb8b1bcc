// The products of a launcher run (launcher.h "Output"), made after its daemons stopped from what
// the compositors presented: stats.json (stats_merge.h) and its picture frames.png, then the
// stitched wall frames wall/frame_NNNNN.png and the movie wall.mp4 from the tiles under tiles/.
// Problems are said on stderr; what was written on stdout. The run's other outputs (the wall
// copy, stream.key, logs/, stats/) are made before and while its daemons run (launcher.h).
//
// Threads: the caller's (the launcher's main thread, after the loop ended); each function runs
// to its end.
#pragma once

#include <cstddef>
#include <cstdint>
#include <filesystem>
#include <map>
#include <string>
#include <vector>

#include "metawall/launch/stats_merge.h"
#include "metawall/v1/wall.pb.h"
#include "metawall/wall/frame_view.h"
#include "metawall/wall/geometry.h"

namespace metawall::launch {

// Every compositor's stats lines (`stats_files`: compositor id -> its files, one per start, in
// start order) merged for a run of `wall` in `mode` ("foveated" or "fullres"), its frames judged
// against a handheld path that ends on frame `script_frames` (StatsMergeOptions; 0: unknown),
// or, for a real-time run, against the trace played from `trace_start_us` (not frame-locked);
// `frame_locked` false (a live run) judges no frame against a path.
MergedStats mergeRunStats(const v1::WallFile& wall, const wall::WallGeometry& geometry,
                          wall::ViewMode mode,
                          const std::map<uint32_t, std::vector<std::filesystem::path>>& stats_files,
                          uint64_t script_frames = 0,
                          const std::vector<StatsMergeOptions::TraceRow>& trace = {},
                          uint64_t trace_start_us = 0, bool frame_locked = true);

// Writes out_dir/stats.json from `merged` through a temporary file and a rename. False, after
// saying so on stderr, when it cannot be written.
bool writeStatsJson(const std::filesystem::path& out_dir, const MergedStats& merged);

// out_dir/frames.png from out_dir/stats.json by tools/launch/plot_frames.py: the copy next to
// this program, else the source tree's. A picture of the run, not part of its result: without
// python3 or matplotlib the run goes on with a warning on stderr (the script's words in
// logs/plot_frames.log). A previous run's picture is removed first.
void plotFrames(const std::filesystem::path& out_dir);

// Stitches out_dir/wall/frame_NNNNN.png for each of `frames` from the tiles, then (with `movie`)
// encodes the stitched ones as out_dir/wall.mp4 at `fps`, and says on stdout what was written.
// False when fewer than `expected_frames` were stitched or the movie failed (said on stderr).
bool writeWallFramesAndMovie(const std::filesystem::path& out_dir,
                             const wall::WallGeometry& geometry,
                             const std::vector<uint64_t>& frames, uint64_t expected_frames,
                             bool movie, int fps);

// Pure: the numbers of the frames in `merged` (mergeStats' json: "frames", each with "number"
// and "compositors") that all `compositors` compositors reported, ascending: what an interrupted
// run finished (a frame still under way when it stopped lacks some compositor's tiles).
std::vector<uint64_t> framesEveryCompositorReported(const nlohmann::json& merged,
                                                    size_t compositors);

// The summary of out_dir/stats.json (summaryLine, then stagesLine on a line of its own where it
// has stages), or "" when it has none.
std::string runSummary(const std::filesystem::path& out_dir);

// The lines of a text file; none when it cannot be read.
std::vector<std::string> readLines(const std::filesystem::path& path);

}  // namespace metawall::launch

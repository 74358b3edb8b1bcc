// Support for the whole-stack tests: the paper's 3x3 wall at a reduced tile
// size with a small data set made by metawall-prep, a metawall-launch run in the background that
// a test can watch (the compositors' stats lines as they appear), find the daemons of and
// interrupt, its stream key and an authenticated query client to its stated, and the products of
// a run (stats.json, stitched frames).
#pragma once

#include <sys/types.h>

#include <chrono>
#include <filesystem>
#include <functional>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "compositord_harness.h"
#include "metawall/core/result.h"
#include "metawall/pixels/image_compare.h"
#include "metawall/scanout/png_io.h"
#include "metawall/state/query_client.h"
#include "metawall/v1/frame_stats.pb.h"
#include "metawall/v1/wall.pb.h"
#include "metawall/wall/geometry.h"
#include "temp_dir.h"

namespace metawall::testing {

// deploy/walls/paper-3x3.textproto with tiles of `tile_w` x `tile_h` (every other field as the
// paper's wall: 10 renderers 7/2/1 over three levels, 9 compositors, border band 4).
std::string paperWallText(int tile_w, int tile_h);

// A frame-locked gaze script (docs/ARCHITECTURE.md CSV): one row per entry of `rows`, each
// {gaze_x, gaze_y, x_axis_x, x_axis_y, y_axis_x, y_axis_y, z_axis_x, z_axis_y, zoom}.
std::string gazeScriptText(const std::vector<std::vector<double>>& rows);

// The wall file and data set of a test suite, made once: paper-3x3 at 128 x 96 (a 384 x 288
// wall) and a synthetic skeleton of `triangles` triangles. `extra_wall_text` is appended to the
// wall file (e.g. "max_viewers: 3"); with `renderers` below 10 only renderers 0..renderers-1 stay.
struct StackData {
  std::unique_ptr<TempDir> dir;
  std::filesystem::path wall;     // the wall file
  std::filesystem::path dataset;  // metawall-prep's output
  v1::WallFile wall_file;
  wall::WallGeometry geometry;
  std::string error;  // non-empty when making it failed
};
StackData makeStackData(int tile_w, int tile_h, int triangles,
                        const std::string& extra_wall_text = "", int renderers = 10);

// True when every program of the stack is built.
bool haveStackBinaries();

// Polls `done` every 50 ms until it holds or `timeout` passes; returns its last value.
bool waitUntil(const std::function<bool()>& done, std::chrono::milliseconds timeout);

// The lines of a compositor's stats file, each read with JsonStringToMessage as the launcher
// reads them (frame_stats.proto in the JSON mapping); a cut last line is skipped.
std::vector<v1::FrameStats> readJsonLines(const std::filesystem::path& path);

// metawall-launch running in the background on `out`, killed (with its daemons, which die with
// it through PR_SET_PDEATHSIG) if the test ends without stopping it.
class LaunchRun {
 public:
  LaunchRun(const StackData& data, const std::filesystem::path& out,
            std::vector<std::string> extra_args);
  ~LaunchRun();

  const std::filesystem::path& out() const { return out_; }
  // Master compositor 0's stats lines so far, every start of it.
  std::vector<v1::FrameStats> masterLines() const;
  // Stats lines of compositor `id`, every start, in order.
  std::vector<v1::FrameStats> compositorLines(uint32_t id) const;
  // Highest frame the master presented so far (0: none).
  uint64_t masterFrames() const;
  // Waits until the master presented at least `frames` frames.
  bool waitForFrames(uint64_t frames, std::chrono::milliseconds timeout) const;
  // The pid of the running daemon whose program is `program` ("metawall-renderd") and whose
  // --id is `id` (any id when < 0), of this run (its argv names this run's wall copy); nullopt
  // when none runs.
  std::optional<pid_t> daemonPid(const std::string& program, int id = -1) const;
  // The wall copy's address of stated's query endpoint / UDP ingest.
  std::string statedQuery() const;
  std::string statedUdp() const;
  // The run's stream key (out/stream.key, which the launcher writes before any daemon starts).
  std::filesystem::path streamKeyPath() const { return out_ / "stream.key"; }
  // A client of this run's stated, proven as {TOOL, 0} with the run's key (stated refuses every
  // query of a stream that has not proven it).
  core::Result<state::QueryClient> queryStated(int timeout_ms) const;

  // SIGINT (as Ctrl-C), then waits; the launcher's exit code (nullopt: it did not exit).
  std::optional<int> interrupt(std::chrono::milliseconds timeout);
  // Waits for the run to end by itself.
  std::optional<int> wait(std::chrono::milliseconds timeout);
  std::string log() const { return process_->log(); }

 private:
  std::filesystem::path out_;
  std::unique_ptr<DaemonProcess> process_;
};

// The same frame-locked `script` run twice through metawall-launch, foveated into `fov_out` and
// --mode fullres into `full_out`, both with --lod `lod` and a 20 s compositing deadline (no frame
// is left degraded for want of time). Fails the test (fatally: wrap the call in
// ASSERT_NO_FATAL_FAILURE) when either run does not end with 0 within 180 s.
void runFoveatedAndFullres(const StackData& data, const std::string& script, const std::string& lod,
                           const std::filesystem::path& fov_out,
                           const std::filesystem::path& full_out);

// stats.json of a finished (or interrupted) run.
nlohmann::json readStatsJson(const std::filesystem::path& out);

// The stitched wall frame N of a run (stitched from its tiles first when the launcher was
// interrupted before stitching).
std::optional<scanout::Image> wallFrame(const std::filesystem::path& out,
                                        const wall::WallGeometry& geometry, uint64_t frame);

// A viewport of stats.json as a rectangle.
wall::Rect viewportRect(const nlohmann::json& viewport);

// A stitched frame as image_compare sees it.
pixels::RgbaView viewOf(const scanout::Image& img);

// `r` shrunk by `by` on its inner sides: those not on an edge of the plane. Along the wall's edge
// a level has no seam band (render::ViewRequest::wall_px), so a fovea's interior reaches it.
wall::Rect lessInnerBand(const wall::Rect& r, int by, const wall::WallGeometry& g);

}  // namespace metawall::testing

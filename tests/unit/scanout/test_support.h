// Helpers of the scanout tests: scratch directories, test patterns, small walls, and running
// programs (ffprobe, Xvfb) as real processes.
#pragma once

#include <cstdint>
#include <filesystem>
#include <optional>
#include <string>
#include <vector>

#include "metawall/pixels/image.h"
#include "metawall/wall/geometry.h"
#include "temp_dir.h"

namespace metawall::scanout::test {

using ScratchDir = metawall::testing::TempDir;

// The names of the files in `dir` (not recursive), sorted.
std::vector<std::string> listDir(const std::filesystem::path& dir);

// A distinct colour for every (column, row, x, y, frame), alpha 200 (not opaque: sinks that
// show pixels must not depend on alpha).
uint32_t patternColour(int column, int row, int x, int y, uint64_t frame);
// A tile filled with patternColour.
pixels::TileBuffer patternTile(int width, int height, int column, int row, uint64_t frame);
// A tile of one colour.
pixels::TileBuffer solidTile(int width, int height, uint32_t rgba);

// A valid wall of columns × rows tiles of tile_w × tile_h with the given bezels.
wall::WallGeometry makeWall(int columns, int rows, int tile_w, int tile_h, int bezel_x = 0,
                            int bezel_y = 0);

// The full path of `program` found in PATH, if any.
std::optional<std::filesystem::path> findProgram(const std::string& program);
// Runs argv (no shell) and returns its exit status and stdout.
struct ProcessResult {
  int exit_code = -1;
  std::string out;
};
ProcessResult runProgram(const std::vector<std::string>& argv);

// The directory where tests leave files worth looking at (created on demand).
std::filesystem::path artifactDir();

}  // namespace metawall::scanout::test

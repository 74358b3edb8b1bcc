#include "test_support.h"

#include <spawn.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <cstdlib>
#include <sstream>

#include <fmt/format.h>
#include <gtest/gtest.h>

extern char** environ;

namespace metawall::scanout::test {

std::vector<std::string> listDir(const std::filesystem::path& dir) {
  std::vector<std::string> names;
  std::error_code ec;
  for (const auto& entry : std::filesystem::directory_iterator(dir, ec)) {
    names.push_back(entry.path().filename().string());
  }
  std::sort(names.begin(), names.end());
  return names;
}

uint32_t patternColour(int column, int row, int x, int y, uint64_t frame) {
  return pixels::packRgba(static_cast<uint8_t>(x * 7 + column * 50 + frame * 3),
                          static_cast<uint8_t>(y * 5 + row * 80),
                          static_cast<uint8_t>((x + y) * 3 + frame * 11), 200);
}

pixels::TileBuffer patternTile(int width, int height, int column, int row, uint64_t frame) {
  pixels::TileBuffer tile(width, height);
  for (int y = 0; y < height; ++y) {
    for (int x = 0; x < width; ++x) tile.rgbaRow(y)[x] = patternColour(column, row, x, y, frame);
  }
  return tile;
}

pixels::TileBuffer solidTile(int width, int height, uint32_t rgba) {
  pixels::TileBuffer tile(width, height);
  tile.clear(rgba);
  return tile;
}

wall::WallGeometry makeWall(int columns, int rows, int tile_w, int tile_h, int bezel_x,
                            int bezel_y) {
  wall::WallGeometry g;
  g.columns = columns;
  g.rows = rows;
  g.tile_width_px = tile_w;
  g.tile_height_px = tile_h;
  g.bezel_x_px = bezel_x;
  g.bezel_y_px = bezel_y;
  g.width_m = 2.0;
  g.height_m = 1.0;
  g.viewer_distance_m = 2.0;
  return g;
}

std::optional<std::filesystem::path> findProgram(const std::string& program) {
  const char* path = std::getenv("PATH");
  std::stringstream dirs(path != nullptr ? path : "/usr/local/bin:/usr/bin:/bin");
  std::string dir;
  while (std::getline(dirs, dir, ':')) {
    if (dir.empty()) continue;
    const std::filesystem::path candidate = std::filesystem::path(dir) / program;
    if (::access(candidate.c_str(), X_OK) == 0) return candidate;
  }
  return std::nullopt;
}

ProcessResult runProgram(const std::vector<std::string>& argv) {
  ProcessResult result;
  int out_pipe[2];
  if (::pipe(out_pipe) != 0) return result;
  posix_spawn_file_actions_t actions;
  posix_spawn_file_actions_init(&actions);
  posix_spawn_file_actions_adddup2(&actions, out_pipe[1], STDOUT_FILENO);
  posix_spawn_file_actions_addclose(&actions, out_pipe[0]);
  posix_spawn_file_actions_addclose(&actions, out_pipe[1]);
  std::vector<char*> args;
  for (const std::string& a : argv) args.push_back(const_cast<char*>(a.c_str()));
  args.push_back(nullptr);
  pid_t pid = 0;
  const int spawned = posix_spawnp(&pid, args[0], &actions, nullptr, args.data(), environ);
  posix_spawn_file_actions_destroy(&actions);
  ::close(out_pipe[1]);
  if (spawned != 0) {
    ::close(out_pipe[0]);
    return result;
  }
  char buffer[4096];
  for (;;) {
    const ssize_t n = ::read(out_pipe[0], buffer, sizeof buffer);
    if (n <= 0) break;
    result.out.append(buffer, static_cast<size_t>(n));
  }
  ::close(out_pipe[0]);
  int status = 0;
  ::waitpid(pid, &status, 0);
  result.exit_code = WIFEXITED(status) ? WEXITSTATUS(status) : 128 + WTERMSIG(status);
  return result;
}

std::filesystem::path artifactDir() {
  const std::filesystem::path dir = METAWALL_SCANOUT_ARTIFACT_DIR;
  std::error_code ec;
  std::filesystem::create_directories(dir, ec);
  return dir;
}

}  // namespace metawall::scanout::test

#include "metawall/launch/run_outputs.h"
#include "metawall/core/file_io.h"

#include <fcntl.h>
#include <spawn.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <csignal>
#include <cstdio>
#include <cstring>
#include <fstream>
#include <optional>

#include <fmt/format.h>

#include "metawall/launch/supervisor.h"
#include "metawall/scanout/movie_writer.h"
#include "metawall/scanout/png_io.h"
#include "metawall/scanout/stitched_wall_sink.h"
#include "metawall/wall/wall_file.h"

extern char** environ;

namespace metawall::launch {

namespace fs = std::filesystem;

std::vector<std::string> readLines(const fs::path& path) {
  std::vector<std::string> lines;
  std::ifstream in(path);
  std::string line;
  while (std::getline(in, line)) lines.push_back(line);
  return lines;
}

MergedStats mergeRunStats(const v1::WallFile& wall, const wall::WallGeometry& geometry,
                          wall::ViewMode mode,
                          const std::map<uint32_t, std::vector<fs::path>>& stats_files,
                          uint64_t script_frames,
                          const std::vector<StatsMergeOptions::TraceRow>& trace,
                          uint64_t trace_start_us, bool frame_locked) {
  StatsMergeOptions mo;
  mo.mode = mode;
  mo.script_frames = script_frames;
  mo.frame_locked = frame_locked && trace.empty();
  mo.trace = trace;
  mo.trace_start_us = trace_start_us;
  mo.border_band_px = static_cast<int>(wall.border_band_px());
  mo.geometry = geometry;
  for (uint32_t s : wall::levelScales(wall)) mo.scales.push_back(static_cast<int>(s));
  std::vector<CompositorStats> input;
  for (const auto& c : wall.compositors()) {
    CompositorStats cs;
    cs.compositor = c.id();
    if (const auto it = stats_files.find(c.id()); it != stats_files.end()) {
      for (const auto& f : it->second) {
        auto lines = readLines(f);
        cs.lines.insert(cs.lines.end(), lines.begin(), lines.end());
      }
    }
    input.push_back(std::move(cs));
  }
  return mergeStats(mo, input);
}

bool writeStatsJson(const fs::path& out_dir, const MergedStats& merged) {
  const fs::path stats_path = out_dir / "stats.json";
  if (auto s = core::writeFileAtomic(stats_path, merged.json.dump(1) + "\n"); !s) {
    fmt::print(stderr, "metawall-launch: {}\n", s.error().message());
    return false;
  }
  return true;
}

void plotFrames(const fs::path& out_dir) {
  std::error_code ec;
  // Beside the program in a build tree, in the data directory where it is installed, else the
  // source tree's.
  fs::path script = selfDir() / "plot_frames.py";
  if (!fs::exists(script, ec))
    script = selfDir().parent_path() / METAWALL_INSTALL_REL_DATADIR / "metawall/plot_frames.py";
  if (!fs::exists(script, ec)) script = METAWALL_PLOT_FRAMES_SOURCE;
  const fs::path png = out_dir / "frames.png", log = out_dir / "logs" / "plot_frames.log";
  fs::remove(png, ec);  // a previous run's picture would pass for this one's
  std::vector<std::string> args = {"python3", script.string(), "--out", png.string(),
                                   (out_dir / "stats.json").string()};
  std::vector<char*> argv;
  for (auto& a : args) argv.push_back(a.data());
  argv.push_back(nullptr);
  posix_spawn_file_actions_t files;
  posix_spawn_file_actions_init(&files);
  posix_spawn_file_actions_addopen(&files, 0, "/dev/null", O_RDONLY, 0);
  posix_spawn_file_actions_addopen(&files, 1, log.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
  posix_spawn_file_actions_adddup2(&files, 1, 2);
  posix_spawnattr_t attr;
  posix_spawnattr_init(&attr);
  sigset_t none, sigpipe;
  sigemptyset(&none);
  sigemptyset(&sigpipe);
  sigaddset(&sigpipe, SIGPIPE);  // ignored dispositions survive exec
  posix_spawnattr_setsigmask(&attr, &none);
  posix_spawnattr_setsigdefault(&attr, &sigpipe);
  posix_spawnattr_setflags(&attr, POSIX_SPAWN_SETSIGMASK | POSIX_SPAWN_SETSIGDEF);
  pid_t pid = -1;
  const int rc = ::posix_spawnp(&pid, "python3", &files, &attr, argv.data(), environ);
  posix_spawnattr_destroy(&attr);
  posix_spawn_file_actions_destroy(&files);
  std::string why;
  if (rc != 0) {
    why = fmt::format("cannot run python3: {}", std::strerror(rc));
  } else {
    int status = 0;
    while (::waitpid(pid, &status, 0) < 0 && errno == EINTR) {
    }
    if (!WIFEXITED(status) || WEXITSTATUS(status) != 0) {
      auto lines = readLines(log);
      why = fmt::format("{} {} ({})", script.filename().string(), describeStatus(status),
                        lines.empty() ? log.string() : lines.back());
    }
  }
  if (!why.empty()) fmt::print(stderr, "metawall-launch: warning: no frames.png: {}\n", why);
}

bool writeWallFramesAndMovie(const fs::path& out_dir, const wall::WallGeometry& geometry,
                             const std::vector<uint64_t>& frames, uint64_t expected_frames,
                             bool movie, int fps) {
  bool ok = true;
  size_t stitched = 0, incomplete = 0;
  std::vector<uint64_t> wall_frames;
  for (uint64_t frame : frames) {
    if (auto s = scanout::StitchedWallSink::stitchFromTileDir(out_dir, geometry, frame); !s) {
      if (++incomplete <= 3) {
        fmt::print(stderr, "metawall-launch: frame {} not stitched: {}\n", frame,
                   s.error().message());
      }
      continue;
    }
    ++stitched;
    wall_frames.push_back(frame);
  }
  if (stitched != expected_frames) {
    fmt::print(stderr, "metawall-launch: {} of {} frames stitched\n", stitched, expected_frames);
    ok = false;
  }
  std::string movie_note;
  if (movie && !wall_frames.empty()) {
    const fs::path movie_path = out_dir / "wall.mp4";
    auto writer =
        scanout::MovieWriter::open(movie_path, geometry.widthPx(), geometry.heightPx(), fps);
    core::Status st;
    if (!writer) {
      st = writer.error();
    } else {
      for (uint64_t frame : wall_frames) {
        auto img = scanout::readPng(scanout::wallFramePath(out_dir, frame));
        if (!img) {
          st = img.error();
          break;
        }
        if (auto s = (*writer)->pushFrame(img->rgba, static_cast<size_t>(img->width) * 4,
                                          static_cast<int64_t>(frame - wall_frames.front()));
            !s) {
          st = s;
          break;
        }
      }
      if (st) st = (*writer)->finish();
      if (st) {
        movie_note = fmt::format(", wall.mp4 ({}, {} frames at {} fps)", (*writer)->codecName(),
                                 wall_frames.size(), fps);
      }
    }
    if (!st) {
      fmt::print(stderr, "metawall-launch: wall.mp4: {}\n", st.error().message());
      ok = false;
    }
  }
  fmt::print("metawall-launch: wrote {}: wall/ ({} frames){}, stats.json, tiles/, logs/\n",
             out_dir.string(), stitched, movie_note);
  return ok;
}

std::vector<uint64_t> framesEveryCompositorReported(const nlohmann::json& merged,
                                                    size_t compositors) {
  // A count or a frame number: a whole number >= 0 (JSON has no unsigned type of its own).
  const auto whole = [](const nlohmann::json& f, const char* key) -> std::optional<uint64_t> {
    if (!f.is_object() || !f.contains(key) || !f[key].is_number_integer()) return std::nullopt;
    if (f[key].is_number_unsigned()) return f[key].get<uint64_t>();
    const int64_t v = f[key].get<int64_t>();
    return v >= 0 ? std::optional<uint64_t>(static_cast<uint64_t>(v)) : std::nullopt;
  };
  std::vector<uint64_t> frames;
  if (!merged.contains("frames") || !merged["frames"].is_array()) return frames;
  for (const auto& f : merged["frames"]) {
    const auto number = whole(f, "number"), reported = whole(f, "compositors");
    if (number && reported && *reported >= compositors) frames.push_back(*number);
  }
  std::sort(frames.begin(), frames.end());
  return frames;
}

std::string runSummary(const fs::path& out_dir) {
  std::ifstream in(out_dir / "stats.json");
  auto j = nlohmann::json::parse(in, nullptr, false);
  if (j.is_discarded() || !j.contains("summary")) return {};
  const std::string stages = stagesLine(j["summary"]);
  return summaryLine(j["summary"]) + (stages.empty() ? "" : "\nmetawall-launch: " + stages);
}

}  // namespace metawall::launch

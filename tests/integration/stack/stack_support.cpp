#include "stack_support.h"

#include <dirent.h>
#include <signal.h>
#include <unistd.h>

#include <algorithm>
#include <fstream>
#include <regex>
#include <sstream>
#include <thread>

#include <fmt/format.h>
#include <google/protobuf/util/json_util.h>
#include <gtest/gtest.h>

#include "metawall/auth/stream_key.h"
#include "metawall/scanout/stitched_wall_sink.h"
#include "metawall/wall/from_wall_file.h"
#include "metawall/wall/wall_file.h"
#include "run_program.h"

namespace metawall::testing {

namespace fs = std::filesystem;
using nlohmann::json;

std::string paperWallText(int tile_w, int tile_h) {
  std::ifstream in(std::string(METAWALL_SOURCE_DIR) + "/deploy/walls/paper-3x3.textproto");
  std::stringstream s;
  s << in.rdbuf();
  std::string text = s.str();
  text = std::regex_replace(text, std::regex("tile_width_px: \\d+"),
                            fmt::format("tile_width_px: {}", tile_w));
  text = std::regex_replace(text, std::regex("tile_height_px: \\d+"),
                            fmt::format("tile_height_px: {}", tile_h));
  return text;
}

std::string gazeScriptText(const std::vector<std::vector<double>>& rows) {
  std::string s = "t_s,gaze_x,gaze_y,x_axis_x,x_axis_y,y_axis_x,y_axis_y,z_axis_x,z_axis_y,zoom\n";
  for (size_t i = 0; i < rows.size(); ++i) {
    s += fmt::format("{:.3f}", 0.05 * static_cast<double>(i));
    for (double v : rows[i]) s += fmt::format(",{}", v);
    s += "\n";
  }
  return s;
}

StackData makeStackData(int tile_w, int tile_h, int triangles, const std::string& extra_wall_text,
                        int renderers) {
  StackData d;
  d.dir = std::make_unique<TempDir>();
  std::string text = paperWallText(tile_w, tile_h);
  for (int id = renderers; id < 10; ++id) {
    text =
        std::regex_replace(text, std::regex(fmt::format("renderers \\{{ id: {} [^\n]*\n", id)), "");
  }
  d.wall = writeFile(d.dir->file("paper-small.textproto"), text + extra_wall_text);
  d.dataset = d.dir->path() / "data";
  auto wall = wall::loadWallFile(d.wall.string());
  if (!wall) {
    d.error = wall.error().message();
    return d;
  }
  d.wall_file = *wall;
  d.geometry = wall::geometryOf(d.wall_file);
  auto r =
      runProgram({binPath("metawall-prep"), "--wall", d.wall.string(), "--out", d.dataset.string(),
                  "--synthetic", "skeleton", "--triangles", std::to_string(triangles), "--quiet"},
                 120);
  if (r.exit_code != 0) d.error = "metawall-prep failed: " + r.out + r.err;
  return d;
}

bool haveStackBinaries() {
  for (const char* b : {"metawall-launch", "metawall-stated", "metawall-renderd",
                        "metawall-compositord", "metawall-handheld", "metawall-prep"}) {
    if (!fs::exists(binPath(b))) return false;
  }
  return true;
}

bool waitUntil(const std::function<bool()>& done, std::chrono::milliseconds timeout) {
  const auto deadline = std::chrono::steady_clock::now() + timeout;
  while (true) {
    if (done()) return true;
    if (std::chrono::steady_clock::now() >= deadline) return done();
    std::this_thread::sleep_for(std::chrono::milliseconds(50));
  }
}

std::vector<v1::FrameStats> readJsonLines(const fs::path& path) {
  std::vector<v1::FrameStats> out;
  std::ifstream in(path);
  std::string line;
  while (std::getline(in, line)) {
    v1::FrameStats m;
    if (google::protobuf::util::JsonStringToMessage(line, &m).ok()) out.push_back(std::move(m));
  }
  return out;
}

LaunchRun::LaunchRun(const StackData& data, const fs::path& out,
                     std::vector<std::string> extra_args)
    : out_(out) {
  std::vector<std::string> argv = {binPath("metawall-launch"),
                                   "--wall",
                                   data.wall.string(),
                                   "--dataset",
                                   data.dataset.string(),
                                   "--out",
                                   out.string(),
                                   "--no-progress",
                                   "--no-movie",
                                   "--ready-timeout",
                                   "120"};
  argv.insert(argv.end(), extra_args.begin(), extra_args.end());
  fs::create_directories(out.parent_path());
  process_ = std::make_unique<DaemonProcess>(
      argv, out.parent_path() / (out.filename().string() + "-launch.log"));
}

LaunchRun::~LaunchRun() {
  if (process_->running()) process_->stop(SIGINT, std::chrono::seconds(30));
}

std::vector<v1::FrameStats> LaunchRun::compositorLines(uint32_t id) const {
  std::vector<v1::FrameStats> all;
  std::vector<fs::path> files;
  const fs::path first = out_ / "stats" / fmt::format("compositor-{}.jsonl", id);
  if (fs::exists(first)) files.push_back(first);
  for (int k = 1; k < 16; ++k) {
    const fs::path p = out_ / "stats" / fmt::format("compositor-{}.restart{}.jsonl", id, k);
    if (fs::exists(p)) files.push_back(p);
  }
  for (const auto& f : files) {
    auto lines = readJsonLines(f);
    all.insert(all.end(), lines.begin(), lines.end());
  }
  return all;
}

std::vector<v1::FrameStats> LaunchRun::masterLines() const {
  return compositorLines(0);
}

uint64_t LaunchRun::masterFrames() const {
  uint64_t n = 0;
  for (const auto& l : masterLines()) n = std::max<uint64_t>(n, l.frame());
  return n;
}

bool LaunchRun::waitForFrames(uint64_t frames, std::chrono::milliseconds timeout) const {
  return waitUntil([&] { return masterFrames() >= frames; }, timeout);
}

std::optional<pid_t> LaunchRun::daemonPid(const std::string& program, int id) const {
  const std::string wall_copy = fs::absolute(out_ / "wall.textproto").string();
  DIR* proc = ::opendir("/proc");
  if (proc == nullptr) return std::nullopt;
  std::optional<pid_t> found;
  while (dirent* e = ::readdir(proc)) {
    const std::string name = e->d_name;
    if (name.find_first_not_of("0123456789") != std::string::npos) continue;
    std::ifstream in("/proc/" + name + "/cmdline", std::ios::binary);
    std::vector<std::string> args;
    std::string arg;
    while (std::getline(in, arg, '\0')) args.push_back(arg);
    if (args.empty() || fs::path(args[0]).filename() != program) continue;
    if (std::find(args.begin(), args.end(), wall_copy) == args.end()) continue;
    if (id >= 0) {
      auto it = std::find(args.begin(), args.end(), "--id");
      if (it == args.end() || std::next(it) == args.end() || *std::next(it) != std::to_string(id)) {
        continue;
      }
    }
    // A zombie (killed, not yet reaped) does not count as running.
    std::ifstream stat("/proc/" + name + "/stat");
    std::string line;
    std::getline(stat, line);
    const auto close = line.rfind(')');
    if (close != std::string::npos && close + 2 < line.size() && line[close + 2] == 'Z') continue;
    found = static_cast<pid_t>(std::stol(name));
    break;
  }
  ::closedir(proc);
  return found;
}

std::string LaunchRun::statedQuery() const {
  auto wall = wall::loadWallFile((out_ / "wall.textproto").string());
  return wall ? wall->stated().query() : std::string();
}

std::string LaunchRun::statedUdp() const {
  auto wall = wall::loadWallFile((out_ / "wall.textproto").string());
  return wall ? wall->stated().udp() : std::string();
}

core::Result<state::QueryClient> LaunchRun::queryStated(int timeout_ms) const {
  auto key = auth::loadStreamKey(streamKeyPath());
  if (!key) return key.error();
  auto wall = wall::loadWallFile((out_ / "wall.textproto").string());
  if (!wall) return wall.error();
  return state::QueryClient::connect(
      wall->stated().query(), timeout_ms,
      state::QueryAuth{&*key, {v1::Hello::TOOL, 0}, wall::wallFingerprint(*wall)});
}

std::optional<int> LaunchRun::interrupt(std::chrono::milliseconds timeout) {
  return process_->stop(SIGINT, timeout);
}

std::optional<int> LaunchRun::wait(std::chrono::milliseconds timeout) {
  return process_->wait(timeout);
}

json readStatsJson(const fs::path& out) {
  std::ifstream in(out / "stats.json");
  return json::parse(in, nullptr, false);
}

std::optional<scanout::Image> wallFrame(const fs::path& out, const wall::WallGeometry& geometry,
                                        uint64_t frame) {
  const fs::path path = scanout::wallFramePath(out, frame);
  if (!fs::exists(path)) {
    if (!scanout::StitchedWallSink::stitchFromTileDir(out, geometry, frame)) return std::nullopt;
  }
  auto img = scanout::readPng(path);
  if (!img) return std::nullopt;
  return std::move(*img);
}

wall::Rect viewportRect(const json& v) {
  return {v.value("x", 0), v.value("y", 0), v.value("width", 0), v.value("height", 0)};
}

pixels::RgbaView viewOf(const scanout::Image& img) {
  return {img.width, img.height, img.rgba};
}

wall::Rect lessInnerBand(const wall::Rect& r, int by, const wall::WallGeometry& g) {
  const int x0 = r.x <= 0 ? r.x : r.x + by;
  const int y0 = r.y <= 0 ? r.y : r.y + by;
  const int x1 = r.right() >= g.widthPx() ? r.right() : r.right() - by;
  const int y1 = r.bottom() >= g.heightPx() ? r.bottom() : r.bottom() - by;
  return {x0, y0, x1 - x0, y1 - y0};
}

void runFoveatedAndFullres(const StackData& data, const std::string& script, const std::string& lod,
                           const fs::path& fov_out, const fs::path& full_out) {
  for (const auto& [out, mode] : {std::pair{fov_out, "foveated"}, std::pair{full_out, "fullres"}}) {
    LaunchRun run(data, out,
                  {"--gaze", script, "--mode", mode, "--deadline-ms", "20000", "--lod", lod});
    const auto code = run.wait(std::chrono::seconds(180));
    ASSERT_TRUE(code.has_value()) << mode << " run did not finish in 180 s:\n" << run.log();
    ASSERT_EQ(*code, 0) << mode << ":\n" << run.log();
  }
}

}  // namespace metawall::testing

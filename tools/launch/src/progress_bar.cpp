#include "metawall/launch/progress_bar.h"

#include <algorithm>
#include <fstream>

#include <fmt/format.h>

namespace metawall::launch {
namespace {

size_t countLines(const std::filesystem::path& path) {
  std::ifstream in(path, std::ios::binary);
  size_t n = 0;
  char buf[65536];
  while (in.read(buf, sizeof(buf)) || in.gcount() > 0) {
    n += static_cast<size_t>(std::count(buf, buf + in.gcount(), '\n'));
    if (!in) break;
  }
  return n;
}

}  // namespace

std::string ProgressBar::update(size_t done, uint64_t total, double seconds, bool final) {
  done = std::min<size_t>(done, total);
  const double fps = seconds > 0 ? static_cast<double>(done) / seconds : 0;
  std::string text;
  if (tty_) {
    if (done == last_done_ && done != 0 && !final) return text;
    constexpr int kWidth = 40;
    const int fill = static_cast<int>(kWidth * done / std::max<uint64_t>(total, 1));
    text = fmt::format("\r  frames [{}{}] {}/{}  {:.1f} fps ", std::string(fill, '#'),
                       std::string(kWidth - fill, '.'), done, total, fps);
  } else {
    const int decile = static_cast<int>(10 * done / std::max<uint64_t>(total, 1));
    if (decile != last_decile_) {
      text = fmt::format("  frames {}/{} ({:.1f} fps)\n", done, total, fps);
      last_decile_ = decile;
    }
  }
  last_done_ = done;
  return text;
}

size_t framesPresented(const std::vector<std::filesystem::path>& stats_files) {
  size_t done = 0;
  for (const auto& f : stats_files) done = std::max(done, countLines(f));
  return done;
}

}  // namespace metawall::launch

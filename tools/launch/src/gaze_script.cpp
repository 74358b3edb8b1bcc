#include "metawall/launch/gaze_script.h"

#include <fstream>
#include <string>

#include <fmt/format.h>

namespace metawall::launch {

core::Result<uint64_t> scriptRows(const std::filesystem::path& path) {
  std::ifstream in(path);
  if (!in) return core::Error(fmt::format("{}: cannot open the gaze script", path.string()));
  std::string line;
  uint64_t rows = 0;
  bool header = true;
  while (std::getline(in, line)) {
    if (line.find_first_not_of(" \t\r") == std::string::npos || line[0] == '#') continue;
    if (header) {
      header = false;
      if (line.find("gaze_x") == std::string::npos) {
        return core::Error(fmt::format("{}: the first line must be the CSV header (t_s,gaze_x,...)",
                                       path.string()));
      }
      continue;
    }
    ++rows;
  }
  if (rows == 0) return core::Error(fmt::format("{}: the gaze script has no rows", path.string()));
  return rows;
}

}  // namespace metawall::launch

#include "system_memory.h"

#include <fstream>
#include <sstream>

#include "metawall/mesh/memory_estimate.h"

namespace metawall::prep {

std::optional<uint64_t> memAvailableBytes() {
  std::ifstream in("/proc/meminfo");
  if (!in) return std::nullopt;
  std::ostringstream text;
  text << in.rdbuf();
  return mesh::parseMemAvailable(text.str());
}

}  // namespace metawall::prep

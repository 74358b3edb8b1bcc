// The memory the system can still give a new job, for the checks of mesh/memory_estimate.h.
#pragma once

#include <cstdint>
#include <optional>

namespace metawall::prep {

// MemAvailable of /proc/meminfo now, in bytes; nullopt when it cannot be read (no check then).
std::optional<uint64_t> memAvailableBytes();

}  // namespace metawall::prep

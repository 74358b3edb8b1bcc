// A launcher run's frame-locked gaze script (docs/ARCHITECTURE.md "Interfaces that stay stable":
// CSV with the header t_s,gaze_x,gaze_y,..., row i drives frame i + 1): how many frames it
// drives. The handheld reads the rows themselves.
#pragma once

#include <cstdint>
#include <filesystem>

#include "metawall/core/result.h"

namespace metawall::launch {

// The rows of the script at `path`: the lines after the header that are neither blank nor
// comments ('#' first). Errors name the file: it cannot be opened, its first line is not the
// CSV header (it must name gaze_x), or it has no rows.
core::Result<uint64_t> scriptRows(const std::filesystem::path& path);

}  // namespace metawall::launch

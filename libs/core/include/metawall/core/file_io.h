// Writing a whole file so that a reader never sees part of it: the bytes go to a temporary name
// beside it, which is then renamed onto it (rename(2) replaces a file atomically).
#pragma once

#include <filesystem>
#include <string_view>

#include "metawall/core/result.h"

namespace metawall::core {

enum class FileSync {
  kNone,   // the guarantee holds against readers and crashes of this process, not power loss
  kFsync,  // also fsync the file before the rename and its directory after it
};

// Writes `bytes` to `path.tmp-PID` (PID of this process), then renames that onto `path`. So
// `path` either does not exist, holds its old content, or holds all of `bytes`. The parent
// directory must exist. On failure the temporary file is removed and the Error names the file and
// says why (strerror), e.g. "out/ports.tmp-42: cannot create: No such file or directory",
// "out/ports: cannot rename out/ports.tmp-42 onto it: Permission denied".
//
// Threads: reentrant; two writers of the same path in one process at once are a bug (their
// temporary files would collide).
Status writeFileAtomic(const std::filesystem::path& path, std::string_view bytes,
                       FileSync sync = FileSync::kNone);

}  // namespace metawall::core

#include "metawall/core/file_io.h"

#include <fcntl.h>
#include <unistd.h>

#include <cerrno>
#include <cstring>

#include <fmt/format.h>

namespace metawall::core {
namespace {

// Writes all of `bytes`, going on after short writes and signals.
bool writeAll(int fd, std::string_view bytes) {
  while (!bytes.empty()) {
    const ssize_t n = ::write(fd, bytes.data(), bytes.size());
    if (n < 0) {
      if (errno == EINTR) continue;
      return false;
    }
    bytes.remove_prefix(static_cast<size_t>(n));
  }
  return true;
}

}  // namespace

Status writeFileAtomic(const std::filesystem::path& path, std::string_view bytes, FileSync sync) {
  const std::string target = path.string();
  const std::string tmp = fmt::format("{}.tmp-{}", target, ::getpid());
  const int fd = ::open(tmp.c_str(), O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC, 0666);
  if (fd < 0) return Error(fmt::format("{}: cannot create: {}", tmp, std::strerror(errno)));

  const char* failed = nullptr;  // what went wrong, with errno saying why
  if (!writeAll(fd, bytes)) {
    failed = "cannot write";
  } else if (sync == FileSync::kFsync && ::fsync(fd) != 0) {
    failed = "cannot fsync";
  }
  int err = errno;
  // close() reports write-back errors of some file systems (NFS): a failed close is a failed
  // write.
  if (::close(fd) != 0 && failed == nullptr) {
    failed = "cannot write";
    err = errno;
  }
  if (failed != nullptr) {
    ::unlink(tmp.c_str());
    return Error(fmt::format("{}: {}: {}", tmp, failed, std::strerror(err)));
  }
  if (::rename(tmp.c_str(), target.c_str()) != 0) {
    err = errno;
    ::unlink(tmp.c_str());
    return Error(fmt::format("{}: cannot rename {} onto it: {}", target, tmp, std::strerror(err)));
  }
  if (sync == FileSync::kFsync) {
    // The rename is durable once the directory that holds the name is.
    std::filesystem::path dir = path.parent_path();
    if (dir.empty()) dir = ".";
    const int dfd = ::open(dir.c_str(), O_RDONLY | O_DIRECTORY | O_CLOEXEC);
    if (dfd < 0 || ::fsync(dfd) != 0) {
      err = errno;
      if (dfd >= 0) ::close(dfd);
      return Error(fmt::format("{}: cannot fsync: {}", dir.string(), std::strerror(err)));
    }
    ::close(dfd);
  }
  return {};
}

}  // namespace metawall::core

#include "metawall/auth/stream_key.h"

#include <openssl/rand.h>
#include <sys/stat.h>

#include <cstdlib>
#include <fstream>
#include <sstream>
#include <vector>

#include <fmt/format.h>

#include "metawall/core/file_io.h"
#include "metawall/core/text.h"

namespace metawall::auth {
namespace {

std::string toHex(std::span<const uint8_t> bytes) {
  std::string out;
  out.reserve(bytes.size() * 2 + 1);
  for (uint8_t b : bytes) out += fmt::format("{:02x}", b);
  return out;
}

}  // namespace

core::Result<StreamKey> loadStreamKey(const std::filesystem::path& path) {
  const std::string name = path.string();
  struct stat st {};
  if (::stat(name.c_str(), &st) != 0) {
    return core::Error(
        fmt::format("{}: cannot read the stream key: {}", name, std::strerror(errno)));
  }
  if ((st.st_mode & 077) != 0) {
    return core::Error(
        fmt::format("{}: mode {:04o} lets others read it; chmod 600 it", name, st.st_mode & 07777));
  }
  std::ifstream in(path, std::ios::binary);
  std::stringstream text;
  text << in.rdbuf();
  if (!in) {
    return core::Error(fmt::format("{}: cannot read the stream key", name));
  }
  const std::string_view hex = core::trim(text.view(), " \t\r\n");
  if (hex.size() != 2 * kStreamKeyBytes) {
    return core::Error(
        fmt::format("{}: expected {} hex digits, got {}", name, 2 * kStreamKeyBytes, hex.size()));
  }
  std::vector<uint8_t> key;
  if (const size_t bad = core::appendHexBytes(hex, key); bad != std::string::npos) {
    return core::Error(fmt::format("{}: not hex at digit {}", name, bad + 1));
  }
  return StreamKey(key);
}

std::optional<std::filesystem::path> resolveStreamKeyPath(const std::string& flag) {
  if (!flag.empty()) return std::filesystem::path(flag);
  if (const char* dir = std::getenv("CREDENTIALS_DIRECTORY"); dir != nullptr && *dir != '\0') {
    std::filesystem::path credential = std::filesystem::path(dir) / kStreamKeyCredential;
    std::error_code ec;
    if (std::filesystem::exists(credential, ec)) return credential;
  }
  return std::nullopt;
}

core::Result<StreamKey> loadRequiredStreamKey(const std::string& flag, std::string_view program,
                                              std::string_view program_option) {
  const auto path = resolveStreamKeyPath(flag);
  if (!path) {
    return core::Error(
        fmt::format("{} needs the wall's stream key: give {}, or run it under systemd with "
                    "LoadCredential={}:FILE (metawall-ctl stream-key FILE writes a new one)",
                    program, program_option, kStreamKeyCredential));
  }
  return loadStreamKey(*path);
}

core::Result<StreamKey> writeNewStreamKey(const std::filesystem::path& path) {
  std::array<uint8_t, kStreamKeyBytes> key{};
  if (RAND_bytes(key.data(), static_cast<int>(key.size())) != 1) {
    return core::Error("OpenSSL's RAND_bytes failed: no stream key was made");
  }
  // The temporary file is created under this umask, so the key is never readable by others.
  const mode_t old_mask = ::umask(077);
  const auto written = core::writeFileAtomic(path, toHex(key) + "\n", core::FileSync::kFsync);
  ::umask(old_mask);
  if (!written) return written.error();
  return StreamKey(key);
}

std::array<uint8_t, 32> randomNonce() {
  std::array<uint8_t, 32> nonce{};
  // RAND_bytes fails only when the kernel's source cannot seed OpenSSL, where nothing that
  // follows could be trusted either.
  if (RAND_bytes(nonce.data(), static_cast<int>(nonce.size())) != 1) std::abort();
  return nonce;
}

}  // namespace metawall::auth

// The port file every daemon writes with --port-file once its sockets are bound, so that tests,
// scripts and the launcher can run daemons on ports the kernel picked (port 0) and still find
// them (docs/ARCHITECTURE.md "Style"). One format for every daemon: one `key=value` per line, in
// the order written; a key may repeat (stated lists one `query=` per query address).
//
//   metawall-compositord   listen=PORT     metrics=PORT
//   metawall-renderd       metrics=PORT
//   metawall-stated        udp=HOST:PORT   query=tcp:HOST:PORT|unix:PATH ...   metrics=HOST:PORT
//
// A metrics port of 0 means the daemon serves no /metrics. The file is written to a temporary
// name and renamed, so a reader never sees half of it.
#pragma once

#include <filesystem>
#include <optional>
#include <string>
#include <string_view>
#include <utility>
#include <vector>

#include "metawall/core/result.h"

namespace metawall::daemon {

class PortFile {
 public:
  // Appends one line. A key is a non-empty word of [a-z0-9_]; a value has no newline.
  void add(std::string key, std::string value);

  // The first value of `key`, or nullopt.
  std::optional<std::string> get(std::string_view key) const;
  // Every value of `key`, in file order.
  std::vector<std::string> all(std::string_view key) const;
  // The first value of `key` read as a port number (1..65535, or 0), or nullopt.
  std::optional<uint16_t> port(std::string_view key) const;

  const std::vector<std::pair<std::string, std::string>>& entries() const { return entries_; }

  std::string text() const;
  // Writes text() to `path` atomically. Errors name the path and the system's reason.
  core::Status write(const std::filesystem::path& path) const;
  // Parses `text`; a line without '=' or with an empty key is an error naming its line.
  static core::Result<PortFile> parse(std::string_view text);
  // Reads and parses `path`. A missing file is an error (callers that wait for a daemon poll).
  static core::Result<PortFile> read(const std::filesystem::path& path);

 private:
  std::vector<std::pair<std::string, std::string>> entries_;
};

}  // namespace metawall::daemon

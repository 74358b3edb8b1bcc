#include "metawall/daemon/port_file.h"

#include <charconv>
#include <fstream>
#include <sstream>

#include <fmt/format.h>

#include "metawall/core/file_io.h"

namespace metawall::daemon {

void PortFile::add(std::string key, std::string value) {
  entries_.emplace_back(std::move(key), std::move(value));
}

std::optional<std::string> PortFile::get(std::string_view key) const {
  for (const auto& [k, v] : entries_) {
    if (k == key) return v;
  }
  return std::nullopt;
}

std::vector<std::string> PortFile::all(std::string_view key) const {
  std::vector<std::string> values;
  for (const auto& [k, v] : entries_) {
    if (k == key) values.push_back(v);
  }
  return values;
}

std::optional<uint16_t> PortFile::port(std::string_view key) const {
  const auto value = get(key);
  if (!value) return std::nullopt;
  unsigned port = 0;
  const char* end = value->data() + value->size();
  const auto [p, ec] = std::from_chars(value->data(), end, port);
  if (ec != std::errc() || p != end || port > 65535) return std::nullopt;
  return static_cast<uint16_t>(port);
}

std::string PortFile::text() const {
  std::string text;
  for (const auto& [k, v] : entries_) text += fmt::format("{}={}\n", k, v);
  return text;
}

core::Status PortFile::write(const std::filesystem::path& path) const {
  return core::writeFileAtomic(path, text());
}

core::Result<PortFile> PortFile::parse(std::string_view text) {
  PortFile file;
  size_t line_no = 0;
  while (!text.empty()) {
    ++line_no;
    const size_t nl = text.find('\n');
    std::string_view line = text.substr(0, nl);
    text = nl == std::string_view::npos ? std::string_view() : text.substr(nl + 1);
    if (line.empty()) continue;
    const size_t eq = line.find('=');
    if (eq == std::string_view::npos || eq == 0) {
      return core::Error(fmt::format("line {}: '{}' is not key=value", line_no, line));
    }
    file.add(std::string(line.substr(0, eq)), std::string(line.substr(eq + 1)));
  }
  return file;
}

core::Result<PortFile> PortFile::read(const std::filesystem::path& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) return core::Error(fmt::format("{}: cannot open", path.string()));
  std::ostringstream text;
  text << in.rdbuf();
  auto file = parse(text.str());
  if (!file) return file.error().context(path.string());
  return file;
}

}  // namespace metawall::daemon

#include "metawall/core/host_port.h"

#include <fmt/format.h>

#include "metawall/core/text.h"

namespace metawall::core {

Result<HostPort> parseHostPort(std::string_view text) {
  std::string_view host;
  std::string_view port;
  if (text.starts_with("[")) {
    const size_t close = text.find(']');
    if (close == std::string_view::npos || close + 1 >= text.size() || text[close + 1] != ':') {
      return Error(fmt::format("'{}' is not [IPv6]:PORT", text));
    }
    host = text.substr(1, close - 1);
    port = text.substr(close + 2);
  } else {
    const size_t colon = text.rfind(':');
    if (colon == std::string_view::npos) return Error(fmt::format("'{}' is not HOST:PORT", text));
    host = text.substr(0, colon);
    port = text.substr(colon + 1);
  }
  if (host.empty()) return Error(fmt::format("'{}' has no host", text));
  const auto value = parseInt<uint16_t>(port);
  if (!value) return Error(fmt::format("'{}' has no port in 0..65535", text));
  return HostPort{std::string(host), *value};
}

std::string formatHostPort(std::string_view host, uint16_t port) {
  return host.find(':') != std::string_view::npos ? fmt::format("[{}]:{}", host, port)
                                                  : fmt::format("{}:{}", host, port);
}

}  // namespace metawall::core

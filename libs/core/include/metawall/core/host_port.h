// "HOST:PORT" as wall files and command lines write endpoints ("127.0.0.1:7000", "[::1]:7000").
// Pure text: resolving a host is libs/net's (address.h).
#pragma once

#include <cstdint>
#include <string>
#include <string_view>

#include "metawall/core/result.h"

namespace metawall::core {

struct HostPort {
  std::string host;  // without the brackets of an IPv6 host; never empty
  uint16_t port = 0;
};

// Splits "HOST:PORT" at its last ':' (IPv6 as "[::1]:PORT"); port 0..65535. Errors quote the
// text: "'x' is not HOST:PORT", "'[::1]' is not [IPv6]:PORT", "':80' has no host",
// "'h:99999' has no port in 0..65535".
Result<HostPort> parseHostPort(std::string_view text);

// The other way: "HOST:PORT", with an IPv6 host in brackets ("[::1]:7000").
std::string formatHostPort(std::string_view host, uint16_t port);

}  // namespace metawall::core

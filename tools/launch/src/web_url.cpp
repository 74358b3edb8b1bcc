#include "metawall/launch/web_url.h"

#include <arpa/inet.h>
#include <ifaddrs.h>
#include <net/if.h>
#include <netinet/in.h>

#include <charconv>

#include <fmt/format.h>

#include "metawall/core/host_port.h"
#include "metawall/daemon/port_file.h"

namespace metawall::launch {

bool isWildcardHost(std::string_view host) {
  return host.empty() || host == "0.0.0.0" || host == "::" || host == "[::]" || host == "*";
}

core::Result<std::string> webBaseUrl(std::string_view listen, uint16_t bound_port,
                                     std::string_view this_machine) {
  if (bound_port == 0) return core::Error("metawall-webd bound no port");
  std::string host;
  if (listen.starts_with("*:") || listen.starts_with(":")) {
    host = "*";  // every address, as a listener takes it
  } else {
    auto hp = core::parseHostPort(listen);
    if (!hp) return hp.error().context(fmt::format("web listen '{}'", listen));
    host = hp->host;
  }
  if (isWildcardHost(host)) host = std::string(this_machine);
  if (host.find(':') != std::string::npos && !host.starts_with("[")) host = "[" + host + "]";
  return fmt::format("http://{}:{}", host, bound_port);
}

std::string firstNonLoopbackIpv4() {
  ifaddrs* addrs = nullptr;
  if (getifaddrs(&addrs) != 0) return "127.0.0.1";
  std::string found;
  for (ifaddrs* a = addrs; a != nullptr && found.empty(); a = a->ifa_next) {
    if (a->ifa_addr == nullptr || a->ifa_addr->sa_family != AF_INET) continue;
    if ((a->ifa_flags & IFF_UP) == 0 || (a->ifa_flags & IFF_LOOPBACK) != 0) continue;
    char text[INET_ADDRSTRLEN] = {};
    const auto* in = reinterpret_cast<const sockaddr_in*>(a->ifa_addr);
    if (inet_ntop(AF_INET, &in->sin_addr, text, sizeof(text)) != nullptr) found = text;
  }
  freeifaddrs(addrs);
  return found.empty() ? "127.0.0.1" : found;
}

core::Result<uint16_t> webdPortFromFile(std::string_view text) {
  auto file = daemon::PortFile::parse(text);
  if (!file) return file.error();
  std::optional<std::string> value = file->get("listen");
  if (!value) value = file->get("http");
  if (!value) return core::Error("no listen= line");
  std::string_view v = *value;
  if (const size_t colon = v.rfind(':'); colon != std::string_view::npos)
    v.remove_prefix(colon + 1);
  unsigned port = 0;
  const auto [end, ec] = std::from_chars(v.data(), v.data() + v.size(), port);
  if (ec != std::errc() || end != v.data() + v.size() || port == 0 || port > 65535) {
    return core::Error(fmt::format("listen={}: not a port", *value));
  }
  return static_cast<uint16_t>(port);
}

}  // namespace metawall::launch

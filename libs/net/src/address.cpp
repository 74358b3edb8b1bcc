#include "metawall/net/address.h"

#include <arpa/inet.h>
#include <netdb.h>
#include <netinet/in.h>
#include <sys/un.h>

#include <fmt/format.h>
#include <cstring>

#include "metawall/core/host_port.h"

namespace metawall::net {

using core::Error;
using core::Result;

namespace {

Result<TcpAddress> parseTcp(std::string_view host_port, std::string_view original) {
  auto hp = core::parseHostPort(host_port);
  if (!hp) {
    // parseHostPort quotes what it was given; quote the whole address instead.
    return Error(fmt::format("'{}' is not tcp:HOST:PORT, unix:PATH or HOST:PORT ({})", original,
                             hp.error().message()));
  }
  return TcpAddress{hp->host, hp->port};
}

}  // namespace

Result<Address> parseAddress(std::string_view text) {
  if (text.starts_with("unix:")) {
    const std::string_view path = text.substr(5);
    if (path.empty()) return Error(fmt::format("'{}' has an empty UNIX socket path", text));
    return Address(UnixAddress{std::string(path)});
  }
  const std::string_view rest = text.starts_with("tcp:") ? text.substr(4) : text;
  auto tcp = parseTcp(rest, text);
  if (!tcp) return tcp.error();
  return Address(std::move(tcp).value());
}

std::string formatAddress(const Address& address) {
  if (const auto* u = std::get_if<UnixAddress>(&address)) return "unix:" + u->path;
  const auto& t = std::get<TcpAddress>(address);
  if (t.host.find(':') != std::string::npos) return fmt::format("tcp:[{}]:{}", t.host, t.port);
  return fmt::format("tcp:{}:{}", t.host, t.port);
}

SocketAddress::SocketAddress() : length_(0) {
  std::memset(&storage_, 0, sizeof(storage_));
}

SocketAddress::SocketAddress(const sockaddr* addr, socklen_t length) : SocketAddress() {
  if (length > sizeof(storage_)) length = sizeof(storage_);
  std::memcpy(&storage_, addr, length);
  length_ = length;
}

uint16_t SocketAddress::port() const {
  if (storage_.ss_family == AF_INET) {
    return ntohs(reinterpret_cast<const sockaddr_in*>(&storage_)->sin_port);
  }
  if (storage_.ss_family == AF_INET6) {
    return ntohs(reinterpret_cast<const sockaddr_in6*>(&storage_)->sin6_port);
  }
  return 0;
}

std::string SocketAddress::toString() const {
  char text[INET6_ADDRSTRLEN] = {};
  if (storage_.ss_family == AF_INET) {
    const auto* in = reinterpret_cast<const sockaddr_in*>(&storage_);
    inet_ntop(AF_INET, &in->sin_addr, text, sizeof(text));
    return fmt::format("{}:{}", text, ntohs(in->sin_port));
  }
  if (storage_.ss_family == AF_INET6) {
    const auto* in6 = reinterpret_cast<const sockaddr_in6*>(&storage_);
    inet_ntop(AF_INET6, &in6->sin6_addr, text, sizeof(text));
    return fmt::format("[{}]:{}", text, ntohs(in6->sin6_port));
  }
  if (storage_.ss_family == AF_UNIX) {
    const auto* un = reinterpret_cast<const sockaddr_un*>(&storage_);
    const size_t offset = offsetof(sockaddr_un, sun_path);
    if (length_ <= offset || un->sun_path[0] == '\0') return "unix:";
    return "unix:" + std::string(un->sun_path, strnlen(un->sun_path, length_ - offset));
  }
  return fmt::format("<family {}>", storage_.ss_family);
}

Result<SocketAddress> resolveHost(std::string_view host_view, uint16_t port) {
  const std::string host(host_view);
  if (host.empty()) return Error("empty host");
  // Literals first: no lookup, no surprises from /etc/hosts or DNS.
  sockaddr_in in{};
  if (inet_pton(AF_INET, host.c_str(), &in.sin_addr) == 1) {
    in.sin_family = AF_INET;
    in.sin_port = htons(port);
    return SocketAddress(reinterpret_cast<const sockaddr*>(&in), sizeof(in));
  }
  sockaddr_in6 in6{};
  if (inet_pton(AF_INET6, host.c_str(), &in6.sin6_addr) == 1) {
    in6.sin6_family = AF_INET6;
    in6.sin6_port = htons(port);
    return SocketAddress(reinterpret_cast<const sockaddr*>(&in6), sizeof(in6));
  }
  addrinfo hints{};
  hints.ai_family = AF_UNSPEC;
  hints.ai_socktype = SOCK_STREAM;  // one entry per address, not one per socket type
  hints.ai_flags = AI_NUMERICSERV;
  addrinfo* list = nullptr;
  const std::string service = std::to_string(port);
  const int rc = getaddrinfo(host.c_str(), service.c_str(), &hints, &list);
  if (rc != 0) {
    return Error(fmt::format("cannot resolve '{}': {}", host, gai_strerror(rc)));
  }
  const addrinfo* pick = nullptr;
  for (const addrinfo* ai = list; ai != nullptr; ai = ai->ai_next) {
    if (ai->ai_family == AF_INET) {
      pick = ai;
      break;
    }
    if (ai->ai_family == AF_INET6 && pick == nullptr) pick = ai;
  }
  Result<SocketAddress> result =
      pick ? Result<SocketAddress>(SocketAddress(pick->ai_addr, pick->ai_addrlen))
           : Result<SocketAddress>(
                 Error(fmt::format("cannot resolve '{}': no IPv4 or IPv6 address", host)));
  freeaddrinfo(list);
  return result;
}

Result<SocketAddress> resolveHostPort(std::string_view host_port) {
  auto hp = core::parseHostPort(host_port);
  if (!hp) return hp.error();
  return resolveHost(hp->host, hp->port);
}

Result<SocketAddress> unixSocketAddress(std::string_view path) {
  sockaddr_un un{};
  if (path.empty()) return Error("empty UNIX socket path");
  if (path.size() >= sizeof(un.sun_path)) {
    return Error(fmt::format("UNIX socket path '{}' is longer than {} bytes", path,
                             sizeof(un.sun_path) - 1));
  }
  if (path.find('\0') != std::string_view::npos) {
    return Error("UNIX socket path contains a NUL byte");
  }
  un.sun_family = AF_UNIX;
  std::memcpy(un.sun_path, path.data(), path.size());
  return SocketAddress(reinterpret_cast<const sockaddr*>(&un),
                       static_cast<socklen_t>(offsetof(sockaddr_un, sun_path) + path.size() + 1));
}

Result<SocketAddress> resolveAddress(const Address& address) {
  if (const auto* u = std::get_if<UnixAddress>(&address)) return unixSocketAddress(u->path);
  const auto& t = std::get<TcpAddress>(address);
  return resolveHost(t.host, t.port);
}

}  // namespace metawall::net

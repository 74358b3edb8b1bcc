// Endpoint addresses as the wall file and the command lines spell them (docs/ARCHITECTURE.md
// "Interfaces that stay stable"): "tcp:HOST:PORT", "unix:PATH", or a bare "HOST:PORT" (TCP). IPv6
// hosts go in brackets: "tcp:[::1]:7000". Parsing is pure; resolving turns a host into a socket
// address.
#pragma once

#include <sys/socket.h>

#include <cstdint>
#include <string>
#include <string_view>
#include <variant>

#include "metawall/core/result.h"

namespace metawall::net {

struct TcpAddress {
  std::string host;  // without brackets: "127.0.0.1", "::1", "localhost"
  uint16_t port = 0;
};

struct UnixAddress {
  std::string path;  // a filesystem path; never empty
};

using Address = std::variant<TcpAddress, UnixAddress>;

// Parses "tcp:HOST:PORT", "unix:PATH" or "HOST:PORT". Port 0 means "let the kernel pick" when
// binding. Errors quote the text, e.g. "'tcp:foo' is not HOST:PORT".
core::Result<Address> parseAddress(std::string_view text);

// The canonical spelling: "tcp:127.0.0.1:7000", "tcp:[::1]:7000", "unix:/run/x.sock".
std::string formatAddress(const Address& address);

// A resolved socket address, copyable, holding any family (AF_INET, AF_INET6, AF_UNIX).
class SocketAddress {
 public:
  SocketAddress();
  // Copies `length` bytes of `addr`; precondition: length <= sizeof(sockaddr_storage).
  SocketAddress(const sockaddr* addr, socklen_t length);

  const sockaddr* get() const { return reinterpret_cast<const sockaddr*>(&storage_); }
  sockaddr* mutableGet() { return reinterpret_cast<sockaddr*>(&storage_); }
  socklen_t length() const { return length_; }
  // For filling by accept/recvfrom/getsockname: set the length the kernel reported.
  void setLength(socklen_t length) { length_ = length; }
  static constexpr socklen_t capacity() { return sizeof(sockaddr_storage); }

  int family() const { return storage_.ss_family; }
  // Port for AF_INET/AF_INET6, 0 otherwise.
  uint16_t port() const;
  // "127.0.0.1:5000", "[::1]:5000" or "unix:/path" ("unix:" when unnamed).
  std::string toString() const;

 private:
  sockaddr_storage storage_;
  socklen_t length_;
};

// Resolves `host` to one socket address with `port`. Numeric IPv4/IPv6 literals are taken as
// they are (no lookup); other names, "localhost" above all, go through getaddrinfo(3) with
// AI_NUMERICSERV, which may block on DNS: resolve at start-up, not per frame. When a name has
// both, IPv4 is preferred, so that a daemon bound to "localhost" and a client told "localhost"
// agree. Errors name the host: "cannot resolve 'nohost': Name or service not known".
core::Result<SocketAddress> resolveHost(std::string_view host, uint16_t port);

// resolveHost over parsed "HOST:PORT" (IPv6 as "[::1]:PORT").
core::Result<SocketAddress> resolveHostPort(std::string_view host_port);

// AF_UNIX address of `path`; fails when the path does not fit sun_path (107 bytes on Linux).
core::Result<SocketAddress> unixSocketAddress(std::string_view path);

// Resolves either kind of Address.
core::Result<SocketAddress> resolveAddress(const Address& address);

}  // namespace metawall::net

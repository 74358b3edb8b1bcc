#include <event2/buffer.h>
#include <event2/http.h>
#include <event2/keyvalq_struct.h>
#include <netinet/in.h>
#include <sys/socket.h>
#include <unistd.h>

#include <fmt/format.h>
#include <cerrno>
#include <cstring>

#include "metawall/core/log.h"
#include "metawall/net/address.h"
#include "metawall/net/metrics.h"

namespace metawall::net {

using core::Error;
using core::Result;

Result<std::unique_ptr<MetricsServer>> MetricsServer::start(EventLoop& loop,
                                                            const MetricsRegistry& registry,
                                                            std::string_view host_port) {
  auto where = resolveHostPort(host_port);
  if (!where) return where.error().context(fmt::format("metrics {}", host_port));
  // Our own socket rather than evhttp_bind_socket(): the same address parsing as every other
  // endpoint, and the kernel's port for port 0.
  const int fd = ::socket(where->family(), SOCK_STREAM | SOCK_NONBLOCK | SOCK_CLOEXEC, 0);
  if (fd < 0) return Error(fmt::format("metrics {}: socket: {}", host_port, std::strerror(errno)));
  const int one = 1;
  setsockopt(fd, SOL_SOCKET, SO_REUSEADDR, &one, sizeof(one));
  if (::bind(fd, where->get(), where->length()) != 0 || ::listen(fd, 16) != 0) {
    const int e = errno;
    ::close(fd);
    return Error(fmt::format("metrics: listen {}: {}", host_port, std::strerror(e)));
  }
  SocketAddress local;
  socklen_t len = SocketAddress::capacity();
  getsockname(fd, local.mutableGet(), &len);
  local.setLength(len);

  std::unique_ptr<MetricsServer> server(new MetricsServer(registry));
  server->http_ = evhttp_new(loop.base());
  if (server->http_ == nullptr || evhttp_accept_socket_with_handle(server->http_, fd) == nullptr) {
    ::close(fd);
    return Error(fmt::format("metrics {}: cannot start evhttp", host_port));
  }
  // A scraper that stalls is dropped rather than held forever.
  evhttp_set_timeout(server->http_, 10);
  evhttp_set_gencb(server->http_, &MetricsServer::onRequest, server.get());
  server->port_ = local.port();
  return server;
}

MetricsServer::~MetricsServer() {
  if (http_ != nullptr) evhttp_free(http_);
}

void MetricsServer::onRequest(evhttp_request* request, void* self) {
  auto* server = static_cast<MetricsServer*>(self);
  ++server->requests_;
  const evhttp_uri* uri = evhttp_request_get_evhttp_uri(request);
  const char* path = uri != nullptr ? evhttp_uri_get_path(uri) : nullptr;
  if (path == nullptr || std::strcmp(path, "/metrics") != 0) {
    evhttp_send_error(request, HTTP_NOTFOUND, "Not Found");
    return;
  }
  const evhttp_cmd_type method = evhttp_request_get_command(request);
  if (method != EVHTTP_REQ_GET && method != EVHTTP_REQ_HEAD) {
    evhttp_add_header(evhttp_request_get_output_headers(request), "Allow", "GET, HEAD");
    evhttp_send_error(request, 405, "Method Not Allowed");
    return;
  }
  const std::string text = server->registry_.render();
  evbuffer* body = evbuffer_new();
  if (body == nullptr) {
    evhttp_send_error(request, HTTP_INTERNAL, "Internal Server Error");
    return;
  }
  evbuffer_add(body, text.data(), text.size());
  evhttp_add_header(evhttp_request_get_output_headers(request), "Content-Type",
                    "text/plain; version=0.0.4");
  evhttp_send_reply(request, HTTP_OK, "OK", body);
  evbuffer_free(body);
}

}  // namespace metawall::net

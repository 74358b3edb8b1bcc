// MetricsServer: a small HTTP/1.1 server of its own rather than evhttp, which in libevent 2.1
// can neither cap its connections nor back off when accept fails (it logs and retries at once,
// spinning the loop while descriptors are out), and keeps idle connections for its timeout.
#include <event2/buffer.h>
#include <event2/bufferevent.h>
#include <event2/event.h>
#include <netinet/in.h>
#include <sys/socket.h>
#include <unistd.h>

#include <fmt/format.h>
#include <algorithm>
#include <cctype>
#include <cerrno>
#include <charconv>
#include <cstring>
#include <optional>

#include "acceptor.h"
#include "metawall/core/log.h"
#include "metawall/core/text.h"
#include "metawall/net/address.h"
#include "metawall/net/metrics.h"

namespace metawall::net {

using core::Error;
using core::Result;

namespace {

constexpr std::string_view kRequestsName = "metawall_metrics_http_requests_total";
constexpr std::string_view kRejectedName = "metawall_metrics_http_rejected_total";

bool equalsIgnoringCase(std::string_view a, std::string_view b) {
  return a.size() == b.size() && std::equal(a.begin(), a.end(), b.begin(), [](char x, char y) {
           return std::tolower(static_cast<unsigned char>(x)) ==
                  std::tolower(static_cast<unsigned char>(y));
         });
}

// What core::trim takes off a request's lines and header values: HTTP's optional white space and
// the CR of a CRLF line end.
constexpr std::string_view kLineSpace = " \t\r";

// The end of the headers: the offset after the blank line, or npos.
size_t headersEnd(std::string_view s) {
  const size_t crlf = s.find("\r\n\r\n");
  const size_t lf = s.find("\n\n");
  if (crlf == std::string_view::npos && lf == std::string_view::npos) return std::string_view::npos;
  if (lf == std::string_view::npos || (crlf != std::string_view::npos && crlf < lf)) {
    return crlf + 4;
  }
  return lf + 2;
}

struct Request {
  std::string_view method;
  std::string_view path;  // without the query
  bool has_body = false;
};

// The request line and the headers that matter here; nullopt when malformed.
std::optional<Request> parseRequest(std::string_view text) {
  Request r;
  size_t eol = text.find('\n');
  if (eol == std::string_view::npos) return std::nullopt;
  const std::string_view line = core::trim(text.substr(0, eol), kLineSpace);
  const size_t sp1 = line.find(' ');
  const size_t sp2 = sp1 == std::string_view::npos ? sp1 : line.find(' ', sp1 + 1);
  if (sp1 == 0 || sp2 == std::string_view::npos || sp2 == sp1 + 1) return std::nullopt;
  r.method = line.substr(0, sp1);
  const std::string_view target = line.substr(sp1 + 1, sp2 - sp1 - 1);
  if (!line.substr(sp2 + 1).starts_with("HTTP/1.")) return std::nullopt;
  r.path = target.substr(0, target.find('?'));
  size_t at = eol + 1;
  while (at < text.size()) {
    eol = text.find('\n', at);
    if (eol == std::string_view::npos) eol = text.size();
    const std::string_view header = core::trim(text.substr(at, eol - at), kLineSpace);
    at = eol + 1;
    if (header.empty()) break;
    const size_t colon = header.find(':');
    if (colon == std::string_view::npos || colon == 0) return std::nullopt;
    const std::string_view name = header.substr(0, colon);
    const std::string_view value = core::trim(header.substr(colon + 1), kLineSpace);
    if (equalsIgnoringCase(name, "Transfer-Encoding")) r.has_body = true;
    if (equalsIgnoringCase(name, "Content-Length")) {
      uint64_t length = 0;
      const auto [end, ec] = std::from_chars(value.data(), value.data() + value.size(), length);
      if (ec != std::errc() || end != value.data() + value.size()) return std::nullopt;
      if (length > 0) r.has_body = true;
    }
  }
  return r;
}

}  // namespace

struct MetricsServer::Connection {
  Connection(EventLoop& loop, MetricsServer& owner, uint64_t connection_id, bufferevent* b,
             AcceptSlot s)
      : server(&owner), id(connection_id), bev(b), slot(std::move(s)), deadline(loop, [this] {
          server->rejected_[std::string("timeout")]++;
          MW_DEBUG("metrics: dropping a connection that did not finish within {} ms",
                   server->options_.request_timeout.count());
          server->drop(id);  // destroys this timer last
        }) {}
  ~Connection() {
    if (bev != nullptr) bufferevent_free(bev);
  }
  Connection(const Connection&) = delete;
  Connection& operator=(const Connection&) = delete;

  static void onRead(bufferevent*, void* self) {
    auto* c = static_cast<Connection*>(self);
    c->server->onInput(*c);
  }
  static void onWrite(bufferevent*, void* self) {
    auto* c = static_cast<Connection*>(self);
    // Called once the output is empty (write low watermark 0): the answer is out.
    if (c->answered) c->server->drop(c->id);
  }
  static void onEvent(bufferevent* bev, short what, void* self) {
    auto* c = static_cast<Connection*>(self);
    if ((what & BEV_EVENT_EOF) != 0 && c->answered &&
        evbuffer_get_length(bufferevent_get_output(bev)) > 0) {
      // The client closed its side after the request: the answer still goes out.
      bufferevent_disable(bev, EV_READ);
      return;
    }
    c->server->drop(c->id);  // the client hung up or the socket failed
  }

  MetricsServer* server;
  uint64_t id;
  bufferevent* bev;
  AcceptSlot slot;
  std::string request;
  bool answered = false;
  Timer deadline;  // the request, then the answer, must be through by then
};

MetricsServer::MetricsServer(EventLoop& loop, const MetricsRegistry& registry,
                             MetricsServerOptions options)
    : loop_(loop), registry_(registry), options_(std::move(options)) {}

Result<std::unique_ptr<MetricsServer>> MetricsServer::start(EventLoop& loop,
                                                            const MetricsRegistry& registry,
                                                            std::string_view host_port,
                                                            MetricsServerOptions options) {
  auto where = resolveHostPort(host_port);
  if (!where) return where.error().context(fmt::format("metrics {}", host_port));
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

  std::unique_ptr<MetricsServer> server(new MetricsServer(loop, registry, options));
  MetricsServer* raw = server.get();
  ListenerOptions limits = options.listener;
  limits.on_failure = [raw, outer = std::move(limits.on_failure)](AcceptFailure failure) {
    raw->rejected_[std::string(acceptFailureName(failure))]++;
    if (outer) outer(failure);
  };
  auto acceptor =
      Acceptor::create(loop, fd, fmt::format("metrics {}", local.toString()), std::move(limits),
                       [raw](int client, const sockaddr*, int, AcceptSlot slot) {
                         raw->onAccept(client, std::move(slot));
                       });
  if (!acceptor) return acceptor.error();
  server->acceptor_ = std::move(*acceptor);
  server->port_ = local.port();
  return server;
}

MetricsServer::~MetricsServer() {
  connections_.clear();
  acceptor_.reset();
}

uint64_t MetricsServer::rejected(std::string_view reason) const {
  const auto it = rejected_.find(reason);
  return it == rejected_.end() ? 0 : it->second;
}

void MetricsServer::onAccept(int fd, AcceptSlot slot) {
  bufferevent* bev = bufferevent_socket_new(loop_.base(), fd, BEV_OPT_CLOSE_ON_FREE);
  if (bev == nullptr) {
    ::close(fd);
    return;
  }
  const uint64_t id = next_id_++;
  auto owned = std::make_unique<Connection>(loop_, *this, id, bev, std::move(slot));
  Connection& c = *owned;
  connections_.emplace(id, std::move(owned));
  c.deadline.start(options_.request_timeout);
  bufferevent_setcb(bev, &Connection::onRead, &Connection::onWrite, &Connection::onEvent, &c);
  bufferevent_enable(bev, EV_READ | EV_WRITE);
}

void MetricsServer::onInput(Connection& c) {
  evbuffer* in = bufferevent_get_input(c.bev);
  if (c.answered) {
    // Nothing more is read after the request: what follows is dropped unread.
    evbuffer_drain(in, evbuffer_get_length(in));
    return;
  }
  // Never more than the limit (and one byte to tell a request that is too long).
  const size_t room = options_.max_request_bytes + 1 - c.request.size();
  const size_t take = std::min(evbuffer_get_length(in), room);
  const size_t old = c.request.size();
  c.request.resize(old + take);
  evbuffer_remove(in, c.request.data() + old, take);
  const size_t end = headersEnd(c.request);
  if (end == std::string::npos || end > options_.max_request_bytes) {
    if (c.request.size() > options_.max_request_bytes) {
      reject(c, "header_too_large", 431, "Request Header Fields Too Large");
    }
    return;
  }
  ++requests_;
  const auto request = parseRequest(std::string_view(c.request).substr(0, end));
  if (!request) {
    reject(c, "bad_request", 400, "Bad Request");
    return;
  }
  if (request->has_body) {
    reject(c, "body", 413, "Payload Too Large");
    return;
  }
  if (request->path != "/metrics") {
    answer(c, 404, "Not Found", "", "Not Found\n", request->method == "HEAD");
    return;
  }
  if (request->method != "GET" && request->method != "HEAD") {
    answer(c, 405, "Method Not Allowed", "Allow: GET, HEAD\r\n", "Method Not Allowed\n", false);
    return;
  }
  answer(c, 200, "OK", "Content-Type: text/plain; version=0.0.4\r\n", render(),
         request->method == "HEAD");
}

void MetricsServer::answer(Connection& c, int status, std::string_view reason,
                           std::string_view extra_headers, std::string_view body, bool head) {
  c.answered = true;
  const std::string header =
      fmt::format("HTTP/1.1 {} {}\r\n{}Content-Length: {}\r\nConnection: close\r\n\r\n", status,
                  reason, extra_headers, body.size());
  evbuffer* out = bufferevent_get_output(c.bev);
  evbuffer_add(out, header.data(), header.size());
  if (!head) evbuffer_add(out, body.data(), body.size());
  // The answer must leave within the timeout too: a client that does not read is dropped.
  c.deadline.start(options_.request_timeout);
}

void MetricsServer::reject(Connection& c, std::string_view label, int status,
                           std::string_view reason) {
  rejected_[std::string(label)]++;
  MW_DEBUG("metrics: refusing a request: {} {}", status, reason);
  answer(c, status, reason, "", fmt::format("{}\n", reason), false);
}

// Destroys the connection: from its own callbacks too, as their last action.
void MetricsServer::drop(uint64_t id) {
  connections_.erase(id);
}

std::string MetricsServer::render() const {
  std::string text = registry_.render();
  fmt::format_to(std::back_inserter(text),
                 "# HELP {} HTTP requests the /metrics endpoint read, whatever their path or "
                 "answer\n# TYPE {} counter\n{} {}\n",
                 kRequestsName, kRequestsName, kRequestsName, requests_);
  fmt::format_to(std::back_inserter(text),
                 "# HELP {} Connections and requests the /metrics endpoint refused, by reason\n"
                 "# TYPE {} counter\n",
                 kRejectedName, kRejectedName);
  for (const auto& [label, n] : rejected_) {
    fmt::format_to(std::back_inserter(text), "{}{{reason=\"{}\"}} {}\n", kRejectedName, label, n);
  }
  return text;
}

}  // namespace metawall::net

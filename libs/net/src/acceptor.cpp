#include "acceptor.h"

#include <event2/listener.h>
#include <unistd.h>

#include <fmt/format.h>
#include <cerrno>
#include <cstring>

namespace metawall::net {

std::string_view acceptFailureName(AcceptFailure failure) {
  switch (failure) {
    case AcceptFailure::kConnectionCap:
      return "connection_cap";
    case AcceptFailure::kNoDescriptors:
      return "no_descriptors";
    case AcceptFailure::kError:
      return "accept_error";
  }
  return "accept_error";  // not reached: every enumerator is handled above
}

Acceptor::Acceptor(EventLoop& loop, std::string name, ListenerOptions options, Handler handler)
    : name_(std::move(name)),
      options_(std::move(options)),
      handler_(std::move(handler)),
      resume_(loop, [this] {
        if (listener_ != nullptr) evconnlistener_enable(listener_);
      }) {}

core::Result<std::unique_ptr<Acceptor>> Acceptor::create(EventLoop& loop, int fd, std::string name,
                                                         ListenerOptions options, Handler handler) {
  std::unique_ptr<Acceptor> a(
      new Acceptor(loop, std::move(name), std::move(options), std::move(handler)));
  // backlog 0: the socket is listening already.
  a->listener_ = evconnlistener_new(loop.base(), &Acceptor::onAccept, a.get(),
                                    LEV_OPT_CLOSE_ON_FREE | LEV_OPT_CLOSE_ON_EXEC, 0, fd);
  if (a->listener_ == nullptr) {
    ::close(fd);
    return core::Error(fmt::format("{}: cannot register with the event loop", a->name_));
  }
  evconnlistener_set_error_cb(a->listener_, &Acceptor::onError);
  return a;
}

Acceptor::~Acceptor() {
  if (listener_ != nullptr) evconnlistener_free(listener_);
}

void Acceptor::onAccept(evconnlistener*, int fd, sockaddr* addr, int len, void* self) {
  auto* a = static_cast<Acceptor*>(self);
  if (a->options_.max_connections != 0 && *a->open_ >= a->options_.max_connections) {
    // Closed before reading anything: the client sees the end of the stream at once.
    ::close(fd);
    ++a->stats_.refused_cap;
    a->log_.log(core::LogLevel::kWarn,
                fmt::format("{}: refusing a connection: {} connections are open, the cap", a->name_,
                            *a->open_));
    a->failed(AcceptFailure::kConnectionCap);
    return;
  }
  ++a->stats_.accepted;
  a->handler_(fd, addr, len, AcceptSlot(a->open_));
}

void Acceptor::onError(evconnlistener* listener, void* self) {
  auto* a = static_cast<Acceptor*>(self);
  const int err = EVUTIL_SOCKET_ERROR();
  const bool no_descriptors = err == EMFILE || err == ENFILE || err == ENOBUFS || err == ENOMEM;
  if (no_descriptors) {
    ++a->stats_.no_descriptors;
  } else {
    ++a->stats_.accept_errors;
  }
  a->log_.log(
      core::LogLevel::kWarn,
      fmt::format("{}: accept: {}; pausing accepts for {} ms ({} connections open)", a->name_,
                  std::strerror(err), a->options_.accept_backoff.count(), *a->open_));
  // The pending connection keeps the socket readable, so accepting again at once would spin the
  // loop; it is taken after the pause, once descriptors may be free again.
  evconnlistener_disable(listener);
  a->resume_.start(a->options_.accept_backoff);
  a->failed(no_descriptors ? AcceptFailure::kNoDescriptors : AcceptFailure::kError);
}

void Acceptor::failed(AcceptFailure failure) {
  if (options_.on_failure) options_.on_failure(failure);
}

}  // namespace metawall::net

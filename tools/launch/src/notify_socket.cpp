#include "metawall/launch/notify_socket.h"

#include <sys/socket.h>
#include <sys/un.h>
#include <unistd.h>

#include <cerrno>
#include <cstddef>
#include <cstring>
#include <utility>

#include <fmt/format.h>

namespace metawall::launch {

core::Result<std::unique_ptr<NotifySocket>> NotifySocket::open(net::EventLoop& loop,
                                                               OnMessage on_message) {
  auto s = std::unique_ptr<NotifySocket>(new NotifySocket(std::move(on_message)));
  s->fd_ = ::socket(AF_UNIX, SOCK_DGRAM | SOCK_CLOEXEC | SOCK_NONBLOCK, 0);
  if (s->fd_ < 0) return core::Error(fmt::format("notify socket: {}", std::strerror(errno)));
  const int one = 1;
  if (::setsockopt(s->fd_, SOL_SOCKET, SO_PASSCRED, &one, sizeof(one)) != 0) {
    return core::Error(fmt::format("notify socket: SO_PASSCRED: {}", std::strerror(errno)));
  }
  static int counter = 0;
  s->name_ = fmt::format("metawall-launch-{}-{}", getpid(), counter++);
  sockaddr_un addr{};
  addr.sun_family = AF_UNIX;
  std::memcpy(addr.sun_path + 1, s->name_.data(), s->name_.size());
  const auto len = static_cast<socklen_t>(offsetof(sockaddr_un, sun_path) + 1 + s->name_.size());
  if (::bind(s->fd_, reinterpret_cast<sockaddr*>(&addr), len) != 0) {
    return core::Error(fmt::format("notify socket @{}: bind: {}", s->name_, std::strerror(errno)));
  }
  s->watcher_ = std::make_unique<net::FdWatcher>(loop, s->fd_, net::FdReady{.read = true},
                                                 [self = s.get()](net::FdReady) { self->drain(); });
  if (auto started = s->watcher_->start(); !started) {
    return started.error().context("notify socket");
  }
  return s;
}

NotifySocket::~NotifySocket() {
  watcher_.reset();  // before the fd it watches closes
  if (fd_ >= 0) ::close(fd_);
}

void NotifySocket::drain() {
  while (true) {
    char buf[4096];
    alignas(cmsghdr) char control[CMSG_SPACE(sizeof(ucred))];
    iovec iov{buf, sizeof(buf)};
    msghdr msg{};
    msg.msg_iov = &iov;
    msg.msg_iovlen = 1;
    msg.msg_control = control;
    msg.msg_controllen = sizeof(control);
    const ssize_t n = ::recvmsg(fd_, &msg, MSG_DONTWAIT);
    if (n < 0) return;  // EAGAIN: drained
    pid_t pid = 0;
    for (cmsghdr* c = CMSG_FIRSTHDR(&msg); c != nullptr; c = CMSG_NXTHDR(&msg, c)) {
      if (c->cmsg_level == SOL_SOCKET && c->cmsg_type == SCM_CREDENTIALS) {
        ucred cred{};
        std::memcpy(&cred, CMSG_DATA(c), sizeof(cred));
        pid = cred.pid;
      }
    }
    on_message_(pid, std::string(buf, static_cast<size_t>(n)));
  }
}

bool saysReady(std::string_view message) {
  while (!message.empty()) {
    const size_t end = message.find('\n');
    if (message.substr(0, end) == "READY=1") return true;
    if (end == std::string_view::npos) break;
    message.remove_prefix(end + 1);
  }
  return false;
}

}  // namespace metawall::launch

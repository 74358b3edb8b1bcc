#include "metawall/net/udp_socket.h"

#include <fcntl.h>
#include <netinet/in.h>
#include <sys/socket.h>
#include <unistd.h>

#include <fmt/format.h>
#include <cerrno>
#include <cstring>

#include "metawall/core/log.h"

namespace metawall::net {

using core::Error;
using core::Result;
using core::Status;

struct UdpSocket::Headers {
  std::vector<mmsghdr> messages;
  std::vector<iovec> iovecs;
};

Result<std::unique_ptr<UdpSocket>> UdpSocket::bind(EventLoop& loop, std::string_view host_port,
                                                   DatagramCallback callback, UdpOptions options) {
  auto where = resolveHostPort(host_port);
  if (!where) return where.error().context(fmt::format("udp {}", host_port));
  if (options.batch_size == 0) options.batch_size = 1;
  if (options.max_batches_per_wakeup < 1) options.max_batches_per_wakeup = 1;
  if (options.max_datagram_bytes == 0) options.max_datagram_bytes = 1;

  const int fd = ::socket(where->family(), SOCK_DGRAM | SOCK_NONBLOCK | SOCK_CLOEXEC, 0);
  if (fd < 0) return Error(fmt::format("udp {}: socket: {}", host_port, std::strerror(errno)));
  // Larger than the default (about 200 KiB) so that a burst survives a busy loop iteration.
  int size = options.receive_buffer_bytes;
  if (size > 0 && setsockopt(fd, SOL_SOCKET, SO_RCVBUFFORCE, &size, sizeof(size)) != 0) {
    setsockopt(fd, SOL_SOCKET, SO_RCVBUF, &size, sizeof(size));
  }
  if (::bind(fd, where->get(), where->length()) != 0) {
    const int e = errno;
    ::close(fd);
    return Error(fmt::format("udp: bind {}: {}", host_port, std::strerror(e)));
  }
  SocketAddress local;
  socklen_t len = SocketAddress::capacity();
  getsockname(fd, local.mutableGet(), &len);
  local.setLength(len);

  std::unique_ptr<UdpSocket> socket(new UdpSocket(fd, local, std::move(callback), options));
  UdpSocket* self = socket.get();
  socket->watcher_ = std::make_unique<FdWatcher>(loop, fd, FdReady{.read = true},
                                                 [self](FdReady) { self->drain(); });
  if (!socket->watcher_->start()) {
    return Error(fmt::format("udp {}: cannot register with the event loop", host_port));
  }
  return socket;
}

UdpSocket::UdpSocket(int fd, SocketAddress local, DatagramCallback callback,
                     const UdpOptions& options)
    : fd_(fd),
      local_(local),
      callback_(std::move(callback)),
      options_(options),
      buffers_(options.batch_size * options.max_datagram_bytes),
      sources_(options.batch_size),
      headers_(std::make_unique<Headers>()) {
  headers_->messages.resize(options.batch_size);
  headers_->iovecs.resize(options.batch_size);
}

UdpSocket::~UdpSocket() {
  watcher_.reset();  // stop watching before the fd is closed (and maybe reused)
  if (fd_ >= 0) ::close(fd_);
}

int UdpSocket::receiveBufferBytes() const {
  int size = 0;
  socklen_t len = sizeof(size);
  getsockopt(fd_, SOL_SOCKET, SO_RCVBUF, &size, &len);
  return size;
}

Status UdpSocket::sendTo(std::span<const std::byte> data, const SocketAddress& destination) {
  const ssize_t n = ::sendto(fd_, data.data(), data.size(), MSG_DONTWAIT, destination.get(),
                             destination.length());
  if (n < 0) {
    return Error(fmt::format("udp sendto {}: {}", destination.toString(), std::strerror(errno)));
  }
  return {};
}

void UdpSocket::drain() {
  const size_t batch = options_.batch_size;
  const size_t cap = options_.max_datagram_bytes;
  auto& msgs = headers_->messages;
  auto& iovs = headers_->iovecs;
  for (int round = 0; round < options_.max_batches_per_wakeup; ++round) {
    for (size_t i = 0; i < batch; ++i) {
      iovs[i].iov_base = buffers_.data() + i * cap;
      iovs[i].iov_len = cap;
      std::memset(&msgs[i], 0, sizeof(mmsghdr));
      msgs[i].msg_hdr.msg_iov = &iovs[i];
      msgs[i].msg_hdr.msg_iovlen = 1;
      msgs[i].msg_hdr.msg_name = sources_[i].mutableGet();
      msgs[i].msg_hdr.msg_namelen = SocketAddress::capacity();
    }
    // MSG_TRUNC makes msg_len the datagram's real length, so truncation is measurable.
    const int n = ::recvmmsg(fd_, msgs.data(), static_cast<unsigned>(batch),
                             MSG_DONTWAIT | MSG_TRUNC, nullptr);
    if (n < 0) {
      if (errno != EAGAIN && errno != EWOULDBLOCK && errno != EINTR) {
        ++stats_.receive_errors;
        static thread_local core::RateLimitedLog log(1.0, 5.0);
        log.log(core::LogLevel::kWarn,
                fmt::format("udp {}: recvmmsg: {}", local_.toString(), std::strerror(errno)));
      }
      return;
    }
    if (n == 0) return;
    ++stats_.batches;
    if (static_cast<uint64_t>(n) > stats_.largest_batch) stats_.largest_batch = n;
    for (int i = 0; i < n; ++i) {
      const size_t real = msgs[i].msg_len;
      const bool truncated = (msgs[i].msg_hdr.msg_flags & MSG_TRUNC) != 0 || real > cap;
      sources_[i].setLength(msgs[i].msg_hdr.msg_namelen);
      ++stats_.datagrams;
      if (truncated) ++stats_.truncated;
      const Datagram d{std::span<const std::byte>(buffers_.data() + i * cap, std::min(real, cap)),
                       sources_[i], truncated, real};
      callback_(d);
    }
    // A short batch means the queue is (very likely) empty: skip the call that would say EAGAIN.
    if (static_cast<size_t>(n) < batch) return;
  }
}

}  // namespace metawall::net

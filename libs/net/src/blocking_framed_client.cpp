#include <google/protobuf/message_lite.h>
#include <netinet/in.h>
#include <netinet/tcp.h>
#include <poll.h>
#include <sys/socket.h>
#include <unistd.h>

#include <fmt/format.h>
#include <cerrno>
#include <cstring>
#include <string>

#include "framing.h"
#include "metawall/net/framed_stream.h"

namespace metawall::net {

using core::Error;
using core::Result;
using core::Status;

namespace {

int64_t remainingMs(int64_t deadline_us) {
  const int64_t left = deadline_us - nowUs();
  return left <= 0 ? 0 : (left + 999) / 1000;
}

// Waits until `fd` is ready for `events` or the deadline passes; false on timeout.
bool waitFor(int fd, short events, int64_t deadline_us) {
  for (;;) {
    pollfd p{fd, events, 0};
    const int rc = ::poll(&p, 1, static_cast<int>(remainingMs(deadline_us)));
    if (rc > 0) return true;
    if (rc == 0) return false;
    if (errno != EINTR) return true;  // let the following call report the error
  }
}

}  // namespace

Result<BlockingFramedClient> BlockingFramedClient::connect(std::string_view address,
                                                           std::chrono::milliseconds timeout,
                                                           uint32_t max_message_bytes) {
  auto parsed = parseAddress(address);
  if (!parsed) return parsed.error();
  const std::string text = formatAddress(*parsed);
  auto where = resolveAddress(*parsed);
  if (!where) return where.error().context("connect " + text);
  const int fd = ::socket(where->family(), SOCK_STREAM | SOCK_NONBLOCK | SOCK_CLOEXEC, 0);
  if (fd < 0) return Error(fmt::format("connect {}: socket: {}", text, std::strerror(errno)));
  BlockingFramedClient client(fd, text, max_message_bytes);
  if (where->family() != AF_UNIX) {
    const int one = 1;
    setsockopt(fd, IPPROTO_TCP, TCP_NODELAY, &one, sizeof(one));
  }
  const int64_t deadline = nowUs() + std::chrono::microseconds(timeout).count();
  if (::connect(fd, where->get(), where->length()) != 0) {
    if (errno != EINPROGRESS) {
      return Error(fmt::format("connect {}: {}", text, std::strerror(errno)));
    }
    if (!waitFor(fd, POLLOUT, deadline)) {
      return Error(fmt::format("connect {}: timed out after {} ms", text, timeout.count()));
    }
    int err = 0;
    socklen_t len = sizeof(err);
    getsockopt(fd, SOL_SOCKET, SO_ERROR, &err, &len);
    if (err != 0) return Error(fmt::format("connect {}: {}", text, std::strerror(err)));
  }
  return client;
}

BlockingFramedClient::BlockingFramedClient(int fd, std::string address, uint32_t max_message_bytes)
    : fd_(fd), address_(std::move(address)), max_message_bytes_(max_message_bytes) {}

BlockingFramedClient::BlockingFramedClient(BlockingFramedClient&& other) noexcept
    : fd_(other.fd_),
      address_(std::move(other.address_)),
      max_message_bytes_(other.max_message_bytes_) {
  other.fd_ = -1;
}

BlockingFramedClient& BlockingFramedClient::operator=(BlockingFramedClient&& other) noexcept {
  if (this != &other) {
    close();
    fd_ = other.fd_;
    address_ = std::move(other.address_);
    max_message_bytes_ = other.max_message_bytes_;
    other.fd_ = -1;
  }
  return *this;
}

BlockingFramedClient::~BlockingFramedClient() {
  close();
}

void BlockingFramedClient::close() {
  if (fd_ >= 0) ::close(fd_);
  fd_ = -1;
}

Status BlockingFramedClient::send(const google::protobuf::MessageLite& message,
                                  std::chrono::milliseconds timeout) {
  return sendUntil(message, nowUs() + std::chrono::microseconds(timeout).count(), timeout);
}

Status BlockingFramedClient::receive(google::protobuf::MessageLite& message,
                                     std::chrono::milliseconds timeout) {
  return receiveUntil(message, nowUs() + std::chrono::microseconds(timeout).count(), timeout);
}

Status BlockingFramedClient::call(const google::protobuf::MessageLite& request,
                                  google::protobuf::MessageLite& response,
                                  std::chrono::milliseconds timeout) {
  const int64_t deadline = nowUs() + std::chrono::microseconds(timeout).count();
  if (auto s = sendUntil(request, deadline, timeout); !s) return s;
  return receiveUntil(response, deadline, timeout);
}

Status BlockingFramedClient::sendUntil(const google::protobuf::MessageLite& message,
                                       int64_t deadline_us, std::chrono::milliseconds timeout) {
  if (fd_ < 0) return Error(fmt::format("stream to {} is closed", address_));
  const size_t size = message.ByteSizeLong();
  if (size > max_message_bytes_) {
    return Error(fmt::format("a {} of {} bytes is over the limit of {}", message.GetTypeName(),
                             size, max_message_bytes_));
  }
  std::string frame(kFrameHeaderBytes + size, '\0');
  auto* p = reinterpret_cast<uint8_t*>(frame.data());
  encodeFrameHeader(static_cast<uint32_t>(size), p);
  message.SerializeWithCachedSizesToArray(p + kFrameHeaderBytes);
  size_t sent = 0;
  while (sent < frame.size()) {
    const ssize_t n = ::send(fd_, frame.data() + sent, frame.size() - sent, MSG_NOSIGNAL);
    if (n > 0) {
      sent += static_cast<size_t>(n);
      continue;
    }
    if (n < 0 && (errno == EAGAIN || errno == EWOULDBLOCK || errno == EINTR)) {
      if (!waitFor(fd_, POLLOUT, deadline_us)) {
        close();
        return Error(fmt::format("{} took nothing for {} ms", address_, timeout.count()));
      }
      continue;
    }
    const int e = errno;
    close();
    return Error(fmt::format("send to {}: {}", address_, std::strerror(e)));
  }
  return {};
}

Status BlockingFramedClient::readExactly(std::byte* out, size_t size, int64_t deadline_us,
                                         bool* timed_out) {
  size_t got = 0;
  while (got < size) {
    const ssize_t n = ::recv(fd_, out + got, size - got, 0);
    if (n > 0) {
      got += static_cast<size_t>(n);
      continue;
    }
    if (n == 0) return Error(fmt::format("{} closed the stream", address_));
    if (errno == EAGAIN || errno == EWOULDBLOCK || errno == EINTR) {
      if (!waitFor(fd_, POLLIN, deadline_us)) {
        *timed_out = true;
        return Error("timed out");
      }
      continue;
    }
    return Error(fmt::format("receive from {}: {}", address_, std::strerror(errno)));
  }
  return {};
}

Status BlockingFramedClient::receiveUntil(google::protobuf::MessageLite& message,
                                          int64_t deadline_us, std::chrono::milliseconds timeout) {
  if (fd_ < 0) return Error(fmt::format("stream to {} is closed", address_));
  bool timed_out = false;
  auto failed = [&](const Status& s) -> Status {
    close();
    if (timed_out) {
      return Error(fmt::format("no response from {} within {} ms", address_, timeout.count()));
    }
    return s;
  };
  uint8_t header[kFrameHeaderBytes];
  if (auto s = readExactly(reinterpret_cast<std::byte*>(header), sizeof(header), deadline_us,
                           &timed_out);
      !s) {
    return failed(s);
  }
  const uint32_t length = decodeFrameHeader(header);
  if (length > max_message_bytes_) {
    close();
    return Error(fmt::format("{} sent a length prefix of {} bytes, over the limit of {}", address_,
                             length, max_message_bytes_));
  }
  std::string body(length, '\0');
  if (auto s =
          readExactly(reinterpret_cast<std::byte*>(body.data()), length, deadline_us, &timed_out);
      !s) {
    return failed(s);
  }
  if (!message.ParseFromString(body)) {
    return Error(
        fmt::format("message from {} does not parse as {}", address_, message.GetTypeName()));
  }
  return {};
}

}  // namespace metawall::net

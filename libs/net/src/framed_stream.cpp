// FramedConnection, connectFramed and FramedListener: the libevent side of framed streams.
#include "metawall/net/framed_stream.h"

#include <event2/buffer.h>
#include <event2/bufferevent.h>
#include <event2/event.h>
#include <event2/listener.h>
#include <fcntl.h>
#include <google/protobuf/message_lite.h>
#include <netinet/in.h>
#include <netinet/tcp.h>
#include <sys/socket.h>
#include <sys/stat.h>
#include <unistd.h>

#include <fmt/format.h>
#include <algorithm>
#include <cerrno>
#include <cstring>

#include "acceptor.h"
#include "framing.h"
#include "metawall/core/log.h"

namespace metawall::net {

using core::Error;
using core::Result;

namespace {

// Largest read or write one bufferevent pass does: big frames (fragments of a tile) move in few
// system calls, and one busy stream still cannot starve the loop for long.
constexpr ssize_t kMaxSingleIo = 256 << 10;

core::RateLimitedLog& streamLog() {
  // One per thread, i.e. per loop: RateLimitedLog is not thread-safe.
  static thread_local core::RateLimitedLog log(2.0, 10.0);
  return log;
}

// A read callback from the loop even below the read watermark (two flag enums of libevent's).
constexpr int kTriggerDeferredIgnoringWatermarks =
    static_cast<int>(BEV_TRIG_IGNORE_WATERMARKS) | static_cast<int>(BEV_OPT_DEFER_CALLBACKS);

void setNoDelay(int fd) {
  const int one = 1;
  setsockopt(fd, IPPROTO_TCP, TCP_NODELAY, &one, sizeof(one));
}

}  // namespace

std::string_view closeReasonName(CloseReason reason) {
  switch (reason) {
    case CloseReason::kPeerClosed:
      return "peer_closed";
    case CloseReason::kTruncated:
      return "truncated";
    case CloseReason::kFraming:
      return "framing";
    case CloseReason::kTimeout:
      return "timeout";
    case CloseReason::kSlowReader:
      return "slow_reader";
    case CloseReason::kError:
      return "error";
  }
  return "error";  // not reached: every enumerator is handled above
}

// ---------------------------------------------------------------------------------------------
// FramedConnection

FramedConnection::FramedConnection(bufferevent* bev, std::string peer, FramedOptions options,
                                   bool is_tcp)
    : bev_(bev),
      peer_(std::move(peer)),
      options_(options),
      is_tcp_(is_tcp),
      alive_(std::make_shared<bool>(true)) {
  bufferevent_setcb(bev_, &FramedConnection::onRead, &FramedConnection::onWrite,
                    &FramedConnection::onEvent, this);
  bufferevent_set_max_single_read(bev_, kMaxSingleIo);
  bufferevent_set_max_single_write(bev_, kMaxSingleIo);
  bufferevent_priority_set(bev_, static_cast<int>(options_.priority));
  bufferevent_setwatermark(bev_, EV_WRITE, options_.high_water_bytes / 2, 0);
  bufferevent_enable(bev_, EV_WRITE);
}

FramedConnection::~FramedConnection() {
  *alive_ = false;
  release();
}

void FramedConnection::release() {
  if (bev_ != nullptr) bufferevent_free(bev_);
  bev_ = nullptr;
  slot_.reset();
}

void FramedConnection::applyTimeouts() {
  if (bev_ == nullptr) return;
  if (options_.idle_timeout.count() <= 0) {
    bufferevent_set_timeouts(bev_, nullptr, nullptr);
    return;
  }
  // A read timeout: libevent arms it while reading is enabled and restarts it on every read.
  const timeval tv{static_cast<time_t>(options_.idle_timeout.count() / 1000),
                   static_cast<suseconds_t>((options_.idle_timeout.count() % 1000) * 1000)};
  bufferevent_set_timeouts(bev_, &tv, nullptr);
}

bool FramedConnection::overBudget(size_t frame_bytes) {
  if (options_.max_pending_bytes == 0) return false;
  const size_t pending = pendingBytes();
  if (pending + frame_bytes <= options_.max_pending_bytes) return false;
  // Not from inside the send: the owner may be walking its streams (a grant to every renderer).
  doomed_ = true;
  doom_ = StreamClosed{CloseReason::kSlowReader,
                       fmt::format("the peer does not read: {} bytes are unsent, and {} more "
                                   "would exceed the output budget of {} bytes",
                                   pending, frame_bytes, options_.max_pending_bytes)};
  evbuffer* out = bufferevent_get_output(bev_);
  // Lets go of the backlog (and shared bytes) now. A socket bufferevent freezes the start of its
  // output buffer for everyone but its own writes.
  evbuffer_unfreeze(out, 1);
  evbuffer_drain(out, evbuffer_get_length(out));
  evbuffer_freeze(out, 1);
  bufferevent_disable(bev_, EV_READ | EV_WRITE);
  bufferevent_trigger_event(bev_, BEV_EVENT_ERROR, BEV_OPT_DEFER_CALLBACKS);
  return true;
}

void FramedConnection::setCallbacks(FramedCallbacks callbacks) {
  callbacks_ = std::move(callbacks);
  have_callbacks_ = true;
  applyReadState();
  // Bytes that arrived before the callbacks did are delivered from the loop, not from here.
  if (bev_ != nullptr && evbuffer_get_length(bufferevent_get_input(bev_)) > 0) {
    bufferevent_trigger(bev_, EV_READ, kTriggerDeferredIgnoringWatermarks);
  }
}

void FramedConnection::applyReadState() {
  if (bev_ == nullptr || doomed_) return;
  if (have_callbacks_ && connected_ && !reading_paused_) {
    bufferevent_enable(bev_, EV_READ);
  } else {
    bufferevent_disable(bev_, EV_READ);
  }
}

void FramedConnection::pauseReading() {
  reading_paused_ = true;
  applyReadState();
}

void FramedConnection::resumeReading() {
  reading_paused_ = false;
  applyReadState();
  if (bev_ != nullptr && have_callbacks_ && evbuffer_get_length(bufferevent_get_input(bev_)) > 0) {
    bufferevent_trigger(bev_, EV_READ, kTriggerDeferredIgnoringWatermarks);
  }
}

size_t FramedConnection::pendingBytes() const {
  return bev_ == nullptr ? 0 : evbuffer_get_length(bufferevent_get_output(bev_));
}

bool FramedConnection::send(const google::protobuf::MessageLite& message) {
  if (!isOpen()) return false;
  const size_t size = message.ByteSizeLong();
  if (size > options_.max_message_bytes) {
    streamLog().log(core::LogLevel::kWarn,
                    fmt::format("stream to {}: not sending a {} of {} bytes: over the limit of {}",
                                peer_, message.GetTypeName(), size, options_.max_message_bytes));
    return false;
  }
  if (overBudget(kFrameHeaderBytes + size)) return false;
  evbuffer* out = bufferevent_get_output(bev_);
  evbuffer_iovec vec{};
  // One vector: the space is contiguous, so the message serializes in place behind its prefix.
  if (evbuffer_reserve_space(out, static_cast<ev_ssize_t>(kFrameHeaderBytes + size), &vec, 1) !=
      1) {
    streamLog().log(core::LogLevel::kWarn,
                    fmt::format("stream to {}: cannot reserve {} bytes", peer_, size));
    return false;
  }
  auto* p = static_cast<uint8_t*>(vec.iov_base);
  encodeFrameHeader(static_cast<uint32_t>(size), p);
  message.SerializeWithCachedSizesToArray(p + kFrameHeaderBytes);
  vec.iov_len = kFrameHeaderBytes + size;
  evbuffer_commit_space(out, &vec, 1);
  ++stats_.messages_sent;
  stats_.bytes_sent += vec.iov_len;
  if (pendingBytes() > options_.high_water_bytes) above_high_water_ = true;
  return true;
}

bool FramedConnection::sendBytes(std::span<const std::byte> message) {
  return sendShared(message, nullptr);
}

bool FramedConnection::sendShared(std::span<const std::byte> message,
                                  std::shared_ptr<const void> owner) {
  if (!isOpen()) return false;
  if (message.size() > options_.max_message_bytes) {
    streamLog().log(core::LogLevel::kWarn,
                    fmt::format("stream to {}: not sending {} bytes: over the limit of {}", peer_,
                                message.size(), options_.max_message_bytes));
    return false;
  }
  if (overBudget(kFrameHeaderBytes + message.size())) return false;
  uint8_t header[kFrameHeaderBytes];
  encodeFrameHeader(static_cast<uint32_t>(message.size()), header);
  evbuffer* out = bufferevent_get_output(bev_);
  ++stats_.messages_sent;
  stats_.bytes_sent += kFrameHeaderBytes + message.size();
  size_t header_written = 0;
  if (options_.write_at_once && connected_ && evbuffer_get_length(out) == 0) {
    const size_t written = writeAtOnce(header, message);
    header_written = std::min(written, sizeof(header));
    message = message.subspan(written - header_written);
    if (header_written == sizeof(header) && message.empty()) return true;
  }
  if (evbuffer_add(out, header + header_written, sizeof(header) - header_written) != 0) {
    return false;
  }
  if (owner == nullptr) {
    if (evbuffer_add(out, message.data(), message.size()) != 0) return false;
  } else {
    // The buffer refers to the caller's bytes; its cleanup (after the write, or when the buffer
    // is freed with the connection) lets go of the owner.
    auto* held = new std::shared_ptr<const void>(std::move(owner));
    const auto release = [](const void*, size_t, void* arg) {
      delete static_cast<std::shared_ptr<const void>*>(arg);
    };
    if (evbuffer_add_reference(out, message.data(), message.size(), release, held) != 0) {
      delete held;
      return false;
    }
  }
  if (pendingBytes() > options_.high_water_bytes) above_high_water_ = true;
  return true;
}

size_t FramedConnection::writeAtOnce(std::span<const uint8_t> header,
                                     std::span<const std::byte> message) {
  iovec iov[2] = {{const_cast<uint8_t*>(header.data()), header.size()},
                  {const_cast<std::byte*>(message.data()), message.size()}};
  msghdr msg{};
  msg.msg_iov = iov;
  msg.msg_iovlen = 2;
  // Nothing written on a full socket or an error: the frame is queued, and the bufferevent's
  // own write reports the error through on_closed as for any other write.
  const ssize_t n = ::sendmsg(bufferevent_getfd(bev_), &msg, MSG_NOSIGNAL | MSG_DONTWAIT);
  return n > 0 ? static_cast<size_t>(n) : 0;
}

void FramedConnection::close(std::string_view reason) {
  if (bev_ == nullptr) return;
  MW_DEBUG("stream {}: closed: {}", peer_, reason);
  release();
}

void FramedConnection::fail(CloseReason reason, std::string detail, bool warn) {
  if (bev_ == nullptr) return;
  if (warn) {
    streamLog().log(core::LogLevel::kWarn, fmt::format("stream {}: closing: {}", peer_, detail));
  } else {
    MW_DEBUG("stream {}: {}", peer_, detail);
  }
  release();
  // Last: the owner may destroy this connection from on_closed.
  if (callbacks_.on_closed) {
    auto on_closed = callbacks_.on_closed;
    on_closed(StreamClosed{reason, std::move(detail)});
  }
}

void FramedConnection::onRead(bufferevent*, void* self) {
  static_cast<FramedConnection*>(self)->processInput();
}

void FramedConnection::processInput() {
  const std::shared_ptr<bool> alive = alive_;
  while (bev_ != nullptr && !doomed_ && !reading_paused_) {
    evbuffer* in = bufferevent_get_input(bev_);
    const size_t available = evbuffer_get_length(in);
    size_t want = kFrameHeaderBytes;
    if (available >= kFrameHeaderBytes) {
      uint8_t header[kFrameHeaderBytes];
      evbuffer_copyout(in, header, sizeof(header));
      const uint32_t length = decodeFrameHeader(header);
      const uint32_t limit = options_.max_incoming_bytes > 0
                                 ? std::min(options_.max_incoming_bytes, options_.max_message_bytes)
                                 : options_.max_message_bytes;
      if (length > limit) {
        fail(CloseReason::kFraming,
             fmt::format("length prefix of {} bytes exceeds the limit of {} bytes", length, limit),
             true);
        return;
      }
      want = kFrameHeaderBytes + static_cast<size_t>(length);
      if (available >= want) {
        const auto* frame = reinterpret_cast<const std::byte*>(evbuffer_pullup(in, want));
        ++stats_.messages_received;
        stats_.bytes_received += want;
        if (callbacks_.on_message) {
          callbacks_.on_message(std::span<const std::byte>(frame + kFrameHeaderBytes, length));
          if (!*alive || bev_ == nullptr) return;  // destroyed or closed by the callback
        }
        evbuffer_drain(bufferevent_get_input(bev_), want);
        continue;
      }
    }
    // Wait for the rest of this frame without a callback per read.
    const size_t low = want > kFrameHeaderBytes ? want : 0;
    if (low != read_low_water_) {
      bufferevent_setwatermark(bev_, EV_READ, low, 0);
      read_low_water_ = low;
    }
    return;
  }
}

void FramedConnection::onWrite(bufferevent*, void* self) {
  auto* c = static_cast<FramedConnection*>(self);
  if (c->above_high_water_ && c->pendingBytes() <= c->options_.high_water_bytes / 2) {
    c->above_high_water_ = false;
    if (c->callbacks_.on_drained) c->callbacks_.on_drained();
  }
}

void FramedConnection::onEvent(bufferevent*, short what, void* self) {
  auto* c = static_cast<FramedConnection*>(self);
  const int err = EVUTIL_SOCKET_ERROR();
  if (c->doomed_) {
    // A budget closed the stream (overBudget); this is its report from the loop.
    StreamClosed doom = std::move(c->doom_);
    c->fail(doom.reason, std::move(doom.detail), true);
    return;
  }
  if ((what & BEV_EVENT_CONNECTED) != 0) {
    if (!c->connect_error_.empty()) return;  // the failure event follows
    c->connected_ = true;
    c->applyTimeouts();
    c->applyReadState();
    if (c->callbacks_.on_connected) c->callbacks_.on_connected();
    return;
  }
  if (!c->connected_) {
    std::string why =
        !c->connect_error_.empty() ? c->connect_error_
        : (what & BEV_EVENT_TIMEOUT) != 0
            ? fmt::format("timed out after {} ms", c->options_.connect_timeout.count())
        : (what & BEV_EVENT_EOF) != 0 ? std::string("peer closed the stream")
                                      : std::string(std::strerror(err));
    c->fail(CloseReason::kError, fmt::format("connect to {} failed: {}", c->peer_, why), false);
    return;
  }
  if ((what & BEV_EVENT_EOF) != 0) {
    evbuffer* in = bufferevent_get_input(c->bev_);
    const size_t pending = evbuffer_get_length(in);
    if (pending == 0) {
      c->fail(CloseReason::kPeerClosed, "peer closed the stream", false);
      return;
    }
    std::string total = "?";
    if (pending >= kFrameHeaderBytes) {
      uint8_t header[kFrameHeaderBytes];
      evbuffer_copyout(in, header, sizeof(header));
      total = std::to_string(kFrameHeaderBytes + static_cast<size_t>(decodeFrameHeader(header)));
    }
    c->fail(CloseReason::kTruncated,
            fmt::format("peer closed the stream in the middle of a frame ({} of {} bytes)", pending,
                        total),
            true);
    return;
  }
  if ((what & BEV_EVENT_TIMEOUT) != 0) {
    c->fail(CloseReason::kTimeout,
            (what & BEV_EVENT_READING) != 0
                ? fmt::format("received nothing for {} ms", c->options_.idle_timeout.count())
                : std::string("timed out"),
            true);
    return;
  }
  c->fail(CloseReason::kError,
          fmt::format("{} failed: {}", (what & BEV_EVENT_READING) != 0 ? "read" : "write",
                      std::strerror(err)),
          err != ECONNRESET && err != EPIPE);
}

// ---------------------------------------------------------------------------------------------
// connectFramed

Result<std::unique_ptr<FramedConnection>> connectFramed(EventLoop& loop, std::string_view address,
                                                        FramedCallbacks callbacks,
                                                        FramedOptions options) {
  auto parsed = parseAddress(address);
  if (!parsed) return parsed.error();
  return connectFramed(loop, *parsed, std::move(callbacks), options);
}

Result<std::unique_ptr<FramedConnection>> connectFramed(EventLoop& loop, const Address& address,
                                                        FramedCallbacks callbacks,
                                                        FramedOptions options) {
  const std::string text = formatAddress(address);
  auto where = resolveAddress(address);
  if (!where) return where.error().context("connect " + text);
  const bool is_tcp = where->family() != AF_UNIX;
  const int fd = ::socket(where->family(), SOCK_STREAM | SOCK_NONBLOCK | SOCK_CLOEXEC, 0);
  if (fd < 0) return Error(fmt::format("connect {}: socket: {}", text, std::strerror(errno)));
  if (is_tcp) setNoDelay(fd);
  const int rc = ::connect(fd, where->get(), where->length());
  const int err = errno;
  bufferevent* bev = bufferevent_socket_new(loop.base(), fd, BEV_OPT_CLOSE_ON_FREE);
  if (bev == nullptr) {
    ::close(fd);
    return Error(fmt::format("connect {}: cannot create a bufferevent", text));
  }
  std::unique_ptr<FramedConnection> c(
      new FramedConnection(bev, is_tcp ? where->toString() : text, options, is_tcp));
  c->setCallbacks(std::move(callbacks));
  if (rc == 0) {
    // Connected at once (usual for UNIX sockets): still report it from the loop.
    bufferevent_trigger_event(bev, BEV_EVENT_CONNECTED, BEV_OPT_DEFER_CALLBACKS);
  } else if (err == EINPROGRESS) {
    const timeval tv{static_cast<time_t>(options.connect_timeout.count() / 1000),
                     static_cast<suseconds_t>((options.connect_timeout.count() % 1000) * 1000)};
    bufferevent_set_timeouts(bev, nullptr, &tv);
    // With the fd set and no address, libevent only waits for the connect in progress.
    if (bufferevent_socket_connect(bev, nullptr, 0) != 0) {
      c->connect_error_ = "cannot wait for the connection";
      bufferevent_trigger_event(bev, BEV_EVENT_ERROR, BEV_OPT_DEFER_CALLBACKS);
    }
  } else {
    c->connect_error_ = std::strerror(err);
    bufferevent_disable(bev, EV_READ | EV_WRITE);
    bufferevent_trigger_event(bev, BEV_EVENT_ERROR, BEV_OPT_DEFER_CALLBACKS);
  }
  return c;
}

// ---------------------------------------------------------------------------------------------
// FramedListener

FramedListener::FramedListener(EventLoop& loop, AcceptCallback on_accept, FramedOptions options)
    : loop_(loop), on_accept_(std::move(on_accept)), options_(options) {}

Result<std::unique_ptr<FramedListener>> FramedListener::listen(EventLoop& loop,
                                                               std::string_view address,
                                                               AcceptCallback on_accept,
                                                               FramedOptions options,
                                                               ListenerOptions limits) {
  auto parsed = parseAddress(address);
  if (!parsed) return parsed.error().context("listen");
  const std::string text = formatAddress(*parsed);
  auto where = resolveAddress(*parsed);
  if (!where) return where.error().context("listen " + text);
  const auto* unix_address = std::get_if<UnixAddress>(&*parsed);

  if (unix_address != nullptr) {
    struct stat st {};
    if (lstat(unix_address->path.c_str(), &st) == 0) {
      if (!S_ISSOCK(st.st_mode)) {
        return Error(fmt::format("listen {}: the path exists and is not a socket", text));
      }
      // A socket file is stale when nothing accepts on it any more (its daemon died).
      const int probe = ::socket(AF_UNIX, SOCK_STREAM | SOCK_NONBLOCK | SOCK_CLOEXEC, 0);
      const bool live = probe >= 0 && (::connect(probe, where->get(), where->length()) == 0 ||
                                       errno == EAGAIN || errno == EINPROGRESS);
      if (probe >= 0) ::close(probe);
      if (live) return Error(fmt::format("listen {}: another process is listening there", text));
      if (unlink(unix_address->path.c_str()) != 0 && errno != ENOENT) {
        return Error(fmt::format("listen {}: cannot remove the stale socket: {}", text,
                                 std::strerror(errno)));
      }
      MW_INFO("listen {}: removed a stale socket file", text);
    }
  }

  const int fd = ::socket(where->family(), SOCK_STREAM | SOCK_NONBLOCK | SOCK_CLOEXEC, 0);
  if (fd < 0) return Error(fmt::format("listen {}: socket: {}", text, std::strerror(errno)));
  if (unix_address == nullptr) {
    // A restarted daemon must get its port back while old connections sit in TIME_WAIT.
    const int one = 1;
    setsockopt(fd, SOL_SOCKET, SO_REUSEADDR, &one, sizeof(one));
  }
  if (::bind(fd, where->get(), where->length()) != 0 || ::listen(fd, 128) != 0) {
    const int e = errno;
    ::close(fd);
    return Error(fmt::format("listen {}: {}", text, std::strerror(e)));
  }

  std::unique_ptr<FramedListener> l(new FramedListener(loop, std::move(on_accept), options));
  socklen_t len = SocketAddress::capacity();
  getsockname(fd, l->local_.mutableGet(), &len);
  l->local_.setLength(len);
  if (unix_address != nullptr) {
    l->unix_path_ = unix_address->path;
    struct stat st {};
    if (stat(l->unix_path_.c_str(), &st) == 0) l->unix_inode_ = st.st_ino;
  }
  FramedListener* raw = l.get();
  auto acceptor =
      Acceptor::create(loop, fd, l->localAddress(), std::move(limits),
                       [raw](int client, const sockaddr* addr, int addr_len, AcceptSlot slot) {
                         raw->onAccept(client, addr, addr_len, std::move(slot));
                       });
  if (!acceptor) return acceptor.error().context("listen " + text);
  l->acceptor_ = std::move(*acceptor);
  return l;
}

FramedListener::~FramedListener() {
  acceptor_.reset();
  if (!unix_path_.empty()) {
    // Remove the file only if it is still ours: a successor may have replaced it.
    struct stat st {};
    if (lstat(unix_path_.c_str(), &st) == 0 && S_ISSOCK(st.st_mode) && st.st_ino == unix_inode_) {
      unlink(unix_path_.c_str());
    }
  }
}

std::string FramedListener::localAddress() const {
  if (!unix_path_.empty()) return "unix:" + unix_path_;
  return "tcp:" + local_.toString();
}

uint64_t FramedListener::accepted() const {
  return acceptor_->stats().accepted;
}
const ListenerStats& FramedListener::stats() const {
  return acceptor_->stats();
}
size_t FramedListener::openConnections() const {
  return acceptor_->open();
}

void FramedListener::onAccept(int fd, const sockaddr* addr, int len, AcceptSlot slot) {
  const bool is_tcp =
      addr != nullptr && (addr->sa_family == AF_INET || addr->sa_family == AF_INET6);
  if (is_tcp) setNoDelay(fd);
  bufferevent* bev = bufferevent_socket_new(loop_.base(), fd, BEV_OPT_CLOSE_ON_FREE);
  if (bev == nullptr) {
    ::close(fd);
    streamLog().log(core::LogLevel::kWarn,
                    fmt::format("{}: cannot create a bufferevent", localAddress()));
    return;
  }
  const std::string peer =
      is_tcp ? SocketAddress(addr, static_cast<socklen_t>(len)).toString() : localAddress();
  std::unique_ptr<FramedConnection> c(new FramedConnection(bev, peer, options_, is_tcp));
  c->connected_ = true;
  c->slot_ = std::move(slot);
  c->applyTimeouts();
  on_accept_(std::move(c));
}

PriorityBudget::PriorityBudget(EventLoop& loop, size_t budget,
                               std::function<FramedConnection*(uint64_t id)> find)
    : budget_(std::max<size_t>(budget, 1)), find_(std::move(find)), resume_(loop, [this] {
        // Normal-priority work that was ready has had its turn.
        spent_ = 0;
        std::vector<uint64_t> ids;
        ids.swap(paused_);
        for (uint64_t id : ids) {
          if (FramedConnection* c = find_(id)) c->resumeReading();
        }
      }) {}

void PriorityBudget::served(uint64_t id) {
  if (++spent_ < budget_) return;
  if (FramedConnection* c = find_(id)) {
    c->pauseReading();
    paused_.push_back(id);
    ++pauses_;
  }
  if (!resume_.active()) resume_.start(std::chrono::microseconds(0));
}

}  // namespace metawall::net

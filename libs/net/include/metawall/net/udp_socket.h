// A bound UDP socket on a loop, for handheld ingest (docs/ARCHITECTURE.md data flow step 1).
// Readiness drains the socket with recvmmsg(2) in batches into buffers allocated once, so that a
// burst of small packets costs a few system calls, not one per packet, and no allocation per
// packet.
#pragma once

#include <cstddef>
#include <cstdint>
#include <functional>
#include <memory>
#include <span>
#include <string_view>
#include <vector>

#include "metawall/core/result.h"
#include "metawall/net/address.h"
#include "metawall/net/event_loop.h"

namespace metawall::net {

struct UdpOptions {
  // Datagrams received per recvmmsg call.
  size_t batch_size = 64;
  // Batches one readiness event may drain before the loop gets to its other events; the socket
  // stays readable, so the rest comes on the next pass. Fewer: other events wait less behind a
  // burst of datagrams, for a few more trips through the loop.
  int max_batches_per_wakeup = 16;
  // Bytes kept of each datagram; a longer one is delivered cut to this size and flagged truncated.
  size_t max_datagram_bytes = 2048;
  // Requested kernel receive buffer (SO_RCVBUFFORCE when privileged, else SO_RCVBUF, which the
  // kernel caps at net.core.rmem_max). Absorbs bursts while the loop is busy.
  int receive_buffer_bytes = 8 << 20;
};

// One received datagram, valid only during the callback: `data` points into the socket's own
// buffers, which the next batch overwrites. Copy what must outlive the call.
struct Datagram {
  std::span<const std::byte> data;
  const SocketAddress& source;
  // The datagram was longer than max_datagram_bytes; `data` holds its first bytes and
  // `original_size` its real length. Callers count and drop these (docs/ARCHITECTURE.md: bad
  // network input is dropped and counted).
  bool truncated;
  size_t original_size;
};

class UdpSocket {
 public:
  using DatagramCallback = std::function<void(const Datagram& datagram)>;

  struct Stats {
    uint64_t datagrams = 0;      // delivered to the callback, truncated ones included
    uint64_t truncated = 0;      // of which truncated
    uint64_t batches = 0;        // recvmmsg calls that returned at least one datagram
    uint64_t largest_batch = 0;  // most datagrams one recvmmsg call returned
    uint64_t receive_errors = 0;
  };

  // Binds "HOST:PORT" (IPv4, or IPv6 as "[::1]:PORT"; port 0 lets the kernel pick) as a
  // non-blocking socket and starts delivering datagrams to `callback` on the loop thread. The
  // callback must not destroy the socket. Errors say what failed: "bind 127.0.0.1:9: ...".
  static core::Result<std::unique_ptr<UdpSocket>> bind(EventLoop& loop, std::string_view host_port,
                                                       DatagramCallback callback,
                                                       UdpOptions options = {});
  ~UdpSocket();
  UdpSocket(const UdpSocket&) = delete;
  UdpSocket& operator=(const UdpSocket&) = delete;

  uint16_t localPort() const { return local_.port(); }
  const SocketAddress& localAddress() const { return local_; }
  // The receive buffer the kernel granted (getsockopt SO_RCVBUF; Linux reports twice the
  // requested size for its bookkeeping).
  int receiveBufferBytes() const;

  // Sends one datagram without blocking. Fails with the errno text when the kernel refuses it
  // (EAGAIN when the send buffer is full: UDP callers drop, they do not queue). `destination`
  // must be of the socket's family.
  core::Status sendTo(std::span<const std::byte> data, const SocketAddress& destination);

  const Stats& stats() const { return stats_; }
  int fd() const { return fd_; }

 private:
  UdpSocket(int fd, SocketAddress local, DatagramCallback callback, const UdpOptions& options);
  void drain();

  int fd_ = -1;
  SocketAddress local_;
  DatagramCallback callback_;
  UdpOptions options_;
  std::unique_ptr<FdWatcher> watcher_;
  // Storage for one batch: batch_size buffers of max_datagram_bytes, plus per-message headers.
  std::vector<std::byte> buffers_;
  std::vector<SocketAddress> sources_;
  struct Headers;
  std::unique_ptr<Headers> headers_;
  Stats stats_;
};

}  // namespace metawall::net

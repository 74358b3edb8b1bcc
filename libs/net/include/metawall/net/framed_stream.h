// Length-prefixed protobuf streams between daemons (docs/ARCHITECTURE.md "Interfaces that stay
// stable": streams between daemons are length-prefixed protobuf messages), over TCP or UNIX
// sockets.
//
// Frame format: a 4-byte little-endian unsigned length N, then N bytes of one serialized
// message. N = 0 is a valid frame: it is how an all-default message serializes (e.g. an empty
// v1::StreamMessage), so it is delivered as an empty span. N above the stream's
// max_message_bytes (64 MiB by default) cannot be a message of ours: the stream is closed with a
// reason, since nothing after it could be framed again. That is also how most garbage (an HTTP
// request, random bytes) ends a stream: its first four bytes read as a huge length.
//
// Budgets (FramedOptions, all off by default): a peer that does not read must not make us buffer
// without bound (max_pending_bytes), a peer that says nothing must not hold a stream forever
// (idle_timeout), and a listener takes at most so many connections at once and backs off when
// descriptors run out (ListenerOptions, accept_limits.h).
//
// Threads: FramedConnection, FramedListener and Reconnector belong to their loop's thread
// (see event_loop.h); their callbacks run there. BlockingFramedClient needs no loop and belongs
// to whichever thread uses it.
#pragma once

#include <chrono>
#include <cstddef>
#include <cstdint>
#include <functional>
#include <memory>
#include <random>
#include <span>
#include <string>
#include <string_view>
#include <vector>

#include "metawall/core/result.h"
#include "metawall/net/accept_limits.h"
#include "metawall/net/address.h"
#include "metawall/net/event_loop.h"

struct bufferevent;

namespace google::protobuf {
class MessageLite;
}

namespace metawall::net {

class Acceptor;

inline constexpr uint32_t kFrameHeaderBytes = 4;

// Why a stream ended without its owner asking (FramedCallbacks::on_closed).
enum class CloseReason {
  kPeerClosed,  // the peer closed the stream cleanly, between frames
  kTruncated,   // the peer closed the stream in the middle of a frame
  kFraming,     // a length prefix above max_message_bytes: nothing after it can be framed
  kTimeout,     // the stream timed out (FramedOptions::idle_timeout, connect_timeout)
  // A send would have taken the unsent backlog above FramedOptions::max_pending_bytes: the peer
  // does not read what it is sent.
  kSlowReader,
  // Anything else: a read or write failed (a reset included), or an outgoing connect failed
  // (its detail says which; Reconnector reports only losses of established streams).
  kError,
};

// The reason's metric label: "peer_closed", "truncated", "framing", "timeout", "slow_reader" or
// "error".
// Daemons count closed streams under these, so they must not change.
std::string_view closeReasonName(CloseReason reason);

// What on_closed receives: the reason, for counting and branching, and a sentence for the log
// ("peer closed the stream in the middle of a frame (7 of 12 bytes)"), never to be parsed.
struct StreamClosed {
  CloseReason reason = CloseReason::kError;
  std::string detail;
};
inline constexpr uint32_t kDefaultMaxMessageBytes = 64u << 20;

struct FramedOptions {
  // Largest message accepted or sent; a bigger length prefix closes the stream.
  uint32_t max_message_bytes = kDefaultMaxMessageBytes;
  // Largest message accepted from the peer where it must be smaller than what is sent (0: the
  // same as max_message_bytes): a query server answers megabytes to requests of a few bytes,
  // and a stranger must not make it buffer a megabyte request it would refuse anyway.
  uint32_t max_incoming_bytes = 0;
  // Output backpressure: above this many unsent bytes aboveHighWater() is true; on_drained
  // fires once the backlog falls to half of it again. send() never drops: the caller decides
  // (a renderer skips a frame rather than queue it behind older ones).
  size_t high_water_bytes = 16u << 20;
  // An outgoing connection that is not established within this time fails.
  std::chrono::milliseconds connect_timeout{5000};
  // The loop priority of the connection's reads and writes (event_loop.h).
  Priority priority = Priority::kNormal;
  // sendBytes/sendShared write to the socket at once when nothing is queued before them, and
  // queue only what the socket did not take. A request-response server answers within the
  // request's callback instead of a loop pass later (an epoll_wait and two epoll_ctl calls
  // fewer per answer).
  bool write_at_once = false;
  // Output budget (0 = none): a send that would take the unsent backlog (pendingBytes(), the
  // new frame included) above this many bytes queues nothing, returns false and closes the
  // stream, dropping what was queued; on_closed follows from the loop, never from inside the
  // send, with CloseReason::kSlowReader. Size it well above what a healthy peer can have
  // waiting (the largest message times the messages in flight, with slack), and above
  // high_water_bytes where the owner uses backpressure.
  size_t max_pending_bytes = 0;
  // Idle timeout (0 = none): a connected stream from which nothing arrived for this long is
  // closed with CloseReason::kTimeout. It runs only while the stream reads: a stream whose
  // owner paused reading (or has not set its callbacks yet) does not time out.
  std::chrono::milliseconds idle_timeout{0};
};

// Callbacks of one connection; each runs on the loop thread and may be empty. Any of them may
// close or destroy the connection.
struct FramedCallbacks {
  // One complete message, without its prefix. The span points into the connection's input
  // buffer and is valid only during the call; the caller parses it into its message type (and,
  // on a parse failure, counts it and closes the stream).
  std::function<void(std::span<const std::byte> message)> on_message;
  // The stream ended without the owner asking: the peer closed or reset it, a read or write
  // failed, the framing was violated, a budget of FramedOptions was exceeded, or an outgoing
  // connect failed. Called at most once; the connection is closed by then (sends fail) and the
  // owner may destroy it. Not called by close().
  std::function<void(const StreamClosed& closed)> on_closed;
  // An outgoing connection is established (connectFramed, Reconnector only).
  std::function<void()> on_connected;
  // The output backlog fell to high_water_bytes / 2 after having exceeded high_water_bytes.
  std::function<void()> on_drained;
};

// One framed stream over a connected (or connecting) socket, built on a bufferevent. Owns the
// socket: destroying the connection closes it at once, dropping unsent output, without calling
// on_closed.
class FramedConnection {
 public:
  struct Stats {
    uint64_t messages_received = 0;
    uint64_t messages_sent = 0;
    uint64_t bytes_received = 0;  // frame bytes, prefixes included
    uint64_t bytes_sent = 0;      // frame bytes queued, prefixes included
  };

  ~FramedConnection();
  FramedConnection(const FramedConnection&) = delete;
  FramedConnection& operator=(const FramedConnection&) = delete;

  // Sets the callbacks and starts reading (unless reading is paused). A connection from a
  // FramedListener reads nothing until this is called, so the accept callback may hand the
  // connection on before choosing its callbacks; nothing is lost meanwhile.
  void setCallbacks(FramedCallbacks callbacks);

  // Serializes `message` straight into the output buffer behind its prefix (no intermediate
  // copy) and returns true. Returns false, queueing nothing, when the connection is closed or
  // the message exceeds max_message_bytes (logged, rate-limited), or when the frame would take
  // the backlog over max_pending_bytes (the stream is then closed as kSlowReader). On a connection
  // still connecting, the frame waits in the buffer until the connection is established.
  bool send(const google::protobuf::MessageLite& message);
  // The same for a message already serialized by the caller.
  bool sendBytes(std::span<const std::byte> message);
  // The same without copying the message: the output buffer refers to `message`, which `owner`
  // keeps alive until it has been written (or the connection is gone). With write_at_once, what
  // the socket takes at once is written before this returns.
  bool sendShared(std::span<const std::byte> message, std::shared_ptr<const void> owner);

  // The largest message accepted or sent from now on (FramedOptions::max_message_bytes at
  // first): a daemon keeps it small while a stream has not proved who it is, so that a stranger
  // cannot make it buffer a large message it would refuse anyway.
  void setMaxMessageBytes(uint32_t bytes) { options_.max_message_bytes = bytes; }
  uint32_t maxMessageBytes() const { return options_.max_message_bytes; }

  // Bytes queued for the peer but not yet written to the socket.
  size_t pendingBytes() const;
  bool aboveHighWater() const { return pendingBytes() > options_.high_water_bytes; }

  // Stops or resumes reading from the socket (the kernel buffers, then TCP flow control pushes
  // back on the peer). Messages already received but not delivered are delivered on resume.
  void pauseReading();
  void resumeReading();

  // Closes the socket now, dropping unsent output; on_closed is not called. `reason` is logged
  // at debug level. Idempotent.
  void close(std::string_view reason);

  // False from the moment a budget closed the stream, although on_closed comes a loop pass later.
  bool isOpen() const { return bev_ != nullptr && !doomed_; }
  bool isConnected() const { return isOpen() && connected_; }
  // The peer as "127.0.0.1:5000", "[::1]:5000" or "unix:/path", for logs.
  const std::string& peer() const { return peer_; }
  const Stats& stats() const { return stats_; }
  const FramedOptions& options() const { return options_; }

 private:
  friend class FramedListener;
  friend core::Result<std::unique_ptr<FramedConnection>> connectFramed(EventLoop&, const Address&,
                                                                       FramedCallbacks,
                                                                       FramedOptions);
  FramedConnection(bufferevent* bev, std::string peer, FramedOptions options, bool is_tcp);

  static void onRead(bufferevent*, void* self);
  static void onWrite(bufferevent*, void* self);
  static void onEvent(bufferevent*, short what, void* self);
  void processInput();
  void fail(CloseReason reason, std::string detail, bool warn);
  // Frees the bufferevent (closing the socket) and gives back the listener's slot.
  void release();
  // True, and the stream closing as kSlowReader, when `frame_bytes` more would exceed the
  // output budget.
  bool overBudget(size_t frame_bytes);
  void applyReadState();
  // The idle timeout on reads, once connected.
  void applyTimeouts();
  // sendmsg(2) of a frame without blocking; the bytes written (0 when none or on an error).
  size_t writeAtOnce(std::span<const uint8_t> header, std::span<const std::byte> message);

  bufferevent* bev_;
  std::string peer_;
  FramedOptions options_;
  FramedCallbacks callbacks_;
  bool connected_ = false;
  bool is_tcp_;
  size_t read_low_water_ = 0;
  // Why an outgoing connect failed before the bufferevent could say (reported from the loop).
  std::string connect_error_;
  bool have_callbacks_ = false;
  bool reading_paused_ = false;
  bool above_high_water_ = false;
  // A budget closed the stream: the bufferevent stays until the loop reports it (doom_).
  bool doomed_ = false;
  StreamClosed doom_;
  // Counts against the accepting listener's cap while the socket is open.
  AcceptSlot slot_;
  // Cleared by the destructor, so that a callback can tell it destroyed its own connection.
  std::shared_ptr<bool> alive_;
  Stats stats_;
};

// Connects asynchronously to "tcp:HOST:PORT", "unix:PATH" or "HOST:PORT". Returns the
// connection at once, still connecting (send() may queue already); callbacks.on_connected runs
// when it is established, or callbacks.on_closed (CloseReason::kError) when it fails, always later
// from the loop, never from inside this call. Fails immediately only when the address does not
// parse or resolve, or no socket can be created. Resolving a host name may block (address.h).
core::Result<std::unique_ptr<FramedConnection>> connectFramed(EventLoop& loop,
                                                              std::string_view address,
                                                              FramedCallbacks callbacks,
                                                              FramedOptions options = {});
core::Result<std::unique_ptr<FramedConnection>> connectFramed(EventLoop& loop,
                                                              const Address& address,
                                                              FramedCallbacks callbacks,
                                                              FramedOptions options = {});

// Accepts framed streams on "tcp:HOST:PORT" (port 0 lets the kernel pick), "HOST:PORT", or
// "unix:PATH". A UNIX socket file left by a dead daemon is removed first; a path that is a live
// socket (something accepts on it) or not a socket at all is refused. The listener removes its
// socket file when destroyed.
class FramedListener {
 public:
  // Receives each accepted connection, which reads nothing until its setCallbacks(). The
  // callback owns it from then on; dropping it closes it.
  using AcceptCallback = std::function<void(std::unique_ptr<FramedConnection> connection)>;

  // `options` go to every accepted connection; `limits` bound the listener itself
  // (accept_limits.h): a connection counts against max_connections until its socket is closed
  // (close(), on_closed, or its destruction), whoever owns it by then. An owner may also refuse
  // a connection by dropping it from the accept callback.
  static core::Result<std::unique_ptr<FramedListener>> listen(EventLoop& loop,
                                                              std::string_view address,
                                                              AcceptCallback on_accept,
                                                              FramedOptions options = {},
                                                              ListenerOptions limits = {});
  // Stops accepting; connections already handed out live on.
  ~FramedListener();
  FramedListener(const FramedListener&) = delete;
  FramedListener& operator=(const FramedListener&) = delete;

  // The bound TCP port (the kernel's pick for port 0); 0 for a UNIX socket.
  uint16_t localPort() const { return local_.port(); }
  // Where clients connect: "tcp:127.0.0.1:40123" or "unix:/run/x.sock".
  std::string localAddress() const;
  uint64_t accepted() const;
  // What the limits did so far, for the owner's /metrics.
  const ListenerStats& stats() const;
  // Connections handed out whose sockets are still open.
  size_t openConnections() const;

 private:
  FramedListener(EventLoop& loop, AcceptCallback on_accept, FramedOptions options);
  void onAccept(int fd, const struct sockaddr* addr, int len, AcceptSlot slot);

  EventLoop& loop_;
  AcceptCallback on_accept_;
  FramedOptions options_;
  std::unique_ptr<Acceptor> acceptor_;
  SocketAddress local_;
  std::string unix_path_;  // non-empty for a UNIX socket we created
  uint64_t unix_inode_ = 0;
};

// Keeps high-priority streams (Priority::kHigh) from starving the loop's normal-priority work:
// stated serves queries before UDP ingest, so a client flooding its query port, or pipelining
// thousands of requests on one connection, would otherwise hold every datagram back. At most
// `budget` messages of high-priority streams are served between two passes of normal-priority
// work; the stream whose message spends the last of it is paused (its further messages stay
// buffered) and resumed, with every other paused one, by a normal-priority timer, which the loop
// runs after the normal-priority events that were ready with it. A wall's renderers ask once a
// frame each, far below any sensible budget.
class PriorityBudget {
 public:
  // `find` gives the connection of an id, or nullptr once it is gone.
  PriorityBudget(EventLoop& loop, size_t budget,
                 std::function<FramedConnection*(uint64_t id)> find);
  // After serving a message of connection `id`: spends one of the budget, and pauses the
  // connection when that was the last.
  void served(uint64_t id);
  // Normal-priority work ran (stated: a datagram was ingested): the budget is whole again.
  void normalWorkRan() { spent_ = 0; }
  uint64_t pauses() const { return pauses_; }

 private:
  size_t budget_;
  size_t spent_ = 0;
  uint64_t pauses_ = 0;
  std::function<FramedConnection*(uint64_t)> find_;
  std::vector<uint64_t> paused_;
  Timer resume_;
};

struct ReconnectOptions {
  // First retry after a failure or a loss; doubles per failed attempt up to max_delay.
  std::chrono::milliseconds initial_delay{50};
  std::chrono::milliseconds max_delay{2000};
  // Each delay is scaled by a uniform factor in [1 - jitter, 1 + jitter], so that renderers
  // that lost the same compositor do not all come back in the same millisecond.
  double jitter = 0.2;
  FramedOptions framed;
};

// Keeps one outgoing framed stream up: connects, and after every failure or loss tries again
// with exponential backoff, for renderers that must survive a compositor or stated restart
// (docs/ARCHITECTURE.md: a restarted process rejoins at the next grant). The backoff restarts from
// initial_delay once a connection has stayed up for max_delay.
class Reconnector {
 public:
  // `callbacks.on_connected` runs on each (re)connection, typically to send Hello;
  // `callbacks.on_closed` when an established connection is lost (failed attempts are only
  // logged, rate-limited). Callbacks must not destroy the Reconnector. The first attempt is
  // made from the loop, right after this returns. Fails only when `address` does not parse.
  static core::Result<std::unique_ptr<Reconnector>> create(EventLoop& loop,
                                                           std::string_view address,
                                                           FramedCallbacks callbacks,
                                                           ReconnectOptions options = {});
  ~Reconnector();
  Reconnector(const Reconnector&) = delete;
  Reconnector& operator=(const Reconnector&) = delete;

  // The established connection, or nullptr while connecting or waiting to retry. Owned by the
  // Reconnector; do not keep it across loop passes.
  FramedConnection* connection();
  bool isConnected() const { return connection_ && connection_->isConnected(); }
  // Sends on the established connection; false (nothing queued) when there is none.
  bool send(const google::protobuf::MessageLite& message);
  // Closes the connection (established or still connecting; on_closed is not called) and dials
  // again after the backoff, as after a loss: for an owner that refuses what the peer said (a
  // failed handshake), so that a peer that keeps failing is not redialled in a tight loop. May
  // be called from the connection's callbacks. Does nothing while a retry is already due.
  void reconnect(std::string_view reason);

  // Successful connections so far, and the delay before the next attempt.
  uint64_t connects() const { return connects_; }
  std::chrono::milliseconds nextDelay() const { return delay_; }

 private:
  Reconnector(EventLoop& loop, Address address, FramedCallbacks callbacks,
              ReconnectOptions options);
  void attempt();
  void scheduleRetry();

  EventLoop& loop_;
  Address address_;
  std::string address_text_;
  FramedCallbacks callbacks_;
  ReconnectOptions options_;
  std::unique_ptr<FramedConnection> connection_;
  Timer retry_timer_;
  std::chrono::milliseconds delay_;
  int64_t connected_at_us_ = 0;
  uint64_t connects_ = 0;
  std::minstd_rand rng_;
};

// A blocking request/response client for tools and tests (metawall-ctl, integration checks):
// plain sockets and poll(2), no event loop. Frames as above. After a timeout or error the stream
// may stand in the middle of a frame, so the client closes itself; later calls fail.
class BlockingFramedClient {
 public:
  // Connects to "tcp:HOST:PORT", "unix:PATH" or "HOST:PORT" within `timeout`.
  static core::Result<BlockingFramedClient> connect(
      std::string_view address, std::chrono::milliseconds timeout,
      uint32_t max_message_bytes = kDefaultMaxMessageBytes);
  BlockingFramedClient(BlockingFramedClient&& other) noexcept;
  BlockingFramedClient& operator=(BlockingFramedClient&& other) noexcept;
  ~BlockingFramedClient();

  // Writes one frame; fails when the whole frame is not written within `timeout`.
  core::Status send(const google::protobuf::MessageLite& message,
                    std::chrono::milliseconds timeout);
  // Reads one frame into `message`; fails on timeout, end of stream, an oversized prefix, or a
  // payload that does not parse as `message`'s type.
  core::Status receive(google::protobuf::MessageLite& message, std::chrono::milliseconds timeout);
  // send then receive, both within one `timeout` overall. The error says which part failed:
  // "no response from tcp:127.0.0.1:7000 within 200 ms".
  core::Status call(const google::protobuf::MessageLite& request,
                    google::protobuf::MessageLite& response, std::chrono::milliseconds timeout);

  bool isOpen() const { return fd_ >= 0; }
  void close();
  const std::string& address() const { return address_; }

 private:
  BlockingFramedClient(int fd, std::string address, uint32_t max_message_bytes);
  core::Status sendUntil(const google::protobuf::MessageLite& message, int64_t deadline_us,
                         std::chrono::milliseconds timeout);
  core::Status receiveUntil(google::protobuf::MessageLite& message, int64_t deadline_us,
                            std::chrono::milliseconds timeout);
  core::Status readExactly(std::byte* out, size_t size, int64_t deadline_us, bool* timed_out);

  int fd_ = -1;
  std::string address_;
  uint32_t max_message_bytes_;
};

}  // namespace metawall::net

// A WebSocket client for tests of metawall-webd, on libwebsockets' client API: one connection
// with its own lws context and service thread. The test thread sends text (queued, written on
// the service thread) and waits for what came back: text and binary messages, and the close
// code and reason the server sent.
#pragma once

#include <chrono>
#include <condition_variable>
#include <cstdint>
#include <deque>
#include <memory>
#include <mutex>
#include <optional>
#include <string>
#include <thread>
#include <vector>

struct lws;
struct lws_context;

namespace metawall::testing {

class WsClient {
 public:
  // Connects to ws://127.0.0.1:PORT/PATH offering `protocol`; check connected() or closed().
  WsClient(uint16_t port, std::string path = "/ws", std::string protocol = "metawall.v1");
  ~WsClient();
  WsClient(const WsClient&) = delete;
  WsClient& operator=(const WsClient&) = delete;

  // Waits until the handshake is done (true) or failed or closed (false).
  bool waitConnected(std::chrono::milliseconds timeout = std::chrono::seconds(5));
  void send(std::string text);
  // A binary message (webd speaks text only).
  void sendBinary(std::string bytes);
  // Closes from this side (normal closure).
  void close();

  // The first text message at or after index `from` that contains `needle`, waiting up to
  // `timeout`; its index in texts() is stored in `*index` when given.
  std::optional<std::string> waitText(const std::string& needle, std::chrono::milliseconds timeout,
                                      size_t from = 0, size_t* index = nullptr);
  // Waits until `count` binary messages have come.
  bool waitBinaries(size_t count, std::chrono::milliseconds timeout);
  // Waits until the connection is gone; the server's close code (0 when it sent none).
  std::optional<int> waitClosed(std::chrono::milliseconds timeout);

  std::vector<std::string> texts();
  std::vector<std::string> binaries();
  int closeCode();
  std::string closeReason();
  bool isClosed();

  int callback(lws* wsi, int reason, void* in, size_t len);

 private:
  void run();

  lws_context* context_ = nullptr;
  lws* wsi_ = nullptr;
  std::string path_, protocol_;
  uint16_t port_;
  std::mutex mutex_;
  std::condition_variable changed_;
  std::deque<std::pair<std::string, bool>> outbox_;  // bytes, binary
  bool want_close_ = false;
  bool connected_ = false, closed_ = false;
  int close_code_ = 0;
  std::string close_reason_;
  std::string rx_;
  std::vector<std::string> texts_, binaries_;
  bool stop_ = false;
  std::thread thread_;
};

}  // namespace metawall::testing

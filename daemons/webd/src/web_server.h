// metawall-webd's HTTP and WebSocket side on libwebsockets: serves the embedded page (/,
// /app.js, /style.css; anything else 404) and the WebSocket /ws (subprotocol metawall.v1), one
// web::PhoneSession per socket. Each paired phone sends its own device's packets to stated over
// a UDP socket of its own at once on each accepted gaze, axes or zoom message and again every
// 0.5 s while its socket is open; pushes to the page stated's gaze (at most 60 Hz, when it
// changes) and the wall's thumbnail (a binary message of the PNG file when its mtime changes,
// at most 5 a second). A socket that sends no hello within 10 s is closed (4001), and lws pings a
// silent page after 10 s and hangs it up after 30 s.
//
// Threads: create() on any thread; run() on the thread that serves (lws's own loop runs there,
// and every callback with it); stop() from any thread. The counters are atomics (web_counters.h).
#pragma once

#include <atomic>
#include <cstdint>
#include <map>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "metawall/auth/hmac_sha256.h"
#include "metawall/auth/stream_key.h"
#include "metawall/core/result.h"
#include "metawall/net/address.h"
#include "metawall/state/query_client.h"
#include "metawall/state/rate_limiter.h"
#include "metawall/web/page_json.h"
#include "metawall/web/phone_session.h"
#include "web_counters.h"

struct lws;
struct lws_context;

namespace metawall::webd {

class StatedPoller;

struct ServerOptions {
  std::string listen = "0.0.0.0:8080";  // HOST:PORT; port 0: the kernel picks
  net::SocketAddress stated_udp;
  std::string stated_query;
  std::optional<state::QueryAuth> query_auth;            // its key must outlive the server
  web::PairingPolicy pairing;                            // its key must outlive the server
  std::map<uint32_t, std::vector<uint8_t>> device_keys;  // empty: packets go unsigned
  web::WallLayout wall;
  v1::Roles roles;
  std::string thumbnail;  // PNG file pushed to the pages; empty: none
  state::RateLimit rate{web::kDefaultMessagesPerSecond, web::kDefaultMessageBurst, 1};
};

class WebServer {
 public:
  // Binds the listening socket (an error names the address).
  static core::Result<std::unique_ptr<WebServer>> create(ServerOptions options,
                                                         WebCounters& counters);
  ~WebServer();
  WebServer(const WebServer&) = delete;
  WebServer& operator=(const WebServer&) = delete;

  uint16_t port() const { return port_; }
  // Serves until stop().
  void run();
  // Any thread.
  void stop();

  // The lws callbacks (one per protocol); public for the C protocol table only.
  int httpCallback(lws* wsi, int reason, void* user, void* in, size_t len);
  int wsCallback(lws* wsi, int reason, void* user, void* in, size_t len);

 private:
  struct Phone;
  WebServer(ServerOptions options, WebCounters& counters);
  core::Status start();
  void tick();
  void received(Phone& phone, const std::string& text);
  void close(Phone& phone, int code, std::string reason, Closed why);
  void queueText(Phone& phone, std::string text);
  void sendPacket(Phone& phone, uint64_t now_us);
  void pushStates(int64_t now_us);
  void pushThumbnail(int64_t now_us);
  int writeable(Phone& phone);

  ServerOptions options_;
  WebCounters& counters_;
  std::map<uint32_t, auth::HmacSha256> hmacs_;
  lws_context* context_ = nullptr;
  uint16_t port_ = 0;
  std::atomic<bool> stop_{false};
  std::unique_ptr<StatedPoller> poller_;

  uint64_t next_id_ = 1;
  std::map<uint64_t, std::unique_ptr<Phone>> phones_;  // by socket id
  std::map<uint32_t, uint64_t> devices_;               // paired device -> socket id

  struct Tick;
  std::unique_ptr<Tick> tick_;
  // The newest answer of stated's.
  std::optional<v1::Snapshot> snapshot_;
  uint64_t frame_ = 0;
  uint64_t generation_ = 0;
  // The thumbnail as last read: its mtime, its bytes.
  int64_t thumbnail_mtime_ns_ = -1;
  int64_t thumbnail_pushed_us_ = 0;
  std::shared_ptr<const std::string> thumbnail_bytes_;
  bool thumbnail_dirty_ = false;
};

}  // namespace metawall::webd

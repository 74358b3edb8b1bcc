#include "web_server.h"

#include <fcntl.h>
#include <sys/socket.h>
#include <sys/stat.h>
#include <unistd.h>

#include <libwebsockets.h>

#include <chrono>
#include <cstring>
#include <deque>
#include <fstream>
#include <sstream>

#include <fmt/format.h>

#include "metawall/core/host_port.h"
#include "metawall/core/log.h"
#include "metawall/net/event_loop.h"
#include "metawall/state/packet_codec.h"
#include "metawall/web/phone_message.h"
#include "page_assets.h"
#include "stated_poller.h"

namespace metawall::webd {
namespace {

constexpr int64_t kResendUs = 500'000;  // stated marks a device stale after 2 s
// A socket that has not paired by then is closed: a page sends its hello at once.
constexpr int64_t kHelloTimeoutUs = 10'000'000;
constexpr int64_t kStatePushUs = 16'667;       // at most 60 state pushes a second per page
constexpr int64_t kThumbnailPushUs = 200'000;  // at most 5 thumbnails a second
constexpr lws_usec_t kTickUs = 50'000;
constexpr size_t kMaxThumbnailBytes = size_t{16} << 20;
// A close frame's payload is at most 125 bytes: the 2-byte code and the reason.
constexpr size_t kMaxCloseReason = 123;

int64_t monotonicUs() {
  return std::chrono::duration_cast<std::chrono::microseconds>(
             std::chrono::steady_clock::now().time_since_epoch())
      .count();
}

int64_t unixSeconds() {
  return std::chrono::duration_cast<std::chrono::seconds>(
             std::chrono::system_clock::now().time_since_epoch())
      .count();
}

WebServer* serverOf(lws* wsi) {
  return static_cast<WebServer*>(lws_context_user(lws_get_context(wsi)));
}

int httpTrampoline(lws* wsi, lws_callback_reasons reason, void* user, void* in, size_t len) {
  return serverOf(wsi)->httpCallback(wsi, static_cast<int>(reason), user, in, len);
}

int wsTrampoline(lws* wsi, lws_callback_reasons reason, void* user, void* in, size_t len) {
  return serverOf(wsi)->wsCallback(wsi, static_cast<int>(reason), user, in, len);
}

struct HttpUser {
  const PageAsset* asset;
};
struct WsUser {
  uint64_t id;
};

const lws_protocols kProtocols[] = {
    {"http", httpTrampoline, sizeof(HttpUser), 0, 0, nullptr, 0},
    {"metawall.v1", wsTrampoline, sizeof(WsUser), web::kMaxPhoneMessageBytes + 1, 0, nullptr, 0},
    {nullptr, nullptr, 0, 0, 0, nullptr, 0}};

// An idle phone (a pocketed handset, a dropped Wi-Fi) is pinged after 10 s of silence and hung up
// after 30 s, so that its socket and device do not linger.
const lws_retry_bo_t kIdlePolicy = {nullptr, 0, 0, 10, 30, 0};

void lwsLog(int level, const char* line) {
  std::string_view text(line);
  while (!text.empty() && (text.back() == '\n' || text.back() == '\r')) text.remove_suffix(1);
  if (level & LLL_ERR) {
    MW_ERROR("libwebsockets: {}", text);
  } else {
    MW_WARN("libwebsockets: {}", text);
  }
}

const PageAsset* assetAt(std::string_view path) {
  if (path == "/index.html") path = "/";
  for (const auto& a : kPageAssets) {
    if (a.path == path) return &a;
  }
  return nullptr;
}

}  // namespace

struct WebServer::Phone {
  uint64_t id = 0;
  lws* wsi = nullptr;
  web::PhoneSession session;
  std::string rx;
  size_t rx_total = 0;
  bool closing = false;
  int close_code = 0;
  std::string close_reason;
  // Something to send the device: set by the first gaze, axes or zoom message.
  bool has_state = false;
  int udp_fd = -1;
  int64_t last_send_us = 0;
  int64_t opened_us = 0;
  std::deque<std::string> texts;
  std::optional<std::string> state;  // the newest state push not yet written
  std::string last_state;            // the last one written
  int64_t last_state_us = 0;
  std::shared_ptr<const std::string> thumbnail;  // the newest thumbnail not yet written

  explicit Phone(const state::RateLimit& rate) : session(rate) {}
  ~Phone() {
    if (udp_fd >= 0) ::close(udp_fd);
  }
};

struct WebServer::Tick {
  lws_sorted_usec_list_t sul;  // first: the callback gets its address
  WebServer* server;
};

WebServer::WebServer(ServerOptions options, WebCounters& counters)
    : options_(std::move(options)), counters_(counters), tick_(std::make_unique<Tick>()) {
  for (const auto& [device, key] : options_.device_keys) hmacs_.emplace(device, key);
  std::memset(&tick_->sul, 0, sizeof(tick_->sul));
  tick_->server = this;
}

WebServer::~WebServer() {
  poller_.reset();
  if (context_ != nullptr) lws_context_destroy(context_);
}

core::Result<std::unique_ptr<WebServer>> WebServer::create(ServerOptions options,
                                                           WebCounters& counters) {
  std::unique_ptr<WebServer> server(new WebServer(std::move(options), counters));
  if (auto s = server->start(); !s) return s.error();
  return server;
}

core::Status WebServer::start() {
  auto listen = core::parseHostPort(options_.listen);
  if (!listen) return listen.error().context(fmt::format("--listen '{}'", options_.listen));
  lws_set_log_level(LLL_ERR | LLL_WARN, lwsLog);
  lws_context_creation_info info;
  std::memset(&info, 0, sizeof(info));
  info.port = listen->port;
  const std::string host = listen->host;
  const bool wildcard = host.empty() || host == "0.0.0.0" || host == "::" || host == "*";
  info.iface = wildcard ? nullptr : host.c_str();
  if (host.find(':') == std::string::npos && !wildcard) {
    info.options |= LWS_SERVER_OPTION_DISABLE_IPV6;
  }
  // Text frames that are not UTF-8 are refused by lws itself (close 1007).
  info.options |= LWS_SERVER_OPTION_VALIDATE_UTF8;
  info.protocols = kProtocols;
  info.user = this;
  info.retry_and_idle_policy = &kIdlePolicy;
  info.fd_limit_per_thread = 1024;  // phones (at most 64) and their page loads
  info.vhost_name = "default";
  context_ = lws_create_context(&info);
  if (context_ == nullptr) {
    return core::Error(
        fmt::format("--listen {}: cannot listen (in use, or not an address of "
                    "this machine)",
                    options_.listen));
  }
  lws_vhost* vhost = lws_get_vhost_by_name(context_, "default");
  const int port = vhost != nullptr ? lws_get_vhost_listen_port(vhost) : -1;
  if (port <= 0) {
    return core::Error(fmt::format("--listen {}: cannot listen", options_.listen));
  }
  port_ = static_cast<uint16_t>(port);
  poller_ = std::make_unique<StatedPoller>(options_.stated_query, options_.query_auth,
                                           counters_.phones, counters_.query_failures,
                                           [this] { lws_cancel_service(context_); });
  lws_sul_schedule(
      context_, 0, &tick_->sul,
      [](lws_sorted_usec_list_t* sul) { reinterpret_cast<Tick*>(sul)->server->tick(); }, kTickUs);
  return {};
}

void WebServer::run() {
  while (!stop_.load()) {
    if (lws_service(context_, 0) < 0) break;
  }
}

void WebServer::stop() {
  stop_ = true;
  if (context_ != nullptr) lws_cancel_service(context_);
}

int WebServer::httpCallback(lws* wsi, int reason, void* user, void* in, size_t len) {
  auto* u = static_cast<HttpUser*>(user);
  switch (reason) {
    case LWS_CALLBACK_FILTER_PROTOCOL_CONNECTION:
      // A WebSocket without the subprotocol metawall.v1 lands here: refused.
      return 1;
    case LWS_CALLBACK_HTTP: {
      counters_.inc(counters_.http_requests);
      const std::string_view path(static_cast<const char*>(in),
                                  in != nullptr ? std::strlen(static_cast<const char*>(in)) : 0);
      const PageAsset* asset = assetAt(path);
      if (asset == nullptr) {
        if (lws_return_http_status(wsi, HTTP_STATUS_NOT_FOUND, nullptr)) return -1;
        return lws_http_transaction_completed(wsi) ? -1 : 0;
      }
      uint8_t buffer[LWS_PRE + 1024];
      uint8_t* start = buffer + LWS_PRE;
      uint8_t* p = start;
      uint8_t* end = buffer + sizeof(buffer) - 1;
      const auto header = [&](const char* name, std::string_view value) {
        return lws_add_http_header_by_name(wsi, reinterpret_cast<const unsigned char*>(name),
                                           reinterpret_cast<const unsigned char*>(value.data()),
                                           static_cast<int>(value.size()), &p, end) == 0;
      };
      if (lws_add_http_common_headers(wsi, HTTP_STATUS_OK, asset->content_type.data(),
                                      asset->body.size(), &p, end) ||
          !header("cache-control:", "no-store") || !header("x-content-type-options:", "nosniff") ||
          !header("referrer-policy:", "no-referrer") ||
          !header("content-security-policy:",
                  "default-src 'self'; connect-src 'self' ws: wss:; img-src 'self' blob: data:; "
                  "base-uri 'none'") ||
          lws_finalize_write_http_header(wsi, start, &p, end)) {
        return 1;
      }
      u->asset = asset;
      lws_callback_on_writable(wsi);
      return 0;
    }
    case LWS_CALLBACK_HTTP_WRITEABLE: {
      if (u == nullptr || u->asset == nullptr) break;
      const std::string_view body = u->asset->body;
      u->asset = nullptr;
      std::vector<uint8_t> out(LWS_PRE + body.size());
      std::memcpy(out.data() + LWS_PRE, body.data(), body.size());
      if (lws_write(wsi, out.data() + LWS_PRE, body.size(), LWS_WRITE_HTTP_FINAL) <
          static_cast<int>(body.size())) {
        return 1;
      }
      return lws_http_transaction_completed(wsi) ? -1 : 0;
    }
    default:
      break;
  }
  return lws_callback_http_dummy(wsi, static_cast<lws_callback_reasons>(reason), user, in, len);
}

int WebServer::wsCallback(lws* wsi, int reason, void* user, void* in, size_t len) {
  auto* u = static_cast<WsUser*>(user);
  const auto find = [&]() -> Phone* {
    if (u == nullptr) return nullptr;
    const auto it = phones_.find(u->id);
    return it == phones_.end() ? nullptr : it->second.get();
  };
  switch (reason) {
    case LWS_CALLBACK_FILTER_PROTOCOL_CONNECTION: {
      char uri[64] = {};
      if (lws_hdr_copy(wsi, uri, sizeof(uri), WSI_TOKEN_GET_URI) <= 0) return 1;
      return std::string_view(uri) == "/ws" ? 0 : 1;
    }
    case LWS_CALLBACK_ESTABLISHED: {
      auto phone = std::make_unique<Phone>(options_.rate);
      phone->id = next_id_++;
      phone->wsi = wsi;
      phone->opened_us = monotonicUs();
      u->id = phone->id;
      phones_.emplace(phone->id, std::move(phone));
      counters_.sockets.fetch_add(1);
      return 0;
    }
    case LWS_CALLBACK_RECEIVE: {
      Phone* phone = find();
      if (phone == nullptr || phone->closing) return 0;
      if (lws_frame_is_binary(wsi)) {
        counters_.inc(counters_.dropped[static_cast<size_t>(Dropped::kMalformed)]);
        close(*phone, web::kCloseInvalidPayload, "binary messages are not part of metawall.v1",
              Closed::kMalformed);
        return 0;
      }
      if (lws_is_first_fragment(wsi)) {
        phone->rx.clear();
        phone->rx_total = 0;
      }
      phone->rx_total += len;
      // One byte past the limit is enough for the decoder to say it is too long.
      const size_t room = web::kMaxPhoneMessageBytes + 1 -
                          std::min(phone->rx.size(), web::kMaxPhoneMessageBytes + 1);
      phone->rx.append(static_cast<const char*>(in), std::min(len, room));
      if (!lws_is_final_fragment(wsi)) return 0;
      received(*phone, phone->rx);
      phone->rx.clear();
      return 0;
    }
    case LWS_CALLBACK_SERVER_WRITEABLE: {
      Phone* phone = find();
      if (phone == nullptr) return 0;
      return writeable(*phone);
    }
    case LWS_CALLBACK_CLOSED: {
      const auto it = u != nullptr ? phones_.find(u->id) : phones_.end();
      if (it == phones_.end()) return 0;
      Phone& phone = *it->second;
      if (!phone.closing) counters_.inc(counters_.closed[static_cast<size_t>(Closed::kPeer)]);
      if (phone.session.paired()) {
        const auto d = devices_.find(phone.session.device());
        if (d != devices_.end() && d->second == phone.id) {
          devices_.erase(d);
          counters_.phones.fetch_sub(1);
          MW_INFO("device {} unpaired (its socket closed); stated lets it go stale",
                  phone.session.device());
        }
      }
      phones_.erase(it);
      counters_.sockets.fetch_sub(1);
      return 0;
    }
    case LWS_CALLBACK_EVENT_WAIT_CANCELLED: {
      if (poller_) {
        if (auto view = poller_->newerThan(generation_)) {
          generation_ = view->generation;
          frame_ = view->frame;
          snapshot_ = std::move(view->snapshot);
          pushStates(monotonicUs());
        }
      }
      return 0;
    }
    default:
      break;
  }
  return lws_callback_http_dummy(wsi, static_cast<lws_callback_reasons>(reason), user, in, len);
}

void WebServer::received(Phone& phone, const std::string& text) {
  const int64_t now_us = monotonicUs();
  const web::SessionEvent e = phone.session.receive(text, options_.pairing, unixSeconds(), now_us);
  switch (e.kind) {
    case web::SessionEvent::kOverRate:
      counters_.inc(counters_.dropped[static_cast<size_t>(Dropped::kRate)]);
      return;
    case web::SessionEvent::kRefused: {
      size_t slot = static_cast<size_t>(Refused::kNotWebDevice);
      for (size_t i = 0; i < kRefusedNames.size(); ++i) {
        if (kRefusedNames[i] == e.label) slot = i;
      }
      counters_.inc(counters_.refused[slot]);
      counters_.inc(counters_.dropped[static_cast<size_t>(Dropped::kUnpaired)]);
      MW_INFO("socket {}: refused: {}", phone.id, e.reason);
      close(phone, e.close_code, e.reason, Closed::kBadToken);
      return;
    }
    case web::SessionEvent::kMalformed:
      counters_.inc(counters_.dropped[static_cast<size_t>(Dropped::kMalformed)]);
      MW_INFO("device {}: closed: {}", phone.session.device(), e.reason);
      close(phone, e.close_code, e.reason,
            e.label == "out_of_turn" ? Closed::kOutOfTurn : Closed::kMalformed);
      return;
    case web::SessionEvent::kPaired: {
      counters_.inc(counters_.accepted);
      counters_.inc(counters_.pairings);
      const auto [it, fresh] = devices_.try_emplace(e.device, phone.id);
      if (!fresh) {
        const auto old = phones_.find(it->second);
        if (old != phones_.end()) {
          close(*old->second, web::kClosePairedElsewhere, "paired elsewhere",
                Closed::kPairedElsewhere);
        }
        it->second = phone.id;
      } else {
        counters_.phones.fetch_add(1);
      }
      const int fd = ::socket(options_.stated_udp.get()->sa_family,
                              SOCK_DGRAM | SOCK_NONBLOCK | SOCK_CLOEXEC, 0);
      if (fd >= 0 && ::connect(fd, options_.stated_udp.get(), options_.stated_udp.length()) == 0) {
        phone.udp_fd = fd;
      } else {
        if (fd >= 0) ::close(fd);
        MW_WARN("device {}: no UDP socket to stated: {}", e.device, std::strerror(errno));
      }
      MW_INFO("device {} paired (socket {}, boot {:016x}){}", e.device, phone.id,
              phone.session.sequencer().bootId(), fresh ? "" : ", taking over its older socket");
      queueText(phone, web::welcomeJson(e.device, options_.wall));
      if (snapshot_) {
        phone.state = web::stateJson(*snapshot_, options_.roles, e.device, frame_);
        lws_callback_on_writable(phone.wsi);
      }
      if (thumbnail_bytes_) {
        phone.thumbnail = thumbnail_bytes_;
        lws_callback_on_writable(phone.wsi);
      }
      return;
    }
    case web::SessionEvent::kUpdated:
      counters_.inc(counters_.accepted);
      phone.has_state = true;
      sendPacket(phone, now_us);
      return;
    case web::SessionEvent::kPing:
      counters_.inc(counters_.accepted);
      queueText(phone, web::pongJson(e.ping_id));
      return;
  }
}

void WebServer::close(Phone& phone, int code, std::string reason, Closed why) {
  if (phone.closing) return;
  phone.closing = true;
  phone.close_code = code;
  if (reason.size() > kMaxCloseReason) reason.resize(kMaxCloseReason);
  phone.close_reason = std::move(reason);
  counters_.inc(counters_.closed[static_cast<size_t>(why)]);
  lws_callback_on_writable(phone.wsi);
}

void WebServer::queueText(Phone& phone, std::string text) {
  // Only pongs and the welcome queue here, one per message the page sent, which the rate limit
  // bounds; a page that never reads is hung up by lws's idle policy.
  if (phone.texts.size() >= 64) phone.texts.pop_front();
  phone.texts.push_back(std::move(text));
  lws_callback_on_writable(phone.wsi);
}

void WebServer::sendPacket(Phone& phone, uint64_t now_us) {
  if (phone.udp_fd < 0 || !phone.session.paired()) return;
  v1::HandheldPacket packet;
  phone.session.packet(net::wallClockUs(), packet);
  const auto h = hmacs_.find(phone.session.device());
  std::string sealed;
  state::sealPacket(packet, h == hmacs_.end() ? nullptr : &h->second, sealed);
  phone.last_send_us = static_cast<int64_t>(now_us);
  if (::send(phone.udp_fd, sealed.data(), sealed.size(), 0) < 0) {
    counters_.inc(counters_.send_errors);
    return;
  }
  counters_.inc(counters_.packets_sent);
}

void WebServer::pushStates(int64_t now_us) {
  if (!snapshot_) return;
  for (auto& [id, p] : phones_) {
    Phone& phone = *p;
    if (phone.closing || !phone.session.paired()) continue;
    if (now_us - phone.last_state_us < kStatePushUs) continue;
    std::string text = web::stateJson(*snapshot_, options_.roles, phone.session.device(), frame_);
    if (text == phone.last_state || (phone.state && *phone.state == text)) continue;
    phone.state = std::move(text);
    lws_callback_on_writable(phone.wsi);
  }
}

void WebServer::pushThumbnail(int64_t now_us) {
  if (options_.thumbnail.empty()) return;
  struct stat st {};
  if (::stat(options_.thumbnail.c_str(), &st) == 0) {
    const int64_t mtime = int64_t{st.st_mtim.tv_sec} * 1'000'000'000 + st.st_mtim.tv_nsec;
    if (mtime != thumbnail_mtime_ns_) {
      thumbnail_mtime_ns_ = mtime;
      thumbnail_dirty_ = true;
    }
  }
  if (!thumbnail_dirty_ || now_us - thumbnail_pushed_us_ < kThumbnailPushUs) return;
  thumbnail_dirty_ = false;
  std::ifstream in(options_.thumbnail, std::ios::binary);
  std::ostringstream bytes;
  bytes << in.rdbuf();
  if (!in || bytes.str().empty() || bytes.str().size() > kMaxThumbnailBytes) return;
  thumbnail_bytes_ = std::make_shared<const std::string>(std::move(bytes).str());
  thumbnail_pushed_us_ = now_us;
  for (auto& [id, p] : phones_) {
    if (p->closing || !p->session.paired()) continue;
    p->thumbnail = thumbnail_bytes_;
    lws_callback_on_writable(p->wsi);
  }
}

void WebServer::tick() {
  const int64_t now_us = monotonicUs();
  for (auto& [id, p] : phones_) {
    Phone& phone = *p;
    if (phone.closing) continue;
    if (!phone.session.paired()) {
      if (now_us - phone.opened_us >= kHelloTimeoutUs) {
        counters_.inc(counters_.refused[static_cast<size_t>(Refused::kNoHello)]);
        close(phone, web::kCloseBadToken, "pair first: no hello within 10 s", Closed::kBadToken);
      }
      continue;
    }
    if (!phone.has_state) continue;
    if (now_us - phone.last_send_us >= kResendUs) sendPacket(phone, static_cast<uint64_t>(now_us));
  }
  pushStates(now_us);
  pushThumbnail(now_us);
  lws_sul_schedule(
      context_, 0, &tick_->sul,
      [](lws_sorted_usec_list_t* sul) { reinterpret_cast<Tick*>(sul)->server->tick(); }, kTickUs);
}

int WebServer::writeable(Phone& phone) {
  if (phone.closing) {
    lws_close_reason(phone.wsi, static_cast<lws_close_status>(phone.close_code),
                     reinterpret_cast<unsigned char*>(phone.close_reason.data()),
                     phone.close_reason.size());
    return -1;
  }
  std::string text;
  std::shared_ptr<const std::string> binary;
  if (!phone.texts.empty()) {
    text = std::move(phone.texts.front());
    phone.texts.pop_front();
  } else if (phone.state) {
    text = std::move(*phone.state);
    phone.state.reset();
    phone.last_state = text;
    phone.last_state_us = monotonicUs();
    counters_.inc(counters_.state_pushes);
  } else if (phone.thumbnail) {
    binary = std::move(phone.thumbnail);
    phone.thumbnail.reset();
    counters_.inc(counters_.thumbnails_sent);
  } else {
    return 0;
  }
  const std::string_view payload = binary ? std::string_view(*binary) : std::string_view(text);
  std::vector<uint8_t> out(LWS_PRE + payload.size());
  std::memcpy(out.data() + LWS_PRE, payload.data(), payload.size());
  const int written = lws_write(phone.wsi, out.data() + LWS_PRE, payload.size(),
                                binary ? LWS_WRITE_BINARY : LWS_WRITE_TEXT);
  if (written < static_cast<int>(payload.size())) return -1;
  if (!phone.texts.empty() || phone.state || phone.thumbnail) lws_callback_on_writable(phone.wsi);
  return 0;
}

}  // namespace metawall::webd

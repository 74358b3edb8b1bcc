#include "ws_client.h"

#include <libwebsockets.h>

#include <cstring>

namespace metawall::testing {
namespace {

int trampoline(lws* wsi, lws_callback_reasons reason, void* /*user*/, void* in, size_t len) {
  auto* self = static_cast<WsClient*>(lws_context_user(lws_get_context(wsi)));
  if (self == nullptr) return lws_callback_http_dummy(wsi, reason, nullptr, in, len);
  return self->callback(wsi, static_cast<int>(reason), in, len);
}

}  // namespace

WsClient::WsClient(uint16_t port, std::string path, std::string protocol)
    : path_(std::move(path)), protocol_(std::move(protocol)), port_(port) {
  static const lws_protocols protocols[] = {{"test-client", trampoline, 0, 65536, 0, nullptr, 0},
                                            {nullptr, nullptr, 0, 0, 0, nullptr, 0}};
  lws_set_log_level(LLL_ERR, nullptr);
  lws_context_creation_info info;
  std::memset(&info, 0, sizeof(info));
  info.port = CONTEXT_PORT_NO_LISTEN;
  info.protocols = protocols;
  info.user = this;
  info.fd_limit_per_thread = 64;
  context_ = lws_create_context(&info);
  lws_client_connect_info c;
  std::memset(&c, 0, sizeof(c));
  c.context = context_;
  c.address = "127.0.0.1";
  c.port = port_;
  c.path = path_.c_str();
  c.host = "127.0.0.1";
  c.origin = "127.0.0.1";
  c.protocol = protocol_.empty() ? nullptr : protocol_.c_str();
  c.pwsi = &wsi_;
  if (context_ == nullptr || lws_client_connect_via_info(&c) == nullptr) {
    std::lock_guard lock(mutex_);
    closed_ = true;
  }
  thread_ = std::thread([this] { run(); });
}

WsClient::~WsClient() {
  {
    std::lock_guard lock(mutex_);
    stop_ = true;
  }
  if (context_ != nullptr) lws_cancel_service(context_);
  thread_.join();
  if (context_ != nullptr) lws_context_destroy(context_);
}

void WsClient::run() {
  while (true) {
    {
      std::lock_guard lock(mutex_);
      if (stop_) return;
    }
    if (context_ == nullptr || lws_service(context_, 0) < 0) return;
  }
}

int WsClient::callback(lws* wsi, int reason, void* in, size_t len) {
  switch (reason) {
    case LWS_CALLBACK_CLIENT_ESTABLISHED: {
      std::lock_guard lock(mutex_);
      connected_ = true;
      changed_.notify_all();
      if (!outbox_.empty()) lws_callback_on_writable(wsi);
      return 0;
    }
    case LWS_CALLBACK_CLIENT_RECEIVE: {
      std::lock_guard lock(mutex_);
      if (lws_is_first_fragment(wsi)) rx_.clear();
      rx_.append(static_cast<const char*>(in), len);
      if (lws_is_final_fragment(wsi)) {
        (lws_frame_is_binary(wsi) ? binaries_ : texts_).push_back(std::move(rx_));
        rx_.clear();
        changed_.notify_all();
      }
      return 0;
    }
    case LWS_CALLBACK_WS_PEER_INITIATED_CLOSE: {
      std::lock_guard lock(mutex_);
      const auto* p = static_cast<const uint8_t*>(in);
      if (len >= 2) {
        close_code_ = (p[0] << 8) | p[1];
        close_reason_.assign(reinterpret_cast<const char*>(p) + 2, len - 2);
      }
      return 0;
    }
    case LWS_CALLBACK_CLIENT_WRITEABLE: {
      std::string text;
      bool binary = false;
      bool more = false;
      {
        std::lock_guard lock(mutex_);
        if (want_close_) {
          lws_close_reason(wsi, LWS_CLOSE_STATUS_NORMAL, nullptr, 0);
          return -1;
        }
        if (outbox_.empty()) return 0;
        text = std::move(outbox_.front().first);
        binary = outbox_.front().second;
        outbox_.pop_front();
        more = !outbox_.empty();
      }
      std::vector<uint8_t> buffer(LWS_PRE + text.size());
      std::memcpy(buffer.data() + LWS_PRE, text.data(), text.size());
      if (lws_write(wsi, buffer.data() + LWS_PRE, text.size(),
                    binary ? LWS_WRITE_BINARY : LWS_WRITE_TEXT) < static_cast<int>(text.size())) {
        return -1;
      }
      if (more) lws_callback_on_writable(wsi);
      return 0;
    }
    case LWS_CALLBACK_EVENT_WAIT_CANCELLED: {
      std::lock_guard lock(mutex_);
      if (wsi_ != nullptr && connected_ && !closed_ && (!outbox_.empty() || want_close_)) {
        lws_callback_on_writable(wsi_);
      }
      return 0;
    }
    case LWS_CALLBACK_CLIENT_CONNECTION_ERROR:
    case LWS_CALLBACK_CLIENT_CLOSED: {
      std::lock_guard lock(mutex_);
      closed_ = true;
      wsi_ = nullptr;
      changed_.notify_all();
      return 0;
    }
    default:
      break;
  }
  return lws_callback_http_dummy(wsi, static_cast<lws_callback_reasons>(reason), nullptr, in, len);
}

bool WsClient::waitConnected(std::chrono::milliseconds timeout) {
  std::unique_lock lock(mutex_);
  changed_.wait_for(lock, timeout, [&] { return connected_ || closed_; });
  return connected_ && !closed_;
}

void WsClient::send(std::string text) {
  {
    std::lock_guard lock(mutex_);
    outbox_.emplace_back(std::move(text), false);
  }
  lws_cancel_service(context_);
}

void WsClient::sendBinary(std::string bytes) {
  {
    std::lock_guard lock(mutex_);
    outbox_.emplace_back(std::move(bytes), true);
  }
  lws_cancel_service(context_);
}

void WsClient::close() {
  {
    std::lock_guard lock(mutex_);
    want_close_ = true;
  }
  lws_cancel_service(context_);
}

std::optional<std::string> WsClient::waitText(const std::string& needle,
                                              std::chrono::milliseconds timeout, size_t from,
                                              size_t* index) {
  std::unique_lock lock(mutex_);
  std::optional<std::string> found;
  changed_.wait_for(lock, timeout, [&] {
    for (size_t i = from; i < texts_.size(); ++i) {
      if (texts_[i].find(needle) != std::string::npos) {
        found = texts_[i];
        if (index != nullptr) *index = i;
        return true;
      }
    }
    return closed_;
  });
  return found;
}

bool WsClient::waitBinaries(size_t count, std::chrono::milliseconds timeout) {
  std::unique_lock lock(mutex_);
  return changed_.wait_for(lock, timeout, [&] { return binaries_.size() >= count; });
}

std::optional<int> WsClient::waitClosed(std::chrono::milliseconds timeout) {
  std::unique_lock lock(mutex_);
  if (!changed_.wait_for(lock, timeout, [&] { return closed_; })) return std::nullopt;
  return close_code_;
}

std::vector<std::string> WsClient::texts() {
  std::lock_guard lock(mutex_);
  return texts_;
}
std::vector<std::string> WsClient::binaries() {
  std::lock_guard lock(mutex_);
  return binaries_;
}
int WsClient::closeCode() {
  std::lock_guard lock(mutex_);
  return close_code_;
}
std::string WsClient::closeReason() {
  std::lock_guard lock(mutex_);
  return close_reason_;
}
bool WsClient::isClosed() {
  std::lock_guard lock(mutex_);
  return closed_;
}

}  // namespace metawall::testing

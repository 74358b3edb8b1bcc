// Fuzz target: metawall-webd's decoder of the page's WebSocket messages (libs/web
// phone_message.h), which reads what any browser that reaches webd's port may send. Whatever the
// bytes: a message only of at most 4096 bytes, with every number finite and within the bounds
// the header states; otherwise an error that says what is wrong; never a crash or a throw.
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <cstdlib>
#include <string_view>
#include <variant>

#include "metawall/web/phone_message.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  using namespace metawall::web;
  const std::string_view text(reinterpret_cast<const char*>(data), size);
  const auto message = decodePhoneMessage(text);
  if (!message) {
    if (message.error().message().empty()) std::abort();
    return 0;
  }
  if (size > kMaxPhoneMessageBytes) std::abort();
  if (const auto* g = std::get_if<GazeMessage>(&*message)) {
    if (!(g->x >= 0 && g->x <= 1 && g->y >= 0 && g->y <= 1)) std::abort();
    if (g->id > kMaxMessageId) std::abort();
  } else if (const auto* a = std::get_if<AxesMessage>(&*message)) {
    for (const auto& axis : a->axes) {
      if (!std::isfinite(axis.x) || !std::isfinite(axis.y)) std::abort();
      if (std::hypot(axis.x, axis.y) > kMaxAxisLength * (1 + 1e-9)) std::abort();
    }
  } else if (const auto* z = std::get_if<ZoomMessage>(&*message)) {
    if (!(z->zoom >= kMinZoom && z->zoom <= kMaxZoom)) std::abort();
  } else if (const auto* p = std::get_if<PingMessage>(&*message)) {
    if (p->id > kMaxMessageId) std::abort();
  }
  return 0;
}

#include "metawall/web/phone_message.h"

#include <cmath>

#include <fmt/format.h>
#include <nlohmann/json.hpp>

namespace metawall::web {
namespace {

using core::Error;
using nlohmann::json;

std::string typeName(const json& j) {
  switch (j.type()) {
    case json::value_t::null:
      return "null";
    case json::value_t::boolean:
      return "a boolean";
    case json::value_t::string:
      return "a string";
    case json::value_t::array:
      return "an array";
    case json::value_t::object:
      return "an object";
    default:
      return "a number";
  }
}

// Every member of `message` is one of `allowed`.
core::Status onlyFields(const json& message, std::string_view type,
                        std::initializer_list<std::string_view> allowed) {
  for (const auto& [name, value] : message.items()) {
    bool known = false;
    for (const auto a : allowed) known = known || name == a;
    if (!known) return Error(fmt::format("{}.{}: unknown field", type, name));
  }
  return {};
}

core::Result<const json*> field(const json& message, std::string_view type, std::string_view name) {
  const auto it = message.find(name);
  if (it == message.end()) return Error(fmt::format("{}.{}: missing", type, name));
  return &*it;
}

core::Result<double> finiteNumber(const json& v, std::string_view path) {
  if (!v.is_number()) return Error(fmt::format("{}: expected a number, got {}", path, typeName(v)));
  const double d = v.get<double>();
  if (!std::isfinite(d)) return Error(fmt::format("{}: must be finite", path));
  return d;
}

core::Result<double> numberIn(const json& message, std::string_view type, std::string_view name,
                              double lo, double hi) {
  auto v = field(message, type, name);
  if (!v) return v.error();
  const std::string path = fmt::format("{}.{}", type, name);
  auto d = finiteNumber(**v, path);
  if (!d) return d.error();
  if (*d < lo || *d > hi) return Error(fmt::format("{}: {} is outside [{}, {}]", path, *d, lo, hi));
  return *d;
}

core::Result<uint64_t> idOf(const json& message, std::string_view type) {
  auto v = field(message, type, "id");
  if (!v) return v.error();
  const json& j = **v;
  const std::string path = fmt::format("{}.id", type);
  if (j.is_number_unsigned()) {
    const auto id = j.get<uint64_t>();
    if (id <= kMaxMessageId) return id;
  } else if (j.is_number_integer()) {
    // Signed only when negative (nlohmann stores non-negative integers unsigned).
  } else if (j.is_number_float()) {
    const double d = j.get<double>();
    if (std::isfinite(d) && d >= 0 && d <= static_cast<double>(kMaxMessageId) &&
        d == std::floor(d)) {
      return static_cast<uint64_t>(d);
    }
  } else {
    return Error(fmt::format("{}: expected an integer, got {}", path, typeName(j)));
  }
  return Error(fmt::format("{}: {} is not an integer in 0..2^53", path, j.dump()));
}

core::Result<PhoneMessage> decodeObject(const json& message) {
  if (!message.is_object()) {
    return Error(fmt::format("message: expected a JSON object, got {}", typeName(message)));
  }
  const auto type_it = message.find("type");
  if (type_it == message.end()) return Error("type: missing");
  if (!type_it->is_string()) {
    return Error(fmt::format("type: expected a string, got {}", typeName(*type_it)));
  }
  const std::string type = type_it->get<std::string>();
  if (type == "hello") {
    if (auto s = onlyFields(message, type, {"type", "token"}); !s) return s.error();
    auto t = field(message, type, "token");
    if (!t) return t.error();
    if (!(*t)->is_string()) {
      return Error(fmt::format("hello.token: expected a string, got {}", typeName(**t)));
    }
    return PhoneMessage(HelloMessage{(*t)->get<std::string>()});
  }
  if (type == "gaze") {
    if (auto s = onlyFields(message, type, {"type", "x", "y", "id"}); !s) return s.error();
    GazeMessage g;
    auto x = numberIn(message, type, "x", 0, 1);
    if (!x) return x.error();
    auto y = numberIn(message, type, "y", 0, 1);
    if (!y) return y.error();
    auto id = idOf(message, type);
    if (!id) return id.error();
    g.x = *x;
    g.y = *y;
    g.id = *id;
    return PhoneMessage(g);
  }
  if (type == "axes") {
    if (auto s = onlyFields(message, type, {"type", "axes"}); !s) return s.error();
    auto a = field(message, type, "axes");
    if (!a) return a.error();
    const json& list = **a;
    if (!list.is_array()) {
      return Error(fmt::format("axes.axes: expected an array, got {}", typeName(list)));
    }
    if (list.size() != 3) {
      return Error(fmt::format("axes.axes: {} handles, expected 3 (X, Y, Z)", list.size()));
    }
    AxesMessage m;
    for (size_t i = 0; i < 3; ++i) {
      const std::string path = fmt::format("axes.axes[{}]", i);
      const json& pair = list[i];
      if (!pair.is_array() || pair.size() != 2) {
        return Error(fmt::format("{}: expected [x, y]", path));
      }
      auto x = finiteNumber(pair[0], path + "[0]");
      if (!x) return x.error();
      auto y = finiteNumber(pair[1], path + "[1]");
      if (!y) return y.error();
      const double length = std::hypot(*x, *y);
      // A hair of slack: the page caps the length in floating point, as axisAt does.
      if (length > kMaxAxisLength * (1 + 1e-9)) {
        return Error(fmt::format("{}: length {} is more than {}", path, length, kMaxAxisLength));
      }
      m.axes[i] = {*x, *y};
    }
    return PhoneMessage(m);
  }
  if (type == "zoom") {
    if (auto s = onlyFields(message, type, {"type", "zoom"}); !s) return s.error();
    auto z = numberIn(message, type, "zoom", kMinZoom, kMaxZoom);
    if (!z) return z.error();
    return PhoneMessage(ZoomMessage{*z});
  }
  if (type == "ping") {
    if (auto s = onlyFields(message, type, {"type", "id"}); !s) return s.error();
    auto id = idOf(message, type);
    if (!id) return id.error();
    return PhoneMessage(PingMessage{*id});
  }
  // Printable ASCII of the first 32 bytes: the type is the page's text, shown in a log.
  std::string shown;
  for (const char c : std::string_view(type).substr(0, 32)) {
    shown.push_back(c >= 0x20 && c < 0x7f ? c : '?');
  }
  return Error(fmt::format("type: '{}' is not one of hello, gaze, axes, zoom, ping", shown));
}

}  // namespace

core::Result<PhoneMessage> decodePhoneMessage(std::string_view text) {
  if (text.size() > kMaxPhoneMessageBytes) {
    return Error(fmt::format("message: longer than {} bytes", kMaxPhoneMessageBytes));
  }
  // No exceptions: a parse error is a discarded value; depth is bounded by the size.
  const json message = json::parse(text, nullptr, false);
  if (message.is_discarded()) return Error("not JSON");
  return decodeObject(message);
}

}  // namespace metawall::web

#include "metawall/scanout/kms_spec.h"

#include <cctype>

#include <fmt/format.h>

#include "metawall/core/text.h"

namespace metawall::scanout {
namespace {

constexpr std::string_view kKmsGrammar =
    "expected CONNECTOR[@WxH[@HZ]][:cC_rR], e.g. HDMI-A-1@1920x1080@60";

// The whole of `text` as a decimal int in [lo, hi].
std::optional<int> parseInt(std::string_view text, int lo, int hi) {
  const std::optional<int> value = core::parseInt<int>(text);
  if (!value || *value < lo || *value > hi) return std::nullopt;
  return value;
}

}  // namespace

core::Result<ModeSpec> parseModeSpec(std::string_view text) {
  const auto bad = [&] {
    return core::Error(
        fmt::format("bad mode '{}': expected WxH or WxH@HZ, e.g. 1920x1080@60", text));
  };
  const size_t x = text.find('x');
  if (x == std::string_view::npos) return bad();
  std::string_view rest = text.substr(x + 1);
  std::string_view refresh;
  if (const size_t at = rest.find('@'); at != std::string_view::npos) {
    refresh = rest.substr(at + 1);
    rest = rest.substr(0, at);
    if (refresh.empty()) return bad();
  }
  const auto width = parseInt(text.substr(0, x), 1, 16384);
  const auto height = parseInt(rest, 1, 16384);
  if (!width || !height) return bad();
  ModeSpec mode{*width, *height, 0};
  if (!refresh.empty()) {
    const auto hz = parseInt(refresh, 1, 1000);
    if (!hz) return bad();
    mode.refresh_hz = *hz;
  }
  return mode;
}

core::Result<TileCoord> parseTileCoord(std::string_view text) {
  const auto bad = [&] {
    return core::Error(
        fmt::format("bad tile '{}': expected c{{column}}_r{{row}}, e.g. c1_r0", text));
  };
  if (text.size() < 5 || text[0] != 'c') return bad();
  const size_t sep = text.find("_r");
  if (sep == std::string_view::npos) return bad();
  const auto column = parseInt(text.substr(1, sep - 1), 0, 1 << 20);
  const auto row = parseInt(text.substr(sep + 2), 0, 1 << 20);
  if (!column || !row) return bad();
  return TileCoord{*column, *row};
}

core::Result<KmsSpec> parseKmsSpec(std::string_view text) {
  KmsSpec spec;
  std::string_view rest = text;
  if (const size_t colon = rest.rfind(':'); colon != std::string_view::npos) {
    auto tile = parseTileCoord(rest.substr(colon + 1));
    if (!tile) return tile.error().context(fmt::format("bad KMS output '{}'", text));
    spec.tile = *tile;
    rest = rest.substr(0, colon);
  }
  std::string_view connector = rest;
  if (const size_t at = rest.find('@'); at != std::string_view::npos) {
    connector = rest.substr(0, at);
    auto mode = parseModeSpec(rest.substr(at + 1));
    if (!mode) return mode.error().context(fmt::format("bad KMS output '{}'", text));
    spec.mode = *mode;
  }
  for (const char c : connector) {
    if (!std::isalnum(static_cast<unsigned char>(c)) && c != '-' && c != '_') {
      return core::Error(fmt::format("bad KMS output '{}': connector '{}' has a '{}'; {}", text,
                                     connector, c, kKmsGrammar));
    }
  }
  spec.connector = std::string(connector);
  return spec;
}

}  // namespace metawall::scanout

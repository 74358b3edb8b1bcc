// The text form of a KMS output: which connector and which mode, e.g. "HDMI-A-1@1920x1080@60".
// Parsing is pure and always built; the sink itself (kms_sink.h) needs libdrm.
#pragma once

#include <optional>
#include <string>
#include <string_view>

#include "metawall/core/result.h"
#include "metawall/scanout/wall_canvas.h"

namespace metawall::scanout {

// A display mode: width × height pixels at refresh_hz (0: any refresh rate).
struct ModeSpec {
  int width = 0, height = 0, refresh_hz = 0;
  bool operator==(const ModeSpec&) const = default;
};

// CONNECTOR[@WxH[@HZ]][:cC_rR]
//   CONNECTOR  a DRM connector name as the kernel names it: "HDMI-A-1", "DP-2", "eDP-1"; empty
//              means the first connected connector
//   @WxH[@HZ]  the mode; absent means the connector's preferred mode
//   :cC_rR     which of the compositor's tiles the connector shows; absent means its first one
// Examples: "" · "HDMI-A-1" · "DP-1@1920x1080" · "@3840x2160@30" · "HDMI-A-2@1920x1080@60:c1_r0".
struct KmsSpec {
  std::string connector;
  std::optional<ModeSpec> mode;
  std::optional<TileCoord> tile;
  bool operator==(const KmsSpec&) const = default;
};

// Parses "WxH" or "WxH@HZ" (sizes 1–16384, refresh 1–1000). Errors quote the text:
// "bad mode '1920x': expected WxH or WxH@HZ, e.g. 1920x1080@60".
core::Result<ModeSpec> parseModeSpec(std::string_view text);
// Parses the grammar above. Errors quote the text and show the grammar.
core::Result<KmsSpec> parseKmsSpec(std::string_view text);
// Parses "c{column}_r{row}", e.g. "c2_r0".
core::Result<TileCoord> parseTileCoord(std::string_view text);

}  // namespace metawall::scanout

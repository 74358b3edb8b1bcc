// metawall-ctl pair's parts: the web handheld page's URL for a device, its QR code as terminal
// text and as a PNG the wall can show (docs/ARCHITECTURE.md "Web handheld").
#pragma once

#include <cstdint>
#include <filesystem>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "metawall/core/result.h"

namespace metawall::ctl {

// "30m", "12h", "7d", "90s" as seconds; nullopt when not a positive whole number with one of
// those units, or more than 366 days.
std::optional<int64_t> parseDuration(std::string_view text);

// A QR code's modules, row-major, true = dark; `size` modules a side.
struct QrModules {
  int size = 0;
  std::vector<bool> dark;
  bool at(int x, int y) const { return dark[static_cast<size_t>(y * size + x)]; }
};
// `text` encoded as 8-bit data at error correction level M (libqrencode).
core::Result<QrModules> encodeQr(const std::string& text);

// The code as lines of UTF-8 half blocks, two module rows per line, with a quiet zone of 4
// modules: light modules are drawn (block characters), dark ones left blank, for a terminal with
// a dark background (phones' scanners read either polarity).
std::string qrText(const QrModules& qr);
// Writes the code as a PNG (black on white, `scale` pixels a module, the 4-module quiet zone)
// atomically to `path`.
core::Status writeQrPng(const QrModules& qr, const std::filesystem::path& path, int scale = 8);

}  // namespace metawall::ctl

#include "pair.h"

#include <qrencode.h>

#include <cerrno>
#include <cstring>

#include <fmt/format.h>

#include "metawall/scanout/png_io.h"

namespace metawall::ctl {
namespace {

// The quiet zone ISO/IEC 18004 asks for around a code.
constexpr int kQuietZone = 4;

}  // namespace

std::optional<int64_t> parseDuration(std::string_view text) {
  if (text.size() < 2 || text.size() > 12) return std::nullopt;
  int64_t n = 0;
  for (const char c : text.substr(0, text.size() - 1)) {
    if (c < '0' || c > '9') return std::nullopt;
    n = n * 10 + (c - '0');
  }
  int64_t unit = 0;
  switch (text.back()) {
    case 's':
      unit = 1;
      break;
    case 'm':
      unit = 60;
      break;
    case 'h':
      unit = 3600;
      break;
    case 'd':
      unit = 86400;
      break;
    default:
      return std::nullopt;
  }
  const int64_t seconds = n * unit;
  if (seconds <= 0 || seconds > 366 * int64_t{86400}) return std::nullopt;
  return seconds;
}

core::Result<QrModules> encodeQr(const std::string& text) {
  QRcode* code = QRcode_encodeString8bit(text.c_str(), 0, QR_ECLEVEL_M);
  if (code == nullptr) {
    return core::Error(fmt::format("QR code of '{}': {}", text, std::strerror(errno)));
  }
  QrModules qr;
  qr.size = code->width;
  qr.dark.resize(static_cast<size_t>(code->width) * static_cast<size_t>(code->width));
  for (size_t i = 0; i < qr.dark.size(); ++i) qr.dark[i] = (code->data[i] & 1) != 0;
  QRcode_free(code);
  return qr;
}

std::string qrText(const QrModules& qr) {
  const int n = qr.size + 2 * kQuietZone;
  const auto light = [&](int x, int y) {
    x -= kQuietZone;
    y -= kQuietZone;
    if (x < 0 || y < 0 || x >= qr.size || y >= qr.size) return true;
    return !qr.at(x, y);
  };
  std::string out;
  for (int y = 0; y < n; y += 2) {
    for (int x = 0; x < n; ++x) {
      const bool top = light(x, y), bottom = y + 1 < n ? light(x, y + 1) : false;
      out += top && bottom ? "\u2588" : top ? "\u2580" : bottom ? "\u2584" : " ";
    }
    out += '\n';
  }
  return out;
}

core::Status writeQrPng(const QrModules& qr, const std::filesystem::path& path, int scale) {
  const int n = (qr.size + 2 * kQuietZone) * scale;
  std::vector<uint8_t> rgba(static_cast<size_t>(n) * static_cast<size_t>(n) * 4, 255);
  for (int y = 0; y < qr.size; ++y) {
    for (int x = 0; x < qr.size; ++x) {
      if (!qr.at(x, y)) continue;
      for (int dy = 0; dy < scale; ++dy) {
        for (int dx = 0; dx < scale; ++dx) {
          const size_t px = static_cast<size_t>((y + kQuietZone) * scale + dy) * n +
                            static_cast<size_t>((x + kQuietZone) * scale + dx);
          rgba[px * 4 + 0] = rgba[px * 4 + 1] = rgba[px * 4 + 2] = 0;
        }
      }
    }
  }
  return scanout::writePngAtomic(path, n, n, rgba, static_cast<size_t>(n) * 4);
}

}  // namespace metawall::ctl

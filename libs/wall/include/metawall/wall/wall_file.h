// Loading and validating a wall file (protobuf text format, schema proto/metawall/v1/wall.proto).
// Every error names the file, the line and column where protobuf's parser put the field, and the
// field's path: "paper-3x3.textproto:12:3: compositors[2].tiles[0].column: 3 is outside 0..2".
// A field that is missing is reported at the block that should hold it (or the file for the top
// level). Validation covers everything a daemon relies on, so no daemon checks it again: among
// the rest, every tile ("c2_r1") has exactly one compositor, and no two listeners (stated's
// addresses, compositors' listen and metrics, renderers' metrics; port 0 aside) share a
// HOST:PORT, either error naming both fields. A mistyped field name gets the nearest of its
// message's fields: '... has no field named "colums"; did you mean "columns"?'. What a valid wall
// may still do badly is wall_warnings.h's.
#pragma once

#include <cstdint>
#include <string>
#include <string_view>
#include <vector>

// The wall file's addresses (stated.udp, stated.http, compositors[].listen) are HOST:PORT text;
// validation accepts what parseHostPort accepts, and the users of those fields parse them with it.
#include "metawall/core/host_port.h"
#include "metawall/core/result.h"
#include "metawall/v1/wall.pb.h"

namespace metawall::wall {

// Most tiles across or down, and the range of tile pixel sizes, that a wall file may ask for.
inline constexpr uint32_t kMaxTilesPerSide = 64;
inline constexpr uint32_t kMinTilePx = 16;
inline constexpr uint32_t kMaxTilePx = 16384;
// Bounds on what one wall may ask of the machines that run it, checked before any daemon
// allocates or forks: renderers (each one process), levels, and the pixels one compositor holds:
// colour and depth, 8 bytes per pixel, of its tiles in every slot of its frame ring
// (frames_in_flight + 1 frames). 768 Mpx is 6 GiB: 256 Mpx of tiles at the default 2 frames in
// flight. A wall above them is refused with what to change.
inline constexpr uint32_t kMaxRenderers = 1024;
inline constexpr uint32_t kMaxLevels = 16;
inline constexpr uint64_t kMaxCompositorRingPixels = uint64_t{768} << 20;
inline constexpr uint32_t kDefaultBorderBandPx = 4;
inline constexpr uint32_t kDefaultFramesInFlight = 2;
inline constexpr uint32_t kDefaultFrameDeadlineMs = 500;
inline constexpr uint32_t kDefaultStaleAfterMs = 2000;
inline constexpr double kDefaultFoveaTauPx = 0.5;
inline constexpr double kDefaultQualityFloor = 0.25;
inline constexpr double kDefaultMaxTrianglesPerPx = 1.0;
// The web handheld's phones (WebHandheld): devices first_device .. first_device + max_phones - 1.
inline constexpr uint32_t kDefaultWebFirstDevice = 100;
inline constexpr uint32_t kDefaultWebMaxPhones = 8;
inline constexpr uint32_t kMaxWebPhones = 64;

// Reads `path`, parses it and validates it. The returned message has defaults filled in
// (border_band_px, frames_in_flight, frame_deadline_ms, stale_after_ms, renderer hosts, lod,
// fovea_tau_px, quality_floor, and where there is a web section its first_device and
// max_phones).
core::Result<v1::WallFile> loadWallFile(const std::string& path);

// The same from text already in memory; `name` is the file name used in messages. Pure: reads
// no files (keys_file is only checked for form).
core::Result<v1::WallFile> parseWallFile(std::string_view text, std::string_view name);

// Pixel size of the whole plane, bezels included. Precondition: a validated wall.
uint32_t wallWidthPx(const v1::WallFile& wall);
uint32_t wallHeightPx(const v1::WallFile& wall);

// Scales of the pyramid's levels: the file's, or 1, 2, ... up to the smallest scale whose
// viewport covers the whole plane. Precondition: a validated wall.
std::vector<uint32_t> levelScales(const v1::WallFile& wall);

// 64-bit fingerprint of what a data set depends on: tile grid, pixels, bezels, physical size,
// viewer distance, acuity, levels and the number of renderers. Addresses and ports are left out
// so a launcher may move daemons without invalidating data sets. FNV-1a over a canonical text.
uint64_t wallFingerprint(const v1::WallFile& wall);

}  // namespace metawall::wall

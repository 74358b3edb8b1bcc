// makeSink: a sink from the text of an `--out` flag, for the compositor daemon and tools.
#pragma once

#include <filesystem>
#include <functional>
#include <memory>
#include <string>
#include <string_view>
#include <vector>

#include "metawall/scanout/sink.h"
#include "metawall/scanout/wall_canvas.h"
#include "metawall/wall/geometry.h"

namespace metawall::scanout {

// What a sink needs to know beyond its spec.
struct SinkContext {
  wall::WallGeometry geometry;  // the wall; must pass wall::validateGeometry
  // The tiles this compositor scans out (for movie-tile, window, kms); empty means every tile of
  // the wall (the master compositor or a single-process run).
  std::vector<TileCoord> tiles;
  int fps = 30;                   // movies
  uint32_t bezel_rgb = 0x000000;  // stitched outputs, 0xRRGGBB
  std::filesystem::path kms_device = "/dev/dri/card0";
  std::string window_title = "metawall";
  std::function<void()> on_window_close;    // see WindowOptions::on_close
  std::function<void(char)> on_window_key;  // see WindowOptions::on_key
};

// The specs, one per sink:
//   png:DIR                    PngTileSink: DIR/tiles/c{col}_r{row}/frame_NNNNN.png
//   wall:DIR                   StitchedWallSink: DIR/wall/frame_NNNNN.png
//   movie:FILE.mp4             MovieSink of the whole wall stitched
//   thumb:FILE[@WxH]           ThumbnailSink: the whole wall stitched (ctx.tiles, when given,
//                              are the tiles it waits for), scaled to fit WxH (default 480x270,
//                              aspect kept), FILE replaced atomically at most every 200 ms
//   movie-tile:FILE.mp4        MovieSink of the compositor's tile; with several tiles, FILE must
//                              hold "{col}" and "{row}" and there is one movie per tile
//   window[:wall][@WxH]        WindowSink of the compositor's tiles (":wall": the whole wall),
//                              window size WxH (default: fit in 1280×720)
//   kms[:SPEC]                 KmsSink on ctx.kms_device, SPEC as in parseKmsSpec
//                              (only where built with libdrm)
// Errors say what is wrong with the spec (the caller puts the spec, and its flag, in front); an
// unknown kind lists the valid ones. Opening errors come from the sink (e.g. no display, no KMS
// device).
core::Result<std::unique_ptr<Sink>> makeSink(std::string_view spec, const SinkContext& ctx);

// The valid spec forms as one line, for --help and error messages.
std::string sinkSpecHelp();

}  // namespace metawall::scanout

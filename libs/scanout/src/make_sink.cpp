#include "metawall/scanout/make_sink.h"

#include <algorithm>

#include <fmt/format.h>

#include "metawall/scanout/kms_sink.h"
#include "metawall/scanout/kms_spec.h"
#include "metawall/scanout/movie_sink.h"
#include "metawall/scanout/png_tile_sink.h"
#include "metawall/scanout/sink_group.h"
#include "metawall/scanout/stitched_wall_sink.h"
#include "metawall/scanout/thumbnail_sink.h"
#include "metawall/scanout/window_sink.h"

namespace metawall::scanout {
namespace {

// "{col}" and "{row}" in `pattern` replaced by the tile's column and row.
std::string expandTile(std::string pattern, TileCoord tile) {
  for (const auto& [key, value] : {std::pair<std::string_view, int>{"{col}", tile.column},
                                   std::pair<std::string_view, int>{"{row}", tile.row}}) {
    for (size_t at = pattern.find(key); at != std::string::npos; at = pattern.find(key, at)) {
      const std::string text = std::to_string(value);
      pattern.replace(at, key.size(), text);
      at += text.size();
    }
  }
  return pattern;
}

std::vector<TileCoord> tilesOf(const SinkContext& ctx) {
  if (!ctx.tiles.empty()) return ctx.tiles;
  std::vector<TileCoord> all;
  for (int row = 0; row < ctx.geometry.rows; ++row) {
    for (int column = 0; column < ctx.geometry.columns; ++column) all.push_back({column, row});
  }
  return all;
}

core::Status checkTiles(const SinkContext& ctx) {
  for (const TileCoord& t : ctx.tiles) {
    if (t.column < 0 || t.column >= ctx.geometry.columns || t.row < 0 ||
        t.row >= ctx.geometry.rows) {
      return core::Error(fmt::format("tile c{}_r{} is outside the wall's {}x{} tiles", t.column,
                                     t.row, ctx.geometry.columns, ctx.geometry.rows));
    }
  }
  return {};
}

core::Result<std::unique_ptr<Sink>> makeMovieTiles(const std::string& pattern,
                                                   const SinkContext& ctx) {
  const std::vector<TileCoord> tiles = tilesOf(ctx);
  const bool has_placeholders =
      pattern.find("{col}") != std::string::npos && pattern.find("{row}") != std::string::npos;
  if (tiles.size() > 1 && !has_placeholders) {
    return core::Error(fmt::format(
        "this compositor scans out {} tiles; put {{col}} and {{row}} in the file name, e.g. "
        "movie-tile:out/c{{col}}_r{{row}}.mp4",
        tiles.size()));
  }
  auto group = std::make_unique<SinkGroup>();
  for (const TileCoord& t : tiles) {
    auto movie = MovieSink::open(expandTile(pattern, t), ctx.geometry,
                                 MovieSource::tile(t.column, t.row), ctx.fps);
    if (!movie) return movie.error();
    if (tiles.size() == 1) return std::unique_ptr<Sink>(std::move(*movie));
    group->add(std::move(*movie));
  }
  return std::unique_ptr<Sink>(std::move(group));
}

core::Result<std::unique_ptr<Sink>> makeWindow(std::string_view arg, const SinkContext& ctx) {
  WindowOptions options;
  options.title = ctx.window_title;
  options.bezel_rgb = ctx.bezel_rgb;
  options.on_close = ctx.on_window_close;
  options.on_key = ctx.on_window_key;
  std::string_view what = arg;
  if (const size_t at = arg.find('@'); at != std::string_view::npos) {
    auto size = parseModeSpec(arg.substr(at + 1));
    if (!size) return size.error();
    if (size->refresh_hz != 0) return core::Error("a window has a size WxH, not a refresh rate");
    options.width = size->width;
    options.height = size->height;
    what = arg.substr(0, at);
  }
  if (what == "wall") {
    options.region = ctx.geometry.planeRect();
  } else if (what.empty()) {
    const std::vector<TileCoord> tiles = tilesOf(ctx);
    options.region = boundingRect(ctx.geometry, tiles);
  } else {
    return core::Error(
        fmt::format("unknown window view '{}': expected window, window:wall, "
                    "window@WxH or window:wall@WxH",
                    what));
  }
  auto window = WindowSink::open(ctx.geometry, std::move(options));
  if (!window) return window.error();
  return std::unique_ptr<Sink>(std::move(*window));
}

core::Result<std::unique_ptr<Sink>> makeKms(std::string_view arg, const SinkContext& ctx) {
  auto spec = parseKmsSpec(arg);
  if (!spec) return spec.error();
  const std::vector<TileCoord> tiles = tilesOf(ctx);
  TileCoord tile = tiles.front();
  if (spec->tile) {
    if (std::find(tiles.begin(), tiles.end(), *spec->tile) == tiles.end()) {
      return core::Error(fmt::format("tile c{}_r{} is not one of this compositor's tiles",
                                     spec->tile->column, spec->tile->row));
    }
    tile = *spec->tile;
  }
#ifdef METAWALL_HAVE_KMS
  KmsOptions options;
  options.device = ctx.kms_device;
  options.spec = *spec;
  options.tile = tile;
  auto kms = KmsSink::open(options);
  if (!kms) return kms.error();
  return std::unique_ptr<Sink>(std::move(*kms));
#else
  (void)tile;
  return core::Error("this build has no KMS output (libdrm was not found at build time)");
#endif
}

core::Result<std::unique_ptr<Sink>> makeSinkOf(std::string_view kind, std::string_view arg,
                                               bool has_colon, const SinkContext& ctx) {
  const auto needs = [&](std::string_view form) {
    return core::Error(fmt::format("{} needs an argument: {}", kind, form));
  };
  const bool needs_geometry = kind != "png";
  if (needs_geometry) {
    if (core::Status valid = wall::validateGeometry(ctx.geometry); !valid) return valid.error();
    if (core::Status valid = checkTiles(ctx); !valid) return valid.error();
  }
  if (kind == "png") {
    if (!has_colon || arg.empty()) return needs("png:DIR");
    return std::unique_ptr<Sink>(std::make_unique<PngTileSink>(std::string(arg)));
  }
  if (kind == "wall") {
    if (!has_colon || arg.empty()) return needs("wall:DIR");
    return std::unique_ptr<Sink>(
        std::make_unique<StitchedWallSink>(std::string(arg), ctx.geometry, ctx.bezel_rgb));
  }
  if (kind == "movie") {
    if (!has_colon || arg.empty()) return needs("movie:FILE.mp4");
    auto movie =
        MovieSink::open(std::string(arg), ctx.geometry, MovieSource::wall(ctx.bezel_rgb), ctx.fps);
    if (!movie) return movie.error();
    return std::unique_ptr<Sink>(std::move(*movie));
  }
  if (kind == "thumb") {
    if (!has_colon || arg.empty()) return needs("thumb:FILE[@WxH]");
    auto spec = parseThumbnailSpec(arg);
    if (!spec) return spec.error();
    ThumbnailOptions options;
    options.path = spec->path;
    options.max_width = spec->width;
    options.max_height = spec->height;
    options.bezel_rgb = ctx.bezel_rgb;
    options.tiles = ctx.tiles;
    auto thumb = ThumbnailSink::open(ctx.geometry, std::move(options));
    if (!thumb) return thumb.error();
    return std::unique_ptr<Sink>(std::move(*thumb));
  }
  if (kind == "movie-tile") {
    if (!has_colon || arg.empty()) return needs("movie-tile:FILE.mp4");
    return makeMovieTiles(std::string(arg), ctx);
  }
  if (kind == "window") return makeWindow(arg, ctx);
  if (kind == "kms") return makeKms(arg, ctx);
  return core::Error(
      fmt::format("unknown output kind '{}'; valid outputs: {}", kind, sinkSpecHelp()));
}

}  // namespace

std::string sinkSpecHelp() {
  std::string help =
      "png:DIR, wall:DIR, thumb:FILE.png[@WxH], movie:FILE.mp4, movie-tile:FILE.mp4, "
      "window[:wall][@WxH], "
      "kms[:CONNECTOR][@WxH[@HZ]][:cC_rR] (window needs a display; SDL_VIDEODRIVER=offscreen "
      "runs it without one on purpose)";
#ifndef METAWALL_HAVE_KMS
  help += " (kms: not in this build)";
#endif
  return help;
}

core::Result<std::unique_ptr<Sink>> makeSink(std::string_view spec, const SinkContext& ctx) {
  // KIND, KIND:ARG, or (window, kms) KIND@WxH…: the kind ends at the first ':' or '@'.
  const size_t end = spec.find_first_of(":@");
  const std::string_view kind = spec.substr(0, end);
  std::string_view arg;
  bool has_colon = false;
  if (end != std::string_view::npos) {
    has_colon = spec[end] == ':';
    arg = has_colon ? spec.substr(end + 1) : spec.substr(end);  // keep a leading '@'
    if (!has_colon && kind != "window" && kind != "kms") {
      return core::Error(fmt::format("unknown output; valid outputs: {}", sinkSpecHelp()));
    }
  }
  return makeSinkOf(kind, arg, has_colon, ctx);
}

}  // namespace metawall::scanout

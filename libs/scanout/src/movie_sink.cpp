#include "metawall/scanout/movie_sink.h"

#include <fmt/format.h>

#include "metawall/core/log.h"

namespace metawall::scanout {

MovieSink::MovieSink(std::unique_ptr<MovieWriter> writer, const wall::WallGeometry& geometry,
                     MovieSource source)
    : writer_(std::move(writer)), geometry_(geometry), source_(source) {
  if (source_.stitched) stitcher_.emplace(geometry_, opaqueFromRgb(source_.bezel_rgb));
}

core::Result<std::unique_ptr<MovieSink>> MovieSink::open(const std::filesystem::path& path,
                                                         const wall::WallGeometry& geometry,
                                                         MovieSource source, int fps) {
  int width = geometry.tile_width_px, height = geometry.tile_height_px;
  if (source.stitched) {
    width = geometry.widthPx();
    height = geometry.heightPx();
  } else if (source.tile_coord.column < 0 || source.tile_coord.column >= geometry.columns ||
             source.tile_coord.row < 0 || source.tile_coord.row >= geometry.rows) {
    return core::Error(fmt::format("{}: tile c{}_r{} is outside the wall's {}x{} tiles",
                                   path.string(), source.tile_coord.column, source.tile_coord.row,
                                   geometry.columns, geometry.rows));
  }
  auto writer = MovieWriter::open(path, width, height, fps);
  if (!writer) return writer.error();
  return std::unique_ptr<MovieSink>(new MovieSink(std::move(*writer), geometry, source));
}

core::Status MovieSink::encode(uint64_t frame, std::span<const uint8_t> rgba, size_t stride) {
  if (first_frame_ == 0) first_frame_ = frame;
  core::Status pushed =
      writer_->pushFrame(rgba, stride, static_cast<int64_t>(frame - first_frame_));
  if (!pushed) return pushed.error().context(fmt::format("{}: frame {}", name(), frame));
  last_frame_ = frame;
  return {};
}

core::Status MovieSink::present(uint64_t frame, std::span<const TileView> tiles) {
  if (finished_) return core::Error(name() + ": present() after finish()");
  if (frame == 0) return core::Error(name() + ": frame numbers start at 1, got frame 0");
  if (source_.stitched) {
    core::Result<bool> complete = stitcher_->add(frame, tiles);
    if (!complete) return complete.error().context(name());
    if (!*complete) return {};
    const WallCanvas& canvas = stitcher_->canvas();
    return encode(frame, canvas.bytes(), canvas.strideBytes());
  }
  for (const TileView& view : tiles) {
    if (view.column != source_.tile_coord.column || view.row != source_.tile_coord.row) continue;
    if (view.tile == nullptr) return core::Error(name() + ": null tile");
    if (frame <= last_frame_) {
      return core::Error(fmt::format("{}: frame {} after frame {}: frames must come in order",
                                     name(), frame, last_frame_));
    }
    if (view.tile->width() != geometry_.tile_width_px ||
        view.tile->height() != geometry_.tile_height_px) {
      return core::Error(fmt::format("{}: tile c{}_r{} is {}x{}, the wall's tiles are {}x{}",
                                     name(), view.column, view.row, view.tile->width(),
                                     view.tile->height(), geometry_.tile_width_px,
                                     geometry_.tile_height_px));
    }
    const auto bytes = view.tile->rgbaBytes();
    return encode(frame, {reinterpret_cast<const uint8_t*>(bytes.data()), bytes.size()},
                  static_cast<size_t>(view.tile->width()) * 4);
  }
  return {};
}

core::Status MovieSink::finish() {
  if (finished_) return core::Error(name() + ": finish() called twice");
  finished_ = true;
  if (stitcher_ && stitcher_->pendingTiles() > 0) {
    MW_WARN("{}: frame {} has only {} of {} tiles at the end; not in the movie", name(),
            stitcher_->pendingFrame(), stitcher_->pendingTiles(), stitcher_->tileCount());
  }
  if (writer_->framesPushed() == 0) {
    MW_WARN("{}: no frame reached the movie; it will have no frames", name());
  }
  core::Status done = writer_->finish();
  if (!done) return done.error().context(name());
  return {};
}

std::string MovieSink::name() const {
  if (source_.stitched) return "movie:" + writer_->path().string();
  return fmt::format("movie-tile(c{}_r{}):{}", source_.tile_coord.column, source_.tile_coord.row,
                     writer_->path().string());
}

}  // namespace metawall::scanout

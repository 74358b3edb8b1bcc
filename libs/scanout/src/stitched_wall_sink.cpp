#include "metawall/scanout/stitched_wall_sink.h"

#include <system_error>

#include <fmt/format.h>

#include "metawall/core/log.h"
#include "metawall/scanout/png_io.h"
#include "metawall/scanout/png_tile_sink.h"

namespace metawall::scanout {
namespace {

core::Status makeParent(const std::filesystem::path& path) {
  std::error_code ec;
  std::filesystem::create_directories(path.parent_path(), ec);
  if (ec) {
    return core::Error(
        fmt::format("{}: cannot create directory: {}", path.parent_path().string(), ec.message()));
  }
  return {};
}

core::Status writeCanvas(const std::filesystem::path& path, const WallCanvas& canvas) {
  return writePngAtomic(path, canvas.width(), canvas.height(), canvas.bytes(), canvas.strideBytes(),
                        {.drop_alpha = true});
}

}  // namespace

std::filesystem::path wallFramePath(const std::filesystem::path& dir, uint64_t frame) {
  return dir / "wall" / fmt::format("frame_{:05}.png", frame);
}

StitchedWallSink::StitchedWallSink(std::filesystem::path dir, const wall::WallGeometry& geometry,
                                   uint32_t bezel_rgb)
    : dir_(std::move(dir)), stitcher_(geometry, opaqueFromRgb(bezel_rgb)) {}

core::Status StitchedWallSink::present(uint64_t frame, std::span<const TileView> tiles) {
  if (finished_) return core::Error(name() + ": present() after finish()");
  core::Result<bool> complete = stitcher_.add(frame, tiles);
  if (!complete) return complete.error().context(name());
  if (!*complete) return {};
  const std::filesystem::path path = wallFramePath(dir_, frame);
  if (!dir_made_) {
    if (core::Status made = makeParent(path); !made) return made;
    dir_made_ = true;
  }
  return writeCanvas(path, stitcher_.canvas());
}

core::Status StitchedWallSink::finish() {
  if (!finished_ && stitcher_.pendingTiles() > 0) {
    MW_WARN("{}: frame {} has only {} of {} tiles at the end; not written", name(),
            stitcher_.pendingFrame(), stitcher_.pendingTiles(), stitcher_.tileCount());
  }
  finished_ = true;
  return {};
}

std::string StitchedWallSink::name() const {
  return "wall:" + dir_.string();
}

core::Status StitchedWallSink::stitchFromTileDir(const std::filesystem::path& dir,
                                                 const wall::WallGeometry& geometry, uint64_t frame,
                                                 uint32_t bezel_rgb) {
  if (core::Status valid = wall::validateGeometry(geometry); !valid) {
    return valid.error().context("stitch");
  }
  WallCanvas canvas(geometry, geometry.planeRect(), opaqueFromRgb(bezel_rgb));
  for (int row = 0; row < geometry.rows; ++row) {
    for (int column = 0; column < geometry.columns; ++column) {
      const std::filesystem::path tile_path = tileFramePath(dir, column, row, frame);
      core::Result<Image> image = readPng(tile_path);
      if (!image) return image.error().context(fmt::format("stitch frame {}", frame));
      core::Status placed = canvas.place(column, row, image->width, image->height, image->rgba,
                                         static_cast<size_t>(image->width) * 4);
      if (!placed) return placed.error().context(tile_path.string());
    }
  }
  const std::filesystem::path path = wallFramePath(dir, frame);
  if (core::Status made = makeParent(path); !made) return made;
  return writeCanvas(path, canvas);
}

}  // namespace metawall::scanout

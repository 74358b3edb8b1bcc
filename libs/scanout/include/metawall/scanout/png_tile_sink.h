// PngTileSink: one PNG file per tile per frame, the `DIR/tiles/` of `metawall-launch`.
#pragma once

#include <filesystem>

#include "metawall/scanout/sink.h"

namespace metawall::scanout {

// The file of tile (column, row) of frame `frame`: DIR/tiles/c{column}_r{row}/frame_{frame:05}.png,
// e.g. out/tiles/c2_r1/frame_00007.png.
std::filesystem::path tileFramePath(const std::filesystem::path& dir, int column, int row,
                                    uint64_t frame);

// Writes every presented tile as tileFramePath(dir, column, row, frame), an RGB PNG (the tile's
// alpha is not shown by a display, so it is dropped). Each file appears atomically
// (writePngAtomic) before present() returns; directories are created as needed. finish() has
// nothing left to do.
class PngTileSink final : public Sink {
 public:
  explicit PngTileSink(std::filesystem::path dir);

  core::Status present(uint64_t frame, std::span<const TileView> tiles) override;
  core::Status finish() override;
  std::string name() const override;

 private:
  std::filesystem::path dir_;
  bool finished_ = false;
};

}  // namespace metawall::scanout

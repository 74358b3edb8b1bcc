// StitchedWallSink: the whole wall as one PNG per frame, tiles in place and bezels in a bezel
// colour, the `DIR/wall/frame_NNNNN.png` of `metawall-launch`.
#pragma once

#include <filesystem>

#include "metawall/scanout/sink.h"
#include "metawall/scanout/wall_stitcher.h"
#include "metawall/wall/geometry.h"

namespace metawall::scanout {

// The stitched file of frame `frame`: DIR/wall/frame_{frame:05}.png.
std::filesystem::path wallFramePath(const std::filesystem::path& dir, uint64_t frame);

// Keeps one wall-sized canvas (WallStitcher). The file wallFramePath(dir, N), an RGB PNG of
// geometry.widthPx() × heightPx() pixels, appears atomically during the present() call that
// brings the last missing tile of frame N; a frame that never gets all its tiles is not written
// (see WallStitcher for the rules), and finish() logs one that is still incomplete.
class StitchedWallSink final : public Sink {
 public:
  // Precondition: wall::validateGeometry(geometry) is ok. `bezel_rgb` is 0xRRGGBB.
  StitchedWallSink(std::filesystem::path dir, const wall::WallGeometry& geometry,
                   uint32_t bezel_rgb);

  core::Status present(uint64_t frame, std::span<const TileView> tiles) override;
  core::Status finish() override;
  std::string name() const override;

  const WallStitcher& stitcher() const { return stitcher_; }

  // For a launcher whose compositors run as separate processes, each with a PngTileSink on the
  // same `dir`: reads tileFramePath(dir, c, r, frame) of every tile of the wall, stitches them
  // with bezels of `bezel_rgb` and writes wallFramePath(dir, frame) atomically. Errors name the
  // missing or bad tile file; nothing is written then.
  static core::Status stitchFromTileDir(const std::filesystem::path& dir,
                                        const wall::WallGeometry& geometry, uint64_t frame,
                                        uint32_t bezel_rgb = 0);

 private:
  std::filesystem::path dir_;
  WallStitcher stitcher_;
  bool dir_made_ = false;
  bool finished_ = false;
};

}  // namespace metawall::scanout

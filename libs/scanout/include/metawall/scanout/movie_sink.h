// MovieSink: a compositor's output as an H.264 MP4 movie (docs/ARCHITECTURE.md step 8, "to a
// movie"), of one tile or of the whole wall stitched.
#pragma once

#include <filesystem>
#include <memory>
#include <optional>

#include "metawall/scanout/movie_writer.h"
#include "metawall/scanout/sink.h"
#include "metawall/scanout/wall_stitcher.h"
#include "metawall/wall/geometry.h"

namespace metawall::scanout {

// What a movie records.
struct MovieSource {
  // One tile, (column, row) of the grid: each present() that holds it adds a movie frame.
  static MovieSource tile(int column, int row) { return MovieSource{false, {column, row}, 0}; }
  // The whole wall stitched, bezels in `bezel_rgb` (0xRRGGBB): a movie frame is added when a
  // frame has all its tiles (WallStitcher rules: incomplete frames are skipped).
  static MovieSource wall(uint32_t bezel_rgb = 0) { return MovieSource{true, {}, bezel_rgb}; }

  bool stitched = false;
  TileCoord tile_coord;
  uint32_t bezel_rgb = 0;
};

// Movie frame k shows wall frame first + k, where `first` is the first frame that reached the
// movie, at k / fps seconds: frames skipped by the stack leave the previous picture up, so the
// movie keeps the wall's timing. The file appears at `path` only after finish() (MovieWriter).
class MovieSink final : public Sink {
 public:
  // Precondition: wall::validateGeometry(geometry) is ok. The movie's size is the wall's tile
  // size (tile source) or widthPx() × heightPx() (wall source), padded to even. Errors: a tile
  // outside the grid, the encoder or file failing to open (with the file name).
  static core::Result<std::unique_ptr<MovieSink>> open(const std::filesystem::path& path,
                                                       const wall::WallGeometry& geometry,
                                                       MovieSource source, int fps);

  // present(): with a tile source, calls without that tile do nothing and frames of that tile
  // must increase ("frame 3 after frame 5: frames must come in order"); with a wall source the
  // WallStitcher rules apply (late tiles are ignored). A tile of the wrong size is an error.
  core::Status present(uint64_t frame, std::span<const TileView> tiles) override;
  core::Status finish() override;
  std::string name() const override;

  const MovieWriter& writer() const { return *writer_; }

 private:
  MovieSink(std::unique_ptr<MovieWriter> writer, const wall::WallGeometry& geometry,
            MovieSource source);
  core::Status encode(uint64_t frame, std::span<const uint8_t> rgba, size_t stride);

  std::unique_ptr<MovieWriter> writer_;
  wall::WallGeometry geometry_;
  MovieSource source_;
  std::optional<WallStitcher> stitcher_;  // wall source only
  uint64_t first_frame_ = 0;              // 0: nothing encoded yet
  uint64_t last_frame_ = 0;
  bool finished_ = false;
};

}  // namespace metawall::scanout

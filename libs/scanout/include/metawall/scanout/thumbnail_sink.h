// ThumbnailSink: a miniature of the whole wall as one small PNG file, kept current while the wall
// runs, for a page or a tool that shows what the wall shows (metawall-webd serves it to the web
// handheld). The tiles are stitched as the wall: sink's are (WallStitcher, bezels in the bezel
// colour), scaled down with the aspect kept to fit max_width × max_height (box filter), and the
// file is replaced atomically (writePngAtomic: a reader never sees half a file) at most once per
// min_interval: frames completed in between are skipped, except that the newest one is written
// once the interval has passed (at the next present() that completes no newer frame) and, at the
// latest, by finish().
#pragma once

#include <chrono>
#include <cstdint>
#include <filesystem>
#include <functional>
#include <memory>
#include <optional>
#include <string_view>
#include <vector>

#include "metawall/scanout/sink.h"
#include "metawall/scanout/wall_canvas.h"
#include "metawall/scanout/wall_stitcher.h"
#include "metawall/wall/geometry.h"

namespace metawall::scanout {

struct ThumbnailOptions {
  std::filesystem::path path;  // the PNG file; its directory is made when missing
  int max_width = 480, max_height = 270;
  uint32_t bezel_rgb = 0;  // 0xRRGGBB, between tiles
  // The tiles a frame waits for (a compositor that scans out only some tiles: the others stay in
  // the bezel colour); empty means every tile of the wall.
  std::vector<TileCoord> tiles;
  std::chrono::milliseconds min_interval{200};
  // A monotonic clock in microseconds; empty: std::chrono::steady_clock. For tests.
  std::function<int64_t()> clock_us;
};

// The text after "thumb:": FILE[@WxH]. The part after the last '@' is a size when it starts with
// a digit (then it must be WxH, each 1..16384); otherwise all of it is the file. Errors quote the
// text.
struct ThumbnailSpec {
  std::filesystem::path path;
  int width = 480, height = 270;
};
core::Result<ThumbnailSpec> parseThumbnailSpec(std::string_view text);

class ThumbnailSink final : public Sink {
 public:
  // Errors: options that make no thumbnail (an empty path, a size below 1 × 1, a tile outside
  // the grid). Precondition: wall::validateGeometry(geometry) is ok. Writes nothing yet.
  static core::Result<std::unique_ptr<ThumbnailSink>> open(const wall::WallGeometry& geometry,
                                                           ThumbnailOptions options);

  // Stitches `tiles`; when they complete a frame it is written, or kept for later if the last
  // write was less than min_interval ago. A failed write is the error (the sink stays usable).
  core::Status present(uint64_t frame, std::span<const TileView> tiles) override;
  // Writes the newest completed frame if it is not written yet.
  core::Status finish() override;
  std::string name() const override;

  // The thumbnail's size in pixels.
  int width() const { return width_; }
  int height() const { return height_; }
  uint64_t framesWritten() const { return written_; }
  uint64_t lastWrittenFrame() const { return last_written_frame_; }

 private:
  ThumbnailSink(const wall::WallGeometry& geometry, ThumbnailOptions options, int width,
                int height);
  int64_t now() const;
  core::Status write(uint64_t frame, const std::vector<uint8_t>& rgba);

  ThumbnailOptions options_;
  WallStitcher stitcher_;
  int width_ = 0, height_ = 0;
  // A completed frame not yet written (scaled already: the canvas moves on with the next tiles).
  std::optional<uint64_t> pending_frame_;
  std::vector<uint8_t> pending_;
  std::optional<int64_t> last_write_us_;
  uint64_t written_ = 0, last_written_frame_ = 0;
  bool dir_made_ = false;
  bool finished_ = false;
};

}  // namespace metawall::scanout

#include "metawall/scanout/thumbnail_sink.h"

#include <cctype>
#include <system_error>

#include <fmt/format.h>

#include "metawall/scanout/image_scale.h"
#include "metawall/scanout/kms_spec.h"
#include "metawall/scanout/png_io.h"

namespace metawall::scanout {

core::Result<ThumbnailSpec> parseThumbnailSpec(std::string_view text) {
  ThumbnailSpec spec;
  std::string_view file = text;
  if (const size_t at = text.rfind('@');
      at != std::string_view::npos && at + 1 < text.size() &&
      std::isdigit(static_cast<unsigned char>(text[at + 1])) != 0) {
    auto size = parseModeSpec(text.substr(at + 1));
    if (!size || size->refresh_hz != 0) {
      return core::Error(
          fmt::format("bad thumbnail size '{}': expected FILE@WxH, e.g. "
                      "thumb:out/thumbnail.png@480x270",
                      text.substr(at + 1)));
    }
    spec.width = size->width;
    spec.height = size->height;
    file = text.substr(0, at);
  }
  if (file.empty()) return core::Error("thumb needs a file: thumb:FILE[@WxH]");
  spec.path = std::string(file);
  return spec;
}

core::Result<std::unique_ptr<ThumbnailSink>> ThumbnailSink::open(const wall::WallGeometry& geometry,
                                                                 ThumbnailOptions options) {
  if (options.path.empty()) return core::Error("thumb: no file");
  if (options.max_width < 1 || options.max_height < 1) {
    return core::Error(fmt::format("thumb: size {}x{} must be at least 1x1", options.max_width,
                                   options.max_height));
  }
  for (const TileCoord& t : options.tiles) {
    if (t.column < 0 || t.column >= geometry.columns || t.row < 0 || t.row >= geometry.rows) {
      return core::Error(fmt::format("thumb: tile c{}_r{} is outside the wall's {}x{} tiles",
                                     t.column, t.row, geometry.columns, geometry.rows));
    }
  }
  const auto [w, h] =
      fitWithin(geometry.widthPx(), geometry.heightPx(), options.max_width, options.max_height);
  return std::unique_ptr<ThumbnailSink>(new ThumbnailSink(geometry, std::move(options), w, h));
}

ThumbnailSink::ThumbnailSink(const wall::WallGeometry& geometry, ThumbnailOptions options,
                             int width, int height)
    : options_(std::move(options)),
      stitcher_(geometry, opaqueFromRgb(options_.bezel_rgb), options_.tiles),
      width_(width),
      height_(height) {}

int64_t ThumbnailSink::now() const {
  if (options_.clock_us) return options_.clock_us();
  return std::chrono::duration_cast<std::chrono::microseconds>(
             std::chrono::steady_clock::now().time_since_epoch())
      .count();
}

core::Status ThumbnailSink::write(uint64_t frame, const std::vector<uint8_t>& rgba) {
  if (!dir_made_ && options_.path.has_parent_path()) {
    std::error_code ec;
    std::filesystem::create_directories(options_.path.parent_path(), ec);
    if (ec) {
      return core::Error(fmt::format("{}: cannot create directory: {}",
                                     options_.path.parent_path().string(), ec.message()));
    }
  }
  dir_made_ = true;
  last_write_us_ = now();
  if (auto s = writePngAtomic(options_.path, width_, height_, rgba, static_cast<size_t>(width_) * 4,
                              {.drop_alpha = true});
      !s) {
    return s.error().context(name());
  }
  ++written_;
  last_written_frame_ = frame;
  return {};
}

core::Status ThumbnailSink::present(uint64_t frame, std::span<const TileView> tiles) {
  if (finished_) return core::Error(name() + ": present() after finish()");
  const auto due = [&] {
    return !last_write_us_ ||
           now() - *last_write_us_ >=
               std::chrono::duration_cast<std::chrono::microseconds>(options_.min_interval).count();
  };
  core::Result<bool> complete = stitcher_.add(frame, tiles);
  if (!complete) return complete.error().context(name());
  if (!*complete) {
    // A frame kept back is written once its time has come, even before the next one completes.
    if (!pending_frame_ || !due()) return {};
    const uint64_t kept = *pending_frame_;
    pending_frame_.reset();
    return write(kept, pending_);
  }
  const WallCanvas& canvas = stitcher_.canvas();
  std::vector<uint8_t> scaled = downscaleBox(canvas.bytes(), canvas.width(), canvas.height(),
                                             canvas.strideBytes(), width_, height_);
  // The newest complete frame goes out; one kept back before it is skipped.
  if (due()) {
    pending_frame_.reset();
    return write(frame, scaled);
  }
  pending_frame_ = frame;
  pending_ = std::move(scaled);
  return {};
}

core::Status ThumbnailSink::finish() {
  if (finished_) return {};
  finished_ = true;
  if (!pending_frame_) return {};
  const uint64_t kept = *pending_frame_;
  pending_frame_.reset();
  return write(kept, pending_);
}

std::string ThumbnailSink::name() const {
  return "thumb:" + options_.path.string();
}

}  // namespace metawall::scanout

#include "metawall/scanout/png_tile_sink.h"

#include <system_error>

#include <fmt/format.h>

#include "metawall/scanout/png_io.h"

namespace metawall::scanout {

std::filesystem::path tileFramePath(const std::filesystem::path& dir, int column, int row,
                                    uint64_t frame) {
  return dir / "tiles" / fmt::format("c{}_r{}", column, row) /
         fmt::format("frame_{:05}.png", frame);
}

PngTileSink::PngTileSink(std::filesystem::path dir) : dir_(std::move(dir)) {}

core::Status PngTileSink::present(uint64_t frame, std::span<const TileView> tiles) {
  if (finished_) return core::Error(name() + ": present() after finish()");
  for (const TileView& view : tiles) {
    if (view.tile == nullptr) {
      return core::Error(fmt::format("{}: tile c{}_r{} of frame {} is null", name(), view.column,
                                     view.row, frame));
    }
    const std::filesystem::path path = tileFramePath(dir_, view.column, view.row, frame);
    std::error_code ec;
    std::filesystem::create_directories(path.parent_path(), ec);
    if (ec) {
      return core::Error(fmt::format("{}: cannot create directory: {}", path.parent_path().string(),
                                     ec.message()));
    }
    const auto bytes = view.tile->rgbaBytes();
    const std::span<const uint8_t> rgba(reinterpret_cast<const uint8_t*>(bytes.data()),
                                        bytes.size());
    core::Status written =
        writePngAtomic(path, view.tile->width(), view.tile->height(), rgba,
                       static_cast<size_t>(view.tile->width()) * 4, {.drop_alpha = true});
    if (!written) return written;
  }
  return {};
}

core::Status PngTileSink::finish() {
  finished_ = true;
  return {};
}

std::string PngTileSink::name() const {
  return "png:" + dir_.string();
}

}  // namespace metawall::scanout

#include "metawall/scanout/png_io.h"

#include <png.h>

#include <algorithm>
#include <cerrno>
#include <csetjmp>
#include <cstdio>
#include <cstring>
#include <fstream>
#include <iterator>
#include <new>
#include <string>
#include <system_error>

#include <fmt/format.h>

#include "metawall/core/file_io.h"

namespace metawall::scanout {
namespace {

std::string errnoText(int err) {
  return std::error_code(err, std::generic_category()).message();
}

// What one libpng write needs. Plain data: it crosses setjmp/longjmp, which must not skip a
// destructor, so the libpng calls live in writeRows() with no C++ object of their own.
struct WriteJob {
  std::string* out;  // the encoded file, appended to
  int width, height;
  const uint8_t* rgba;
  size_t stride;
  bool drop_alpha;
  int level;
  char error[200];
};

void onPngError(png_structp png, png_const_charp message) {
  auto* job = static_cast<WriteJob*>(png_get_error_ptr(png));
  std::snprintf(job->error, sizeof job->error, "%s", message);
  png_longjmp(png, 1);
}
void onPngWarning(png_structp, png_const_charp) {}

void onPngWrite(png_structp png, png_bytep data, png_size_t length) {
  auto* job = static_cast<WriteJob*>(png_get_io_ptr(png));
  bool appended = true;
  try {
    job->out->append(reinterpret_cast<const char*>(data), length);
  } catch (const std::bad_alloc&) {
    appended = false;
  }
  // Outside the catch block: png_error longjmps, which must not leave a handler.
  if (!appended) png_error(png, "out of memory");
}
void onPngFlush(png_structp) {}

bool writeRows(WriteJob* job) {
  png_structp png = png_create_write_struct(PNG_LIBPNG_VER_STRING, job, onPngError, onPngWarning);
  if (png == nullptr) {
    std::snprintf(job->error, sizeof job->error, "out of memory");
    return false;
  }
  png_infop info = png_create_info_struct(png);
  if (info == nullptr) {
    png_destroy_write_struct(&png, nullptr);
    std::snprintf(job->error, sizeof job->error, "out of memory");
    return false;
  }
  if (setjmp(png_jmpbuf(png))) {
    png_destroy_write_struct(&png, &info);
    return false;
  }
  png_set_write_fn(png, job, onPngWrite, onPngFlush);
  png_set_IHDR(png, info, static_cast<png_uint_32>(job->width),
               static_cast<png_uint_32>(job->height), 8,
               job->drop_alpha ? PNG_COLOR_TYPE_RGB : PNG_COLOR_TYPE_RGB_ALPHA, PNG_INTERLACE_NONE,
               PNG_COMPRESSION_TYPE_DEFAULT, PNG_FILTER_TYPE_DEFAULT);
  png_set_compression_level(png, job->level);
  // The SUB filter alone: nearly all of the default's gain on rendered images at a fraction of
  // its cost (the default tries five filters per row).
  png_set_filter(png, PNG_FILTER_TYPE_BASE, PNG_FILTER_SUB);
  png_write_info(png, info);
  if (job->drop_alpha) png_set_filler(png, 0, PNG_FILLER_AFTER);  // strip A from RGBA rows
  for (int y = 0; y < job->height; ++y) {
    png_write_row(png, job->rgba + static_cast<size_t>(y) * job->stride);
  }
  png_write_end(png, nullptr);
  png_destroy_write_struct(&png, &info);
  return true;
}

}  // namespace

uint32_t Image::pixel(int x, int y) const {
  const size_t i =
      (static_cast<size_t>(y) * static_cast<size_t>(width) + static_cast<size_t>(x)) * 4;
  return uint32_t{rgba[i]} | uint32_t{rgba[i + 1]} << 8 | uint32_t{rgba[i + 2]} << 16 |
         uint32_t{rgba[i + 3]} << 24;
}

core::Status writePngAtomic(const std::filesystem::path& path, int width, int height,
                            std::span<const uint8_t> rgba, size_t stride,
                            const PngWriteOptions& options) {
  if (width < 1 || height < 1) {
    return core::Error(fmt::format("{}: cannot write a {}x{} PNG", path.string(), width, height));
  }
  const size_t row_bytes = static_cast<size_t>(width) * 4;
  if (stride < row_bytes || rgba.size() < stride * static_cast<size_t>(height - 1) + row_bytes) {
    return core::Error(
        fmt::format("{}: pixel buffer of {} bytes (stride {}) is too small for {}x{}",
                    path.string(), rgba.size(), stride, width, height));
  }
  // Encoded in memory, then written whole through a temporary name (core::writeFileAtomic).
  std::string encoded;
  WriteJob job{&encoded,
               width,
               height,
               rgba.data(),
               stride,
               options.drop_alpha,
               std::clamp(options.compression_level, 0, 9),
               {}};
  if (!writeRows(&job)) {
    return core::Error(fmt::format("{}: cannot write PNG: {}", path.string(), job.error));
  }
  return core::writeFileAtomic(path, encoded);
}

core::Result<Image> readPng(const std::filesystem::path& path) {
  const std::string name = path.string();
  std::ifstream in(path, std::ios::binary);
  if (!in) return core::Error(fmt::format("{}: cannot open: {}", name, errnoText(errno)));
  std::vector<uint8_t> bytes((std::istreambuf_iterator<char>(in)),
                             std::istreambuf_iterator<char>());
  if (in.bad()) return core::Error(fmt::format("{}: cannot read: {}", name, errnoText(errno)));
  if (bytes.size() < 8 || png_sig_cmp(bytes.data(), 0, 8) != 0) {
    return core::Error(
        fmt::format("{}: not a PNG file (bad signature, {} bytes)", name, bytes.size()));
  }
  // libpng decodes a file that lost its IEND chunk without complaint (the pixels are all there),
  // but such a file was cut short, e.g. copied while it was being written: refuse it.
  static constexpr uint8_t kIend[8] = {'I', 'E', 'N', 'D', 0xAE, 0x42, 0x60, 0x82};
  if (std::search(bytes.begin() + 8, bytes.end(), std::begin(kIend), std::end(kIend)) ==
      bytes.end()) {
    return core::Error(
        fmt::format("{}: truncated PNG: no IEND chunk in its {} bytes", name, bytes.size()));
  }
  // libpng's simplified API: every colour type and depth to RGBA8, errors as messages, no
  // setjmp in our code.
  png_image image;
  std::memset(&image, 0, sizeof image);
  image.version = PNG_IMAGE_VERSION;
  if (png_image_begin_read_from_memory(&image, bytes.data(), bytes.size()) == 0) {
    const std::string message = image.message;
    png_image_free(&image);
    return core::Error(fmt::format("{}: truncated or corrupt PNG: {}", name, message));
  }
  image.format = PNG_FORMAT_RGBA;
  if (image.width > 1u << 15 || image.height > 1u << 15) {
    png_image_free(&image);
    return core::Error(fmt::format("{}: PNG of {}x{} is larger than 32768x32768", name, image.width,
                                   image.height));
  }
  Image out;
  out.width = static_cast<int>(image.width);
  out.height = static_cast<int>(image.height);
  out.rgba.resize(PNG_IMAGE_SIZE(image));
  if (png_image_finish_read(&image, nullptr, out.rgba.data(), 0, nullptr) == 0) {
    const std::string message = image.message;
    png_image_free(&image);
    return core::Error(fmt::format("{}: truncated or corrupt PNG: {}", name, message));
  }
  png_image_free(&image);
  return out;
}

}  // namespace metawall::scanout

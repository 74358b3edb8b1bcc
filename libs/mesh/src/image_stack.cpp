#include "metawall/mesh/image_stack.h"

#include <png.h>
#include <tiffio.h>

#include <algorithm>
#include <cerrno>
#include <csetjmp>
#include <cstdarg>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <memory>
#include <optional>

#include <fmt/format.h>

#include "metawall/core/parallel_for.h"

namespace metawall::mesh {
namespace {

namespace fs = std::filesystem;
using core::Error;
using core::Result;
using core::Status;

struct FileCloser {
  void operator()(std::FILE* f) const { std::fclose(f); }
};
using File = std::unique_ptr<std::FILE, FileCloser>;

// libpng reports errors by longjmp; the message is kept here. Only trivially destructible
// objects live in the frames that setjmp spans.
struct PngError {
  std::jmp_buf jump;
  char message[200] = {};
};

void onPngError(png_structp png, png_const_charp message) {
  auto* e = static_cast<PngError*>(png_get_error_ptr(png));
  std::snprintf(e->message, sizeof e->message, "%s", message);
  std::longjmp(e->jump, 1);
}
void onPngWarning(png_structp, png_const_charp) {}

struct PngHeader {
  int width = 0, height = 0, bit_depth = 0, color_type = 0;
};

const char* colourName(int color_type) {
  switch (color_type) {
    case PNG_COLOR_TYPE_GRAY_ALPHA:
      return "greyscale with alpha";
    case PNG_COLOR_TYPE_PALETTE:
      return "palette";
    case PNG_COLOR_TYPE_RGB:
      return "RGB";
    case PNG_COLOR_TYPE_RGB_ALPHA:
      return "RGBA";
    default:
      return "colour";
  }
}

// Reads the header of the PNG `f` and, where `out` is given, its samples as uint16 (width ×
// height, rows top first; `row` has room for 2 * width bytes, the width a header read before
// gave). Returns "" or libpng's reason.
std::string readPngFile(std::FILE* f, PngHeader& header, uint16_t* out, uint8_t* row, int width) {
  PngError error;
  png_structp png = png_create_read_struct(PNG_LIBPNG_VER_STRING, &error, onPngError, onPngWarning);
  if (png == nullptr) return "cannot start libpng";
  png_infop info = png_create_info_struct(png);
  if (info == nullptr) {
    png_destroy_read_struct(&png, nullptr, nullptr);
    return "cannot start libpng";
  }
  if (setjmp(error.jump)) {
    png_destroy_read_struct(&png, &info, nullptr);
    return error.message;
  }
  png_init_io(png, f);
  png_read_info(png, info);
  header.width = static_cast<int>(png_get_image_width(png, info));
  header.height = static_cast<int>(png_get_image_height(png, info));
  header.bit_depth = png_get_bit_depth(png, info);
  header.color_type = png_get_color_type(png, info);
  if (out != nullptr && header.color_type == PNG_COLOR_TYPE_GRAY && header.width == width) {
    if (header.bit_depth < 8) png_set_expand_gray_1_2_4_to_8(png);
    if (header.bit_depth == 16) png_set_swap(png);
    png_read_update_info(png, info);
    const size_t w = static_cast<size_t>(header.width);
    for (int y = 0; y < header.height; ++y) {
      png_read_row(png, row, nullptr);
      uint16_t* dst = out + static_cast<size_t>(y) * w;
      if (header.bit_depth == 16) {
        std::memcpy(dst, row, w * sizeof(uint16_t));
      } else {
        for (size_t x = 0; x < w; ++x) dst[x] = row[x];
      }
    }
    png_read_end(png, nullptr);
  }
  png_destroy_read_struct(&png, &info, nullptr);
  return "";
}

// libtiff's messages for one file, kept for the error (the first one) instead of printed.
int onTiffError(TIFF*, void* user, const char*, const char* format, va_list args) {
  auto* message = static_cast<std::string*>(user);
  if (message->empty()) {
    char buffer[256];
    std::vsnprintf(buffer, sizeof buffer, format, args);
    *message = buffer;
  }
  return 1;
}
int onTiffWarning(TIFF*, void*, const char*, const char*, va_list) {
  return 1;
}

struct TiffCloser {
  void operator()(TIFF* t) const { TIFFClose(t); }
};
using Tiff = std::unique_ptr<TIFF, TiffCloser>;

Tiff openTiff(const std::string& path, const char* mode, std::string& message) {
  TIFFOpenOptions* options = TIFFOpenOptionsAlloc();
  TIFFOpenOptionsSetErrorHandlerExtR(options, onTiffError, &message);
  TIFFOpenOptionsSetWarningHandlerExtR(options, onTiffWarning, nullptr);
  Tiff t(TIFFOpenExt(path.c_str(), mode, options));
  TIFFOpenOptionsFree(options);
  return t;
}

enum class SliceFormat { kPng, kTiff };

struct SliceHeader {
  SliceFormat format = SliceFormat::kPng;
  int width = 0, height = 0;
  int bits = 0;            // TIFF: 8 or 16
  bool is_signed = false;  // TIFF: SampleFormat int
};

// Checks a TIFF slice's tags; the error names the file.
Result<SliceHeader> tiffHeader(TIFF* t, const std::string& path) {
  SliceHeader h;
  h.format = SliceFormat::kTiff;
  uint32_t width = 0, height = 0;
  uint16_t bits = 1, samples = 1, format = SAMPLEFORMAT_UINT, photometric = PHOTOMETRIC_MINISBLACK;
  TIFFGetField(t, TIFFTAG_IMAGEWIDTH, &width);
  TIFFGetField(t, TIFFTAG_IMAGELENGTH, &height);
  TIFFGetFieldDefaulted(t, TIFFTAG_BITSPERSAMPLE, &bits);
  TIFFGetFieldDefaulted(t, TIFFTAG_SAMPLESPERPIXEL, &samples);
  TIFFGetFieldDefaulted(t, TIFFTAG_SAMPLEFORMAT, &format);
  TIFFGetField(t, TIFFTAG_PHOTOMETRIC, &photometric);
  if (width < 1 || height < 1 || width > (1u << 20) || height > (1u << 20)) {
    return Error(fmt::format("{}: a TIFF of {} x {} pixels", path, width, height));
  }
  if (samples != 1 ||
      (photometric != PHOTOMETRIC_MINISBLACK && photometric != PHOTOMETRIC_MINISWHITE)) {
    return Error(
        fmt::format("{}: a colour TIFF ({} samples per pixel); the slices of a volume "
                    "must be greyscale",
                    path, samples));
  }
  if (photometric == PHOTOMETRIC_MINISWHITE) {
    return Error(path + ": a min-is-white TIFF; only min-is-black greyscale is read");
  }
  if ((bits != 8 && bits != 16) || (format != SAMPLEFORMAT_UINT && format != SAMPLEFORMAT_INT)) {
    return Error(fmt::format("{}: {}-bit {} samples; only 8 or 16-bit integer TIFFs are read", path,
                             bits, format == SAMPLEFORMAT_IEEEFP ? "float" : "other"));
  }
  if (TIFFIsTiled(t)) return Error(path + ": a tiled TIFF; only strip TIFFs are read");
  if (TIFFNumberOfDirectories(t) > 1) {
    return Error(fmt::format("{}: a TIFF of {} pages; an image stack is one slice a file", path,
                             TIFFNumberOfDirectories(t)));
  }
  h.width = static_cast<int>(width);
  h.height = static_cast<int>(height);
  h.bits = bits;
  h.is_signed = format == SAMPLEFORMAT_INT;
  return h;
}

// Reads the header of a PNG or TIFF slice (told apart by their signatures).
Result<SliceHeader> sliceHeader(const std::string& path) {
  File f(std::fopen(path.c_str(), "rb"));
  if (!f) return Error(fmt::format("{}: cannot open: {}", path, std::strerror(errno)));
  unsigned char sig[8] = {};
  const size_t n = std::fread(sig, 1, 8, f.get());
  const bool tiff =
      n >= 4 && ((std::memcmp(sig, "II*\0", 4) == 0) || (std::memcmp(sig, "MM\0*", 4) == 0));
  if (tiff) {
    f.reset();
    std::string message;
    Tiff t = openTiff(path, "r", message);
    if (!t) return Error(fmt::format("{}: corrupt TIFF: {}", path, message));
    return tiffHeader(t.get(), path);
  }
  if (n != 8 || png_sig_cmp(sig, 0, 8) != 0) {
    return Error(path +
                 ": not a PNG or TIFF file; the slices of an image stack are greyscale PNGs or "
                 "TIFFs");
  }
  PngHeader header;
  std::rewind(f.get());
  if (std::string e = readPngFile(f.get(), header, nullptr, nullptr, 0); !e.empty()) {
    return Error(fmt::format("{}: corrupt PNG: {}", path, e));
  }
  if (header.color_type != PNG_COLOR_TYPE_GRAY) {
    return Error(fmt::format("{}: a {} PNG; the slices of a volume must be greyscale", path,
                             colourName(header.color_type)));
  }
  SliceHeader h;
  h.width = header.width;
  h.height = header.height;
  return h;
}

// Reads slice `path` (of `dims`' width and height) into out.
Status readSlice(const std::string& path, glm::ivec3 dims, float* out) {
  const size_t w = static_cast<size_t>(dims.x);
  const size_t count = w * static_cast<size_t>(dims.y);
  auto header = sliceHeader(path);
  if (!header) return header.error();
  if (header->width != dims.x || header->height != dims.y) {
    return Error(path + ": changed since its header was read");
  }
  if (header->format == SliceFormat::kTiff) {
    std::string message;
    Tiff t = openTiff(path, "r", message);
    if (!t) return Error(fmt::format("{}: corrupt TIFF: {}", path, message));
    const tmsize_t line = TIFFScanlineSize(t.get());
    const size_t bytes = static_cast<size_t>(header->bits / 8);
    if (line < 0 || static_cast<size_t>(line) < w * bytes) {
      return Error(path + ": corrupt TIFF: scanlines shorter than the width");
    }
    std::vector<uint8_t> row(static_cast<size_t>(line));
    for (int y = 0; y < dims.y; ++y) {
      if (TIFFReadScanline(t.get(), row.data(), static_cast<uint32_t>(y), 0) < 0) {
        return Error(fmt::format("{}: corrupt TIFF: row {}: {}", path, y, message));
      }
      float* dst = out + static_cast<size_t>(y) * w;
      for (size_t x = 0; x < w; ++x) {
        if (bytes == 1) {
          dst[x] = header->is_signed ? static_cast<float>(static_cast<int8_t>(row[x]))
                                     : static_cast<float>(row[x]);
        } else {
          uint16_t v;
          std::memcpy(&v, row.data() + 2 * x, 2);  // libtiff gives native byte order
          dst[x] = header->is_signed ? static_cast<float>(static_cast<int16_t>(v))
                                     : static_cast<float>(v);
        }
      }
    }
    return {};
  }
  File f(std::fopen(path.c_str(), "rb"));
  if (!f) return Error(fmt::format("{}: cannot open: {}", path, std::strerror(errno)));
  std::vector<uint16_t> pixels(count);
  std::vector<uint8_t> row(2 * w);
  PngHeader h;
  if (std::string e = readPngFile(f.get(), h, pixels.data(), row.data(), dims.x); !e.empty()) {
    return Error(fmt::format("{}: corrupt PNG: {}", path, e));
  }
  if (h.width != dims.x || h.height != dims.y || h.color_type != PNG_COLOR_TYPE_GRAY) {
    return Error(path + ": changed since its header was read");
  }
  std::copy(pixels.begin(), pixels.end(), out);
  return {};
}

bool isDigit(char c) {
  return c >= '0' && c <= '9';
}

}  // namespace

bool naturalLess(std::string_view a, std::string_view b) {
  size_t i = 0, j = 0;
  while (i < a.size() && j < b.size()) {
    if (isDigit(a[i]) && isDigit(b[j])) {
      size_t ie = i, je = j;
      while (ie < a.size() && isDigit(a[ie])) ++ie;
      while (je < b.size() && isDigit(b[je])) ++je;
      std::string_view da = a.substr(i, ie - i), db = b.substr(j, je - j);
      // Compare values: without leading zeros, the shorter is smaller, then lexicographically.
      std::string_view va = da.substr(std::min(da.find_first_not_of('0'), da.size()));
      std::string_view vb = db.substr(std::min(db.find_first_not_of('0'), db.size()));
      if (va.size() != vb.size()) return va.size() < vb.size();
      if (va != vb) return va < vb;
      if (da.size() != db.size()) return da.size() < db.size();
      i = ie;
      j = je;
      continue;
    }
    if (a[i] != b[j]) return static_cast<unsigned char>(a[i]) < static_cast<unsigned char>(b[j]);
    ++i;
    ++j;
  }
  return a.size() - i < b.size() - j;
}

bool isImageStackDir(const std::string& dir) {
  std::error_code ec;
  if (!fs::is_directory(dir, ec)) return false;
  for (fs::directory_iterator it(dir, ec), end; !ec && it != end; it.increment(ec)) {
    std::string ext = it->path().extension().string();
    std::transform(ext.begin(), ext.end(), ext.begin(),
                   [](unsigned char c) { return static_cast<char>(std::tolower(c)); });
    if (ext == ".png" || ext == ".tif" || ext == ".tiff") return true;
  }
  return false;
}

Result<ImageStackInfo> scanImageStack(const std::string& dir, glm::vec3 spacing) {
  std::error_code ec;
  if (!fs::is_directory(dir, ec)) return Error(dir + ": not a folder");
  if (!(spacing.x > 0 && spacing.y > 0 && spacing.z > 0)) {
    return Error(fmt::format("{}: spacing {},{},{}: every component must be > 0", dir, spacing.x,
                             spacing.y, spacing.z));
  }
  std::vector<std::string> names;
  for (fs::directory_iterator it(dir, ec), end; !ec && it != end; it.increment(ec)) {
    const std::string name = it->path().filename().string();
    if (name.starts_with(".") || !it->is_regular_file(ec)) continue;
    names.push_back(name);
  }
  if (ec) return Error(fmt::format("{}: cannot list it: {}", dir, ec.message()));
  if (names.empty()) {
    return Error(dir + ": no files (an image stack is a folder of PNG or TIFF slices)");
  }
  std::sort(names.begin(), names.end(), naturalLess);

  ImageStackInfo info;
  info.dir = dir;
  info.spacing = spacing;
  std::vector<std::optional<Result<SliceHeader>>> headers(names.size());
  for (const std::string& name : names) info.files.push_back((fs::path(dir) / name).string());
  core::parallelFor(names.size(), 0, [&](size_t i) { headers[i] = sliceHeader(info.files[i]); });
  for (auto& h : headers) {
    if (!*h) return h->error();
  }
  const SliceHeader& first = headers.front()->value();
  for (size_t i = 1; i < names.size(); ++i) {
    const SliceHeader& h = headers[i]->value();
    if (h.width != first.width || h.height != first.height) {
      return Error(
          fmt::format("{}: mixed sizes: {} is {} x {} but {} is {} x {}; the slices of a "
                      "volume must all be the same size",
                      dir, names.front(), first.width, first.height, names[i], h.width, h.height));
    }
  }
  if (names.size() < 2) {
    return Error(
        fmt::format("{}: a single slice ({}); a volume needs at least 2", dir, names.front()));
  }
  info.dims = {first.width, first.height, static_cast<int>(names.size())};
  return info;
}

Result<Volume> readImageStack(const ImageStackInfo& info, unsigned threads) {
  const size_t slice = static_cast<size_t>(info.dims.x) * static_cast<size_t>(info.dims.y);
  std::vector<float> samples(slice * static_cast<size_t>(info.dims.z));
  std::vector<std::optional<Error>> errors(info.files.size());
  core::parallelFor(info.files.size(), threads, [&](size_t z) {
    if (auto s = readSlice(info.files[z], info.dims, samples.data() + z * slice); !s) {
      errors[z] = s.error();
    }
  });
  for (const auto& e : errors) {
    if (e) return *e;
  }
  return Volume(info.dims, info.spacing, std::move(samples));
}

Result<Volume> readImageStack(const std::string& dir, glm::vec3 spacing, unsigned threads) {
  auto info = scanImageStack(dir, spacing);
  if (!info) return info.error();
  return readImageStack(*info, threads);
}

Status writeGreyPng(const std::string& path, int width, int height,
                    const std::vector<uint16_t>& samples, bool sixteen_bit) {
  const bool wide = sixteen_bit ||
                    std::any_of(samples.begin(), samples.end(), [](uint16_t v) { return v > 255; });
  File f(std::fopen(path.c_str(), "wb"));
  if (!f) return Error(fmt::format("{}: cannot create: {}", path, std::strerror(errno)));
  PngError error;
  png_structp png =
      png_create_write_struct(PNG_LIBPNG_VER_STRING, &error, onPngError, onPngWarning);
  if (png == nullptr) return Error(path + ": cannot start libpng");
  png_infop info = png_create_info_struct(png);
  std::vector<uint8_t> row(static_cast<size_t>(width) * (wide ? 2 : 1));
  if (info == nullptr || setjmp(error.jump)) {
    png_destroy_write_struct(&png, &info);
    return Error(fmt::format("{}: cannot write: {}", path, error.message));
  }
  png_init_io(png, f.get());
  png_set_IHDR(png, info, static_cast<png_uint_32>(width), static_cast<png_uint_32>(height),
               wide ? 16 : 8, PNG_COLOR_TYPE_GRAY, PNG_INTERLACE_NONE, PNG_COMPRESSION_TYPE_DEFAULT,
               PNG_FILTER_TYPE_DEFAULT);
  png_write_info(png, info);
  for (int y = 0; y < height; ++y) {
    for (int x = 0; x < width; ++x) {
      const uint16_t v =
          samples[static_cast<size_t>(y) * static_cast<size_t>(width) + static_cast<size_t>(x)];
      if (wide) {
        row[2 * static_cast<size_t>(x)] = static_cast<uint8_t>(v >> 8);  // PNG is big-endian
        row[2 * static_cast<size_t>(x) + 1] = static_cast<uint8_t>(v & 0xff);
      } else {
        row[static_cast<size_t>(x)] = static_cast<uint8_t>(v);
      }
    }
    png_write_row(png, row.data());
  }
  png_write_end(png, nullptr);
  png_destroy_write_struct(&png, &info);
  if (std::fflush(f.get()) != 0) return Error(fmt::format("{}: cannot write", path));
  return {};
}

Status writeGreyTiff(const std::string& path, int width, int height,
                     const std::vector<uint16_t>& samples) {
  std::string message;
  Tiff t = openTiff(path, "w", message);
  if (!t) return Error(fmt::format("{}: cannot create: {}", path, message));
  TIFFSetField(t.get(), TIFFTAG_IMAGEWIDTH, static_cast<uint32_t>(width));
  TIFFSetField(t.get(), TIFFTAG_IMAGELENGTH, static_cast<uint32_t>(height));
  TIFFSetField(t.get(), TIFFTAG_BITSPERSAMPLE, 16);
  TIFFSetField(t.get(), TIFFTAG_SAMPLESPERPIXEL, 1);
  TIFFSetField(t.get(), TIFFTAG_PHOTOMETRIC, PHOTOMETRIC_MINISBLACK);
  TIFFSetField(t.get(), TIFFTAG_PLANARCONFIG, PLANARCONFIG_CONTIG);
  TIFFSetField(t.get(), TIFFTAG_COMPRESSION, COMPRESSION_LZW);
  TIFFSetField(t.get(), TIFFTAG_ROWSPERSTRIP, 8);
  std::vector<uint16_t> row(static_cast<size_t>(width));
  for (int y = 0; y < height; ++y) {
    std::copy_n(samples.begin() + static_cast<ptrdiff_t>(y) * width, width, row.begin());
    if (TIFFWriteScanline(t.get(), row.data(), static_cast<uint32_t>(y), 0) < 0) {
      return Error(fmt::format("{}: cannot write: {}", path, message));
    }
  }
  if (TIFFWriteDirectory(t.get()) == 0) {
    return Error(fmt::format("{}: cannot write: {}", path, message));
  }
  return {};
}

}  // namespace metawall::mesh

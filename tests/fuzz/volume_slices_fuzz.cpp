// Fuzz target: the readers of volume folders (dicom_series.h with GDCM, image_stack.h with libpng
// and libtiff, behind our checks) must refuse any bytes with an error. The first byte picks the
// kind; the rest is written as two slices of a folder (the same bytes twice, and a third slice
// cut at the middle where the second byte is odd), which is then scanned and read; DICOM slices
// are also decoded without the scan, whose checks would refuse two slices at one position.
#include <unistd.h>

#include <cstddef>
#include <cstdint>
#include <filesystem>
#include <fstream>
#include <string>
#include <system_error>

#include "metawall/mesh/dicom_series.h"
#include "metawall/mesh/image_stack.h"

namespace {

void writeBytes(const std::filesystem::path& path, const uint8_t* data, size_t size) {
  std::ofstream out(path, std::ios::binary | std::ios::trunc);
  out.write(reinterpret_cast<const char*>(data), static_cast<std::streamsize>(size));
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  if (size < 2) return 0;
  namespace fs = std::filesystem;
  const int kind = data[0] % 3;  // 0: DICOM, 1: PNG, 2: TIFF
  const bool cut = (data[1] & 1) != 0;
  const fs::path dir = "/tmp/metawall-volume-fuzz-" + std::to_string(getpid());
  std::error_code ec;
  fs::remove_all(dir, ec);
  fs::create_directories(dir, ec);
  const char* ext = kind == 0 ? ".dcm" : kind == 1 ? ".png" : ".tif";
  writeBytes(dir / (std::string("a") + ext), data + 2, size - 2);
  writeBytes(dir / (std::string("b") + ext), data + 2, size - 2);
  if (cut) writeBytes(dir / (std::string("c") + ext), data + 2, (size - 2) / 2);
  if (kind == 0) {
    auto info = metawall::mesh::scanDicomSeries(dir.string());
    if (info) {
      auto v = metawall::mesh::readDicomSeries(*info, 1);
      if (v && v->samples().size() != static_cast<size_t>(info->dims.x) *
                                          static_cast<size_t>(info->dims.y) *
                                          static_cast<size_t>(info->dims.z)) {
        __builtin_trap();
      }
    }
    // Two copies of one slice are refused (the same position); the pixel data are decoded all
    // the same, as a series of the seed's 8 x 8 would be.
    metawall::mesh::DicomSeriesInfo pixels;
    pixels.dir = dir.string();
    pixels.dims = {8, 8, 2};
    pixels.files = {(dir / "a.dcm").string(), (dir / "b.dcm").string()};
    pixels.slope = {1.0, 2.0};
    pixels.intercept = {-1024.0, 0.0};
    pixels.bits_allocated = 16;
    auto v = metawall::mesh::readDicomSeries(pixels, 1);
    if (v && v->dims() != pixels.dims) __builtin_trap();
  } else {
    auto info = metawall::mesh::scanImageStack(dir.string(), glm::vec3(1.0f));
    if (info) {
      auto v = metawall::mesh::readImageStack(*info, 1);
      if (v && v->dims() != info->dims) __builtin_trap();
    }
  }
  fs::remove_all(dir, ec);
  return 0;
}

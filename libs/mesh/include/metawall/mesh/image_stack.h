// Image stacks as volumes: a folder of greyscale PNG or TIFF slices (8 or 16 bits a sample; TIFF:
// unsigned or signed integers, in strips, one page a file, any compression libtiff decodes), one
// file a slice, as microscopes, micro-CT scanners and image tools export them. Nothing in a PNG
// or TIFF says where a slice lies, so the caller gives the spacing, and the slices are ordered by
// the natural order of their file names: digits compare as numbers, so slice_2.png comes before
// slice_10.png whether or not the numbers are zero-padded.
//
// x runs along a slice's rows (left to right), y down its columns (the top row is y = 0), z along
// the sorted files. Samples are the stored values (0-255 or 0-65535) as floats.
#pragma once

#include <cstddef>
#include <cstdint>
#include <string>
#include <string_view>
#include <vector>

#include <glm/vec3.hpp>

#include "metawall/core/result.h"
#include "metawall/mesh/volume.h"

namespace metawall::mesh {

// True when a < b in natural order: runs of digits compare by value (then by length, so "07"
// after "7"), everything else byte by byte.
bool naturalLess(std::string_view a, std::string_view b);

// True when `dir` is a folder that holds at least one *.png, *.tif or *.tiff file (any case): an
// image stack rather than a DICOM series.
bool isImageStackDir(const std::string& dir);

// What the headers of a stack declare, read without the pixels, and checked: every file a
// greyscale PNG of the same size.
struct ImageStackInfo {
  std::string dir;
  glm::ivec3 dims{0};  // width, height, files
  glm::vec3 spacing{1.0f};
  std::vector<std::string> files;  // in natural order
};

// Reads the header of every regular file of `dir` (hidden files skipped, subfolders not read) and
// checks them (PNG and TIFF are told apart by their signatures, not their names, and may be
// mixed); spacing (every component > 0) is given by the caller. Errors:
//   "DIR: no files" / "DIR/notes.txt: not a PNG or TIFF file; ..."
//   "DIR/a.png: a RGB PNG; the slices of a volume must be greyscale", a colour, float, tiled or
//   multi-page TIFF likewise
//   "DIR: mixed sizes: slice_0.png is 64 x 64 but slice_7.png is 32 x 64"
//   "DIR: a single slice (a.png); a volume needs at least 2"
core::Result<ImageStackInfo> scanImageStack(const std::string& dir, glm::vec3 spacing);

// Reads the pixels of the slices `info` lists into a Volume of floats, on up to `threads` threads
// (0: all cores). Errors name the file (a truncated or corrupt PNG).
core::Result<Volume> readImageStack(const ImageStackInfo& info, unsigned threads = 0);

// scanImageStack then readImageStack.
core::Result<Volume> readImageStack(const std::string& dir, glm::vec3 spacing,
                                    unsigned threads = 0);

// Writes a greyscale PNG of width × height samples (rows top first), 8-bit when every sample is
// <= 255 and `sixteen_bit` is false, else 16-bit; for tests and benchmarks.
core::Status writeGreyPng(const std::string& path, int width, int height,
                          const std::vector<uint16_t>& samples, bool sixteen_bit);

// Writes a 16-bit greyscale TIFF (LZW, strips of 8 rows); for tests.
core::Status writeGreyTiff(const std::string& path, int width, int height,
                           const std::vector<uint16_t>& samples);

}  // namespace metawall::mesh

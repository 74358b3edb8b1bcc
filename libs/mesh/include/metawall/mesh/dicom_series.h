// DICOM series as volumes: a folder of the single-frame slices of one CT or MR series (one file a
// slice, as scanners and PACS exports write them), read with GDCM.
//
// Slices are ordered by their position along the slice normal: ImagePositionPatient (0020,0032)
// projected on n = row × column of ImageOrientationPatient (0020,0037), never by file name or
// InstanceNumber. The grid is taken as axis-aligned, as the NRRD reader does: x runs along the
// row direction (increasing column index), y along the column direction (increasing row index),
// z along n, with spacing PixelSpacing (0028,0030) (column spacing for x, row spacing for y) and
// the step between the slices' positions for z. Because n is row × column and the slices are
// sorted by increasing position along n, the axes (x, y, z) are a right-handed frame, like the
// patient's LPS frame: the volume (and the surface extracted from it) is the patient rotated,
// never mirrored, whatever order or orientation the series was stored in. Where the slices lie
// in the patient (ImagePositionPatient's in-plane offsets, a gantry tilt) is not used.
//
// Samples are stored values × RescaleSlope (0028,1053) + RescaleIntercept (0028,1052) (slope 1 and
// intercept 0 where absent), per slice: the Hounsfield units of a CT.
//
// Robustness: GDCM as Debian builds it keeps its asserts, and some abort the process on a file cut
// short or with unexpected values. So every file's element structure is walked here before GDCM
// parses it (DICOM Part 10 only: "DICM" at byte 128; every element, item and fragment inside the
// file), the values its image reader asserts on are checked, and uncompressed pixel data (implicit
// or explicit VR little endian) are decoded here; only compressed transfer syntaxes (JPEG,
// JPEG-LS, JPEG 2000, RLE) go through GDCM's codecs. Explicit VR big endian (retired) and deflated
// data sets are refused. tests/fuzz/volume_slices_fuzz.cpp feeds it mutated files.
#pragma once

#include <cstddef>
#include <cstdint>
#include <functional>
#include <string>
#include <vector>

#include <glm/vec3.hpp>

#include "metawall/core/result.h"
#include "metawall/mesh/volume.h"

namespace metawall::mesh {

// One series of a folder, as the refusal of a folder of several lists them.
struct DicomSeriesSummary {
  std::string uid;          // SeriesInstanceUID (0020,000E)
  std::string description;  // SeriesDescription (0008,103E), "" where absent
  std::string modality;     // Modality (0008,0060), "" where absent
  size_t slices = 0;
};

// What the headers of a series declare, read without the pixel data, and checked: one series
// chosen, every slice an image of the same size, orientation and sample type, positions evenly
// spaced along the normal. A caller checks dims against memory (memory_estimate.h) before
// readDicomSeries allocates the samples.
struct DicomSeriesInfo {
  std::string dir;
  DicomSeriesSummary series;
  glm::ivec3 dims{0};       // columns, rows, slices
  glm::vec3 spacing{1.0f};  // mm: column spacing, row spacing, the step between slice positions
  std::vector<std::string> files;  // the slices' paths, in increasing position along the normal
  std::vector<double> slope;       // per slice, in the order of files
  std::vector<double> intercept;
  int bits_allocated = 0;  // of the stored samples: 8, 16 or 32
  bool is_signed = false;  // PixelRepresentation (0028,0103) 1
};

// Reads the headers of every regular file in `dir` (not its subfolders; a file named DICOMDIR and
// hidden files are skipped) and checks them. `series_uid` chooses a series where the folder holds
// several; empty accepts a folder of just one. Errors (nothing is read beyond the headers):
//   "DIR: not a folder" / "DIR: no files"
//   "DIR/notes.txt: not a DICOM file (no DICM at byte 128; ...)", a file cut short likewise:
//   "DIR/a.dcm: not a DICOM file (element (7FE0,0010) of 524288 bytes runs past the end ...)"
//   "DIR/sr.dcm: not an image (no Rows/Columns; SOP class ...)"
//   "DIR: 2 series; choose one with --series UID:\n  1.2.3 (CT, "Head 1.0", 40 slices)\n  ..."
//   "DIR: no series 1.2.9 (--series); the folder holds: ..."
//   "DIR: mixed sizes: a.dcm is 512 x 512 (columns x rows) but b.dcm is 256 x 256"
//   "DIR: a slice is missing between a.dcm (position -10.00 mm) and b.dcm (-15.00 mm): their
//    step is 5.00 mm, twice the series' 2.50 mm"
//   "DIR: the slices are not evenly spaced: ..." / "DIR: a.dcm and b.dcm are at the same position"
//   "DIR/a.dcm: no ImagePositionPatient (0020,0032)", mixed orientations, colour (SamplesPerPixel
//   3), multi-frame files and fewer than 2 slices are refused in the same way.
// A refusal that names one series' files gives its SeriesInstanceUID where the folder holds more.
core::Result<DicomSeriesInfo> scanDicomSeries(const std::string& dir,
                                              const std::string& series_uid = "");

// Reads the pixel data of the slices `info` lists (as scanDicomSeries returned it) into a Volume
// of floats with the rescale applied, on up to `threads` threads (0: all cores). Errors name the
// file: "DIR/a.dcm: cannot decode the pixel data (transfer syntax ...)", a size that is not the
// header's.
core::Result<Volume> readDicomSeries(const DicomSeriesInfo& info, unsigned threads = 0);

// scanDicomSeries then readDicomSeries.
core::Result<Volume> readDicomSeries(const std::string& dir, const std::string& series_uid = "",
                                     unsigned threads = 0);

// A synthetic CT series to write, for tests and benchmarks: int16 stored values, CT Image Storage,
// axial slices (ImageOrientationPatient 1\0\0\0\1\0) at origin + z * spacing.z along the normal.
struct DicomWriteSpec {
  glm::ivec3 dims{16};
  glm::vec3 spacing{1.0f};  // PixelSpacing (columns, rows) and the slice step
  glm::vec3 origin{0.0f};   // ImagePositionPatient of slice z = 0
  double slope = 1.0, intercept = -1024.0;
  std::string series_uid = "1.2.826.0.1.3680043.2.1125.1.1";
  std::string study_uid = "1.2.826.0.1.3680043.2.1125.1";
  std::string description = "metawall phantom";
  // Slice z's file name in the folder; default "slice_NNNN.dcm".
  std::function<std::string(int z)> file_name;
  // Slice z's Hounsfield units: fills hu[x + dims.x * y]; stored as round((hu - intercept) /
  // slope), clamped to int16.
  std::function<void(int z, std::vector<float>& hu)> slice;
};

// Writes the slices of `spec` into the existing folder `dir` with gdcm::ImageWriter.
core::Status writeDicomSeries(const std::string& dir, const DicomWriteSpec& spec);

}  // namespace metawall::mesh

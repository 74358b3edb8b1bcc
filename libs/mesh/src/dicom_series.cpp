#include "metawall/mesh/dicom_series.h"

#include <gdcmAttribute.h>
#include <gdcmDataElement.h>
#include <gdcmDataSet.h>
#include <gdcmImage.h>
#include <gdcmImageReader.h>
#include <gdcmImageWriter.h>
#include <gdcmMediaStorage.h>
#include <gdcmPhotometricInterpretation.h>
#include <gdcmPixelFormat.h>
#include <gdcmReader.h>
#include <gdcmTrace.h>
#include <gdcmUIDGenerator.h>
#include <gdcmUIDs.h>

#include <algorithm>
#include <cerrno>
#include <cmath>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <map>
#include <mutex>
#include <optional>
#include <set>
#include <sstream>

#include <fmt/format.h>
#include <glm/geometric.hpp>
#include <glm/vec2.hpp>

#include "metawall/core/parallel_for.h"

namespace metawall::mesh {
namespace {

namespace fs = std::filesystem;
using core::Error;
using core::Result;
using core::Status;

const gdcm::Tag kPixelData(0x7fe0, 0x0010);
const gdcm::Tag kSopClassUid(0x0008, 0x0016);
const gdcm::Tag kModality(0x0008, 0x0060);
const gdcm::Tag kSeriesDescription(0x0008, 0x103e);
const gdcm::Tag kSeriesInstanceUid(0x0020, 0x000e);
const gdcm::Tag kImagePosition(0x0020, 0x0032);
const gdcm::Tag kImageOrientation(0x0020, 0x0037);
const gdcm::Tag kNumberOfFrames(0x0028, 0x0008);
const gdcm::Tag kPixelSpacing(0x0028, 0x0030);
const gdcm::Tag kRescaleIntercept(0x0028, 0x1052);
const gdcm::Tag kRescaleSlope(0x0028, 0x1053);

// GDCM reports what it cannot parse on std::cerr; the errors here say it with the file's name.
void quietGdcm() {
  static std::once_flag once;
  std::call_once(once, [] {
    gdcm::Trace::SetDebug(false);
    gdcm::Trace::SetWarning(false);
    gdcm::Trace::SetError(false);
  });
}

// The value of a string element, without its padding; "" where absent or empty.
std::string stringOf(const gdcm::DataSet& ds, const gdcm::Tag& tag) {
  if (!ds.FindDataElement(tag)) return "";
  const gdcm::DataElement& de = ds.GetDataElement(tag);
  const gdcm::ByteValue* bv = de.GetByteValue();
  if (bv == nullptr) return "";
  std::string s(bv->GetPointer(), bv->GetLength());
  while (!s.empty() && (s.back() == ' ' || s.back() == '\0')) s.pop_back();
  size_t start = s.find_first_not_of(' ');
  return start == std::string::npos ? "" : s.substr(start);
}

// The numbers of a decimal string (DS, IS) element: "1.5\-2\3" -> {1.5, -2, 3}; nullopt where
// absent or where a value is not a finite number.
std::optional<std::vector<double>> numbersOf(const gdcm::DataSet& ds, const gdcm::Tag& tag) {
  const std::string s = stringOf(ds, tag);
  if (s.empty()) return std::nullopt;
  std::vector<double> values;
  size_t begin = 0;
  while (begin <= s.size()) {
    size_t end = s.find('\\', begin);
    if (end == std::string::npos) end = s.size();
    std::string item = s.substr(begin, end - begin);
    char* stop = nullptr;
    const double v = std::strtod(item.c_str(), &stop);
    while (stop != nullptr && *stop == ' ') ++stop;
    if (item.empty() || stop == item.c_str() || *stop != '\0' || !std::isfinite(v)) {
      return std::nullopt;
    }
    values.push_back(v);
    begin = end + 1;
  }
  return values;
}

template <uint16_t Group, uint16_t Element>
std::optional<int> unsignedOf(const gdcm::DataSet& ds) {
  const gdcm::Tag tag(Group, Element);
  if (!ds.FindDataElement(tag) || ds.GetDataElement(tag).IsEmpty()) return std::nullopt;
  // gdcm::Attribute asserts on a VR that is not the dictionary's; such an element counts as absent.
  const gdcm::DataElement& de = ds.GetDataElement(tag);
  const gdcm::ByteValue* bv = de.GetByteValue();
  if (bv == nullptr || bv->GetLength() < 2 || bv->GetLength() % 2 != 0 ||
      !(gdcm::Attribute<Group, Element>::GetVR().Compatible(de.GetVR()) ||
        de.GetVR() == gdcm::VR::INVALID)) {
    return std::nullopt;
  }
  gdcm::Attribute<Group, Element> a;
  a.SetFromDataSet(ds);
  return static_cast<int>(a.GetValue());
}

// GDCM as Debian builds it keeps its asserts, and some of them abort the process on a file cut
// short or with an element longer than the file (found by tests/fuzz/volume_slices_fuzz.cpp). So
// the element structure of every file is walked here first, before GDCM sees it: "DICM" at byte
// 128 (a DICOM Part 10 file; older files without it are not read), the File Meta Information
// (group 0002, explicit VR little endian), then the data set in its transfer syntax (implicit or
// explicit VR, little or big endian; deflated data sets are not read), every element, sequence
// item and pixel data fragment inside the file and every undefined length closed by its
// delimiter. Values are not looked at. Returns "" when the structure is sound, else what is
// wrong with it.
class ElementWalker {
 public:
  explicit ElementWalker(const std::string& bytes) : b_(bytes) {}

  std::string walk() {
    if (b_.size() < 132 || b_.compare(128, 4, "DICM") != 0) {
      return "no DICM at byte 128; files without the DICOM Part 10 preamble are not read";
    }
    size_t at = 132;
    std::string syntax;
    while (at + 6 <= b_.size() && u16(at, false) == 0x0002) {
      const uint16_t element = u16(at + 2, false);
      size_t header = 0, length = 0;
      if (!elementHeader(at, true, false, header, length) || length == kUndefined ||
          at + header + length > b_.size()) {
        return "cut short or an unknown VR in its meta information (group 0002)";
      }
      if (element == 0x0010) syntax = b_.substr(at + header, length);
      at += header + length;
    }
    while (!syntax.empty() && (syntax.back() == '\0' || syntax.back() == ' ')) syntax.pop_back();
    if (syntax.empty()) return "no TransferSyntaxUID (0002,0010) in its meta information";
    if (syntax == "1.2.840.10008.1.2.1.99") return "a deflated data set, which is not read";
    const bool explicit_vr = syntax != "1.2.840.10008.1.2";
    const bool big = syntax == "1.2.840.10008.1.2.2";
    if (at >= b_.size()) return "no data set after its meta information";
    return elements(at, b_.size(), explicit_vr, big, 0, false);
  }

 private:
  static constexpr size_t kUndefined = 0xffffffff;

  uint32_t u16(size_t at, bool big) const {
    const auto lo = static_cast<uint8_t>(b_[at + (big ? 1 : 0)]);
    const auto hi = static_cast<uint8_t>(b_[at + (big ? 0 : 1)]);
    return static_cast<uint32_t>(lo) | static_cast<uint32_t>(hi) << 8;
  }
  size_t u32(size_t at, bool big) const {
    return big ? (static_cast<size_t>(u16(at, true)) << 16 | u16(at + 2, true))
               : (u16(at, false) | static_cast<size_t>(u16(at + 2, false)) << 16);
  }

  // The header size and value length of the element at `at`; false where the header is cut or
  // has no VR.
  bool elementHeader(size_t at, bool explicit_vr, bool big, size_t& header, size_t& length) const {
    if (at + 8 > b_.size()) return false;
    if (!explicit_vr) {
      header = 8;
      length = u32(at + 4, big);
      return true;
    }
    // The VRs of DICOM (PS3.5 6.2); those with a 32-bit length first.
    static const char* kLong[] = {"OB", "OD", "OF", "OL", "OV", "OW", "SQ",
                                  "SV", "UC", "UN", "UR", "UT", "UV"};
    static const char* kShort[] = {"AE", "AS", "AT", "CS", "DA", "DS", "DT", "FL", "FD", "IS", "LO",
                                   "LT", "PN", "SH", "SL", "SS", "ST", "TM", "UI", "UL", "US"};
    const std::string vr = b_.substr(at + 4, 2);
    if (std::find(std::begin(kShort), std::end(kShort), vr) == std::end(kShort) &&
        std::find(std::begin(kLong), std::end(kLong), vr) == std::end(kLong)) {
      return false;
    }
    if (std::find(std::begin(kLong), std::end(kLong), vr) != std::end(kLong)) {
      if (at + 12 > b_.size()) return false;
      header = 12;
      length = u32(at + 8, big);
    } else {
      header = 8;
      length = u16(at + 6, big);
    }
    return true;
  }

  // Walks the elements of [at, end); `delimited`: an item of undefined length, which ends at its
  // item delimiter (FFFE,E00D) instead.
  std::string elements(size_t at, size_t end, bool explicit_vr, bool big, int depth,
                       bool delimited) {
    if (depth > 16) return "sequences nested more than 16 deep";
    while (at < end) {
      if (at + 8 > end) return "cut short in an element's header";
      const uint32_t group = u16(at, big), element = u16(at + 2, big);
      if (group == 0xfffe) {
        if (element == 0xe00d && delimited) {
          end_ = at + 8;
          return "";
        }
        return fmt::format("an unexpected item tag (FFFE,{:04X}) at byte {}", element, at);
      }
      size_t header = 0, length = 0;
      if (!elementHeader(at, explicit_vr, big, header, length)) {
        return fmt::format("an element with an unknown VR or cut short at byte {}", at);
      }
      at += header;
      if (length == kUndefined) {
        if (auto e = items(at, end, explicit_vr, big, depth); !e.empty()) return e;
        at = end_;
      } else {
        if (length > end - at) {
          return fmt::format("element ({:04X},{:04X}) of {} bytes runs past the end of the file",
                             group, element, length);
        }
        at += length;
      }
    }
    if (delimited) return "cut short in a sequence item";
    end_ = at;
    return "";
  }

  // The items of a sequence (or the fragments of encapsulated pixel data) of undefined length
  // starting at `at`, up to its sequence delimiter (FFFE,E0DD); sets end_ past that.
  std::string items(size_t at, size_t end, bool explicit_vr, bool big, int depth) {
    while (true) {
      if (at + 8 > end) return "cut short in a sequence";
      const uint32_t group = u16(at, big), element = u16(at + 2, big);
      const size_t length = u32(at + 4, big);
      at += 8;
      if (group == 0xfffe && element == 0xe0dd) {
        end_ = at;
        return "";
      }
      if (group != 0xfffe || element != 0xe000) {
        return fmt::format("a sequence item expected at byte {}", at - 8);
      }
      if (length == kUndefined) {
        if (auto e = elements(at, end, explicit_vr, big, depth + 1, true); !e.empty()) return e;
        at = end_;
      } else {
        if (length > end - at) return "a sequence item runs past the end of the file";
        at += length;
      }
    }
  }

  const std::string& b_;
  size_t end_ = 0;
};

// The bytes of `path` once ElementWalker found their structure sound; the error names the file.
Result<std::string> readWalked(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) return Error(fmt::format("{}: cannot open: {}", path, std::strerror(errno)));
  std::string bytes((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  if (std::string problem = ElementWalker(bytes).walk(); !problem.empty()) {
    return Error(fmt::format("{}: not a DICOM file ({})", path, problem));
  }
  return bytes;
}

// One slice's header.
struct Slice {
  std::string path;
  std::string name;  // the file name, for errors
  std::string series_uid, description, modality;
  int rows = 0, columns = 0;
  glm::dvec3 row_dir{0}, column_dir{0}, normal{0};
  glm::dvec3 position{0};
  double along = 0;               // position · normal
  glm::dvec2 pixel_spacing{1.0};  // between rows, between columns
  double slope = 1, intercept = 0;
  int bits_allocated = 0;
  int bits_stored = 0, high_bit = 0;
  bool is_signed = false;
};

struct SeriesFiles {
  DicomSeriesSummary summary;
  std::vector<Slice> slices;
};

std::string describe(const DicomSeriesSummary& s) {
  std::vector<std::string> parts;
  if (!s.modality.empty()) parts.push_back(s.modality);
  if (!s.description.empty()) parts.push_back(fmt::format("\"{}\"", s.description));
  parts.push_back(fmt::format("{} slice{}", s.slices, s.slices == 1 ? "" : "s"));
  return fmt::format("{} ({})", s.uid.empty() ? "(no SeriesInstanceUID)" : s.uid,
                     fmt::join(parts, ", "));
}

std::string listSeries(const std::map<std::string, SeriesFiles>& all) {
  std::string out;
  for (const auto& [uid, s] : all) out += "\n  " + describe(s.summary);
  return out;
}

// Reads and checks one file's header; the error names the file.
// Reads and checks the header of the file `path` whose walked bytes are `bytes`: everything
// readDicomSeries needs, and the values GDCM's image reader asserts on. The error names the file.
Result<Slice> sliceHeaderOf(const fs::path& path, const std::string& bytes) {
  Slice slice;
  slice.path = path.string();
  slice.name = path.filename().string();
  std::istringstream stream(bytes);
  gdcm::Reader reader;
  reader.SetStream(stream);
  if (!reader.ReadUpToTag(kPixelData)) return Error(slice.path + ": not a DICOM file");
  const gdcm::DataSet& ds = reader.GetFile().GetDataSet();
  const std::string sop = stringOf(ds, kSopClassUid);
  const auto rows = unsignedOf<0x0028, 0x0010>(ds);
  const auto columns = unsignedOf<0x0028, 0x0011>(ds);
  if (sop.empty() && !rows && !columns) return Error(slice.path + ": not a DICOM file");
  if (!rows || !columns || *rows < 1 || *columns < 1) {
    gdcm::UIDs known;
    const char* name = known.SetFromUID(sop.c_str()) ? known.GetName() : nullptr;
    return Error(fmt::format("{}: not an image (no Rows/Columns; SOP class {}{})", slice.path,
                             sop.empty() ? "none" : sop,
                             name != nullptr && *name != '\0' ? std::string(", ") + name : ""));
  }
  slice.rows = *rows;
  slice.series_uid = stringOf(ds, kSeriesInstanceUid);
  slice.description = stringOf(ds, kSeriesDescription);
  slice.modality = stringOf(ds, kModality);
  slice.columns = *columns;
  if (auto frames = numbersOf(ds, kNumberOfFrames); frames && (*frames)[0] > 1) {
    return Error(
        fmt::format("{}: a multi-frame image ({} frames); only series of single-frame "
                    "slices are read",
                    slice.path, (*frames)[0]));
  }
  if (auto spp = unsignedOf<0x0028, 0x0002>(ds); spp && *spp != 1) {
    return Error(fmt::format(
        "{}: {} samples per pixel (colour); only greyscale (1 sample per pixel) is read",
        slice.path, *spp));
  }
  slice.bits_allocated = unsignedOf<0x0028, 0x0100>(ds).value_or(0);
  if (slice.bits_allocated != 8 && slice.bits_allocated != 16 && slice.bits_allocated != 32) {
    return Error(fmt::format("{}: BitsAllocated {}: only 8, 16 or 32 are read", slice.path,
                             slice.bits_allocated));
  }
  const int stored = unsignedOf<0x0028, 0x0101>(ds).value_or(slice.bits_allocated);
  const int high = unsignedOf<0x0028, 0x0102>(ds).value_or(stored - 1);
  if (stored < 1 || stored > slice.bits_allocated || high < stored - 1 ||
      high >= slice.bits_allocated) {
    return Error(fmt::format("{}: BitsStored {} and HighBit {} do not fit BitsAllocated {}",
                             slice.path, stored, high, slice.bits_allocated));
  }
  const int representation = unsignedOf<0x0028, 0x0103>(ds).value_or(0);
  if (representation != 0 && representation != 1) {
    return Error(fmt::format("{}: PixelRepresentation {} (0 or 1)", slice.path, representation));
  }
  slice.is_signed = representation == 1;
  slice.bits_stored = stored;
  slice.high_bit = high;
  const std::string photometric = stringOf(ds, gdcm::Tag(0x0028, 0x0004));
  if (photometric != "MONOCHROME2" && photometric != "MONOCHROME1") {
    return Error(
        fmt::format("{}: PhotometricInterpretation '{}'; only greyscale (MONOCHROME1, "
                    "MONOCHROME2) is read",
                    slice.path, photometric));
  }
  if (!ds.FindDataElement(kPixelData)) return Error(slice.path + ": no pixel data (7FE0,0010)");
  const auto position = numbersOf(ds, kImagePosition);
  if (!position || position->size() != 3) {
    return Error(slice.path + ": no ImagePositionPatient (0020,0032) of 3 numbers: the slices " +
                 "cannot be ordered");
  }
  const auto orientation = numbersOf(ds, kImageOrientation);
  if (!orientation || orientation->size() != 6) {
    return Error(slice.path + ": no ImageOrientationPatient (0020,0037) of 6 numbers: the " +
                 "slice normal is not known");
  }
  const auto& o = *orientation;
  slice.row_dir = {o[0], o[1], o[2]};
  slice.column_dir = {o[3], o[4], o[5]};
  const glm::dvec3 n = glm::cross(slice.row_dir, slice.column_dir);
  if (glm::length(n) < 0.5) {
    return Error(
        fmt::format("{}: ImageOrientationPatient {}\\{}\\{}\\{}\\{}\\{} has no normal "
                    "(the row and column directions are not perpendicular unit vectors)",
                    slice.path, o[0], o[1], o[2], o[3], o[4], o[5]));
  }
  slice.normal = glm::normalize(n);
  slice.position = {(*position)[0], (*position)[1], (*position)[2]};
  slice.along = glm::dot(slice.position, slice.normal);
  const auto spacing = numbersOf(ds, kPixelSpacing);
  if (!spacing || spacing->size() != 2 || (*spacing)[0] <= 0 || (*spacing)[1] <= 0) {
    return Error(slice.path + ": no PixelSpacing (0028,0030) of 2 positive numbers");
  }
  slice.pixel_spacing = {(*spacing)[0], (*spacing)[1]};
  if (auto s = numbersOf(ds, kRescaleSlope)) slice.slope = (*s)[0];
  if (auto i = numbersOf(ds, kRescaleIntercept)) slice.intercept = (*i)[0];
  if (slice.slope == 0) return Error(slice.path + ": RescaleSlope (0028,1053) is 0");
  return slice;
}

Result<Slice> readSliceHeader(const fs::path& path) {
  auto bytes = readWalked(path.string());
  if (!bytes) return bytes.error();
  return sliceHeaderOf(path, *bytes);
}

// Checks that the slices of one series (sorted along the normal) make a regular grid, and
// returns it.
Result<DicomSeriesInfo> checkSeries(const std::string& dir, SeriesFiles& series) {
  std::vector<Slice>& slices = series.slices;
  const Slice& first = slices.front();
  for (const Slice& s : slices) {
    if (s.rows != first.rows || s.columns != first.columns) {
      return Error(fmt::format(
          "mixed sizes: {} is {} x {} (columns x rows) but {} is {} x {}; the slices of a "
          "volume must all be the same size",
          first.name, first.columns, first.rows, s.name, s.columns, s.rows));
    }
    if (glm::length(s.row_dir - first.row_dir) > 1e-3 ||
        glm::length(s.column_dir - first.column_dir) > 1e-3) {
      return Error(
          fmt::format("mixed orientations: the ImageOrientationPatient of {} is not "
                      "that of {}",
                      s.name, first.name));
    }
    if (glm::length(s.pixel_spacing - first.pixel_spacing) > 1e-4 * first.pixel_spacing.x) {
      return Error(fmt::format("mixed PixelSpacing: {} has {}\\{} but {} has {}\\{}", first.name,
                               first.pixel_spacing.x, first.pixel_spacing.y, s.name,
                               s.pixel_spacing.x, s.pixel_spacing.y));
    }
    if (s.bits_allocated != first.bits_allocated || s.is_signed != first.is_signed) {
      return Error(fmt::format("mixed sample types: {} has {}-bit {} samples but {} {}-bit {}",
                               first.name, first.bits_allocated,
                               first.is_signed ? "signed" : "unsigned", s.name, s.bits_allocated,
                               s.is_signed ? "signed" : "unsigned"));
    }
  }
  if (slices.size() < 2) {
    return Error(fmt::format("a single slice ({}); a volume needs at least 2", first.name));
  }
  std::stable_sort(slices.begin(), slices.end(),
                   [](const Slice& a, const Slice& b) { return a.along < b.along; });
  std::vector<double> steps;
  for (size_t i = 1; i < slices.size(); ++i) steps.push_back(slices[i].along - slices[i - 1].along);
  std::vector<double> sorted = steps;
  std::nth_element(sorted.begin(), sorted.begin() + sorted.size() / 2, sorted.end());
  const double step = sorted[sorted.size() / 2];
  // DS values carry a few decimals; 1% of the step (at least a micrometre) is rounding.
  const double tolerance = std::max(0.01 * step, 1e-3);
  for (size_t i = 0; i < steps.size(); ++i) {
    const Slice& a = slices[i];
    const Slice& b = slices[i + 1];
    if (steps[i] <= 1e-3) {
      return Error(
          fmt::format("{} and {} are at the same position ({:.2f} mm along the slice "
                      "normal); is the folder two series, or one copied twice?",
                      a.name, b.name, a.along));
    }
    if (step <= 1e-3) {
      return Error(
          fmt::format("most slices are at the same position ({:.2f} mm along the slice "
                      "normal), e.g. {}",
                      a.along, a.name));
    }
    if (std::abs(steps[i] - step) <= tolerance) continue;
    const double ratio = steps[i] / step;
    if (ratio > 1.5 && ratio < 2.5) {
      return Error(
          fmt::format("a slice is missing between {} (position {:.2f} mm) and {} "
                      "({:.2f} mm): their step is {:.2f} mm, twice the series' {:.2f} mm",
                      a.name, a.along, b.name, b.along, steps[i], step));
    }
    if (ratio >= 2.5) {
      return Error(
          fmt::format("about {:.0f} slices are missing between {} (position {:.2f} mm) "
                      "and {} ({:.2f} mm): their step is {:.2f} mm, the series' {:.2f} mm",
                      std::round(ratio) - 1, a.name, a.along, b.name, b.along, steps[i], step));
    }
    return Error(
        fmt::format("the slices are not evenly spaced: {} (position {:.3f} mm) and {} "
                    "({:.3f} mm) are {:.3f} mm apart, the series' step is {:.3f} mm",
                    a.name, a.along, b.name, b.along, steps[i], step));
  }
  DicomSeriesInfo info;
  info.dir = dir;
  info.series = series.summary;
  info.dims = {first.columns, first.rows, static_cast<int>(slices.size())};
  // PixelSpacing is row spacing (between rows: along y) \ column spacing (along x).
  info.spacing = {static_cast<float>(first.pixel_spacing.y),
                  static_cast<float>(first.pixel_spacing.x),
                  static_cast<float>((slices.back().along - slices.front().along) /
                                     static_cast<double>(slices.size() - 1))};
  info.bits_allocated = first.bits_allocated;
  info.is_signed = first.is_signed;
  for (const Slice& s : slices) {
    info.files.push_back(s.path);
    info.slope.push_back(s.slope);
    info.intercept.push_back(s.intercept);
  }
  return info;
}

template <class T>
void convert(const char* bytes, size_t count, double slope, double intercept, float* out) {
  for (size_t i = 0; i < count; ++i) {
    T v;
    std::memcpy(&v, bytes + i * sizeof(T), sizeof(T));
    out[i] = static_cast<float>(static_cast<double>(v) * slope + intercept);
  }
}

// Decodes slice z of `info` into out (nx * ny floats).
Status readSlicePixels(const DicomSeriesInfo& info, size_t z, float* out) {
  const std::string& path = info.files[z];
  // Read once, walked (as scanDicomSeries did: the file may have changed since), then decoded by
  // GDCM from memory.
  auto bytes = readWalked(path);
  if (!bytes) return bytes.error();
  auto header = sliceHeaderOf(path, *bytes);
  if (!header) return header.error();
  if (header->columns != info.dims.x || header->rows != info.dims.y) {
    return Error(fmt::format("{}: {} x {} (columns x rows), not the series' {} x {}", path,
                             header->columns, header->rows, info.dims.x, info.dims.y));
  }
  const size_t pixels = static_cast<size_t>(info.dims.x) * static_cast<size_t>(info.dims.y);
  {
    std::istringstream stream(*bytes);
    gdcm::Reader plain;
    plain.SetStream(stream);
    if (!plain.Read()) return Error(path + ": cannot read the data set");
    const gdcm::TransferSyntax& ts = plain.GetFile().GetHeader().GetDataSetTransferSyntax();
    if (ts.GetSwapCode() == gdcm::SwapCode::BigEndian) {
      return Error(path + ": Explicit VR Big Endian (retired) is not read");
    }
    if (!ts.IsEncapsulated()) {
      // Uncompressed: the samples are decoded here. GDCM's image reader asserts on values it
      // does not expect, and these need nothing of it.
      const gdcm::DataSet& ds = plain.GetFile().GetDataSet();
      const gdcm::ByteValue* bv =
          ds.FindDataElement(kPixelData) ? ds.GetDataElement(kPixelData).GetByteValue() : nullptr;
      const size_t width = static_cast<size_t>(header->bits_allocated / 8);
      if (bv == nullptr || bv->GetLength() < pixels * width) {
        return Error(fmt::format("{}: {} bytes of pixel data, {} x {} samples of {} bits need {}",
                                 path, bv == nullptr ? 0u : static_cast<uint32_t>(bv->GetLength()),
                                 info.dims.x, info.dims.y, header->bits_allocated, pixels * width));
      }
      const char* p = bv->GetPointer();
      const int shift = header->high_bit + 1 - header->bits_stored;
      const uint32_t mask =
          header->bits_stored >= 32 ? 0xffffffffu : (uint32_t{1} << header->bits_stored) - 1;
      const uint32_t sign = uint32_t{1} << (header->bits_stored - 1);
      const double slope = info.slope[z], intercept = info.intercept[z];
      for (size_t i = 0; i < pixels; ++i) {
        uint32_t raw = 0;
        std::memcpy(&raw, p + i * width, width);  // little endian, as this machine
        raw = (raw >> shift) & mask;
        double v = static_cast<double>(raw);
        if (header->is_signed && (raw & sign) != 0) v -= static_cast<double>(sign) * 2.0;
        out[i] = static_cast<float>(v * slope + intercept);
      }
      return {};
    }
    gdcm::MediaStorage ms;
    ms.SetFromFile(plain.GetFile());
    if (!gdcm::MediaStorage::IsImage(ms)) {
      return Error(path + ": not an image (its SOP class is not one of an image)");
    }
  }
  // Compressed (JPEG, JPEG-LS, JPEG 2000, RLE): GDCM's codecs decode it.
  std::istringstream stream(std::move(*bytes));
  gdcm::ImageReader reader;
  reader.SetStream(stream);
  if (!reader.Read()) return Error(path + ": cannot read the image");
  const gdcm::Image& image = reader.GetImage();
  const unsigned* d = image.GetDimensions();
  if (image.GetNumberOfDimensions() < 2 || static_cast<int>(d[0]) != info.dims.x ||
      static_cast<int>(d[1]) != info.dims.y) {
    return Error(fmt::format("{}: the pixel data are not the {} x {} of its header", path,
                             info.dims.x, info.dims.y));
  }
  const size_t count = pixels;
  std::vector<char> buffer(image.GetBufferLength());
  if (!image.GetBuffer(buffer.data())) {
    return Error(fmt::format("{}: cannot decode the pixel data (transfer syntax {})", path,
                             image.GetTransferSyntax().GetString()));
  }
  const gdcm::PixelFormat format = image.GetPixelFormat();
  if (format.GetSamplesPerPixel() != 1) {
    return Error(path + ": colour pixel data; only greyscale is read");
  }
  const double slope = info.slope[z];
  const double intercept = info.intercept[z];
  auto need = [&](size_t sample_bytes) -> Status {
    if (buffer.size() < count * sample_bytes) {
      return Error(fmt::format("{}: {} bytes of pixel data, {} x {} samples need {}", path,
                               buffer.size(), info.dims.x, info.dims.y, count * sample_bytes));
    }
    return {};
  };
  Status ok;
  switch (format.GetScalarType()) {
    case gdcm::PixelFormat::UINT8:
      if (ok = need(1); ok) convert<uint8_t>(buffer.data(), count, slope, intercept, out);
      break;
    case gdcm::PixelFormat::INT8:
      if (ok = need(1); ok) convert<int8_t>(buffer.data(), count, slope, intercept, out);
      break;
    case gdcm::PixelFormat::UINT12:
    case gdcm::PixelFormat::UINT16:
      if (ok = need(2); ok) convert<uint16_t>(buffer.data(), count, slope, intercept, out);
      break;
    case gdcm::PixelFormat::INT12:
    case gdcm::PixelFormat::INT16:
      if (ok = need(2); ok) convert<int16_t>(buffer.data(), count, slope, intercept, out);
      break;
    case gdcm::PixelFormat::UINT32:
      if (ok = need(4); ok) convert<uint32_t>(buffer.data(), count, slope, intercept, out);
      break;
    case gdcm::PixelFormat::INT32:
      if (ok = need(4); ok) convert<int32_t>(buffer.data(), count, slope, intercept, out);
      break;
    default:
      return Error(fmt::format("{}: pixel format {} is not read (8, 16 or 32-bit integers)", path,
                               format.GetScalarTypeAsString()));
  }
  return ok;
}

void setString(gdcm::DataSet& ds, const gdcm::Tag& tag, gdcm::VR vr, std::string value) {
  if (value.size() % 2 == 1) value.push_back(vr == gdcm::VR::UI ? '\0' : ' ');
  gdcm::DataElement de(tag);
  de.SetVR(vr);
  de.SetByteValue(value.data(), static_cast<uint32_t>(value.size()));
  ds.Replace(de);
}

}  // namespace

Result<DicomSeriesInfo> scanDicomSeries(const std::string& dir, const std::string& series_uid) {
  quietGdcm();
  std::error_code ec;
  if (!fs::is_directory(dir, ec)) return Error(dir + ": not a folder");
  std::vector<fs::path> paths;
  for (fs::directory_iterator it(dir, ec), end; !ec && it != end; it.increment(ec)) {
    const std::string name = it->path().filename().string();
    if (name.starts_with(".") || name == "DICOMDIR") continue;
    if (!it->is_regular_file(ec)) continue;
    paths.push_back(it->path());
  }
  if (ec) return Error(fmt::format("{}: cannot list it: {}", dir, ec.message()));
  if (paths.empty()) return Error(dir + ": no files (a DICOM series is a folder of slice files)");
  std::sort(paths.begin(), paths.end());

  // Headers only, a few kilobytes a file; in parallel, since a series is hundreds of files.
  std::vector<std::optional<Result<Slice>>> headers(paths.size());
  core::parallelFor(paths.size(), 0, [&](size_t i) { headers[i] = readSliceHeader(paths[i]); });
  std::map<std::string, SeriesFiles> all;
  for (size_t i = 0; i < paths.size(); ++i) {
    if (!*headers[i]) return headers[i]->error();
  }
  for (size_t i = 0; i < paths.size(); ++i) {
    Slice& slice = headers[i]->value();
    SeriesFiles& s = all[slice.series_uid];
    if (s.slices.empty()) {
      s.summary.uid = slice.series_uid;
      s.summary.description = slice.description;
      s.summary.modality = slice.modality;
    }
    s.slices.push_back(std::move(headers[i]->value()));
    s.summary.slices = s.slices.size();
  }
  SeriesFiles* chosen = nullptr;
  if (!series_uid.empty()) {
    auto it = all.find(series_uid);
    if (it == all.end()) {
      return Error(fmt::format("{}: no series {} (--series); the folder holds:{}", dir, series_uid,
                               listSeries(all)));
    }
    chosen = &it->second;
  } else if (all.size() > 1) {
    return Error(fmt::format("{}: {} series; choose one with --series UID:{}", dir, all.size(),
                             listSeries(all)));
  } else {
    chosen = &all.begin()->second;
  }
  auto info = checkSeries(dir, *chosen);
  if (!info) {
    if (all.size() > 1)
      return info.error().context(fmt::format("{}: series {}", dir, chosen->summary.uid));
    return info.error().context(dir);
  }
  return info;
}

Result<Volume> readDicomSeries(const DicomSeriesInfo& info, unsigned threads) {
  quietGdcm();
  const size_t slice = static_cast<size_t>(info.dims.x) * static_cast<size_t>(info.dims.y);
  std::vector<float> samples(slice * static_cast<size_t>(info.dims.z));
  std::vector<std::optional<Error>> errors(info.files.size());
  core::parallelFor(info.files.size(), threads, [&](size_t z) {
    if (auto s = readSlicePixels(info, z, samples.data() + z * slice); !s) errors[z] = s.error();
  });
  for (const auto& e : errors) {
    if (e) return *e;
  }
  for (float v : samples) {
    if (!std::isfinite(v))
      return Error(info.dir + ": the rescale gives a sample that is not finite");
  }
  return Volume(info.dims, info.spacing, std::move(samples));
}

Result<Volume> readDicomSeries(const std::string& dir, const std::string& series_uid,
                               unsigned threads) {
  auto info = scanDicomSeries(dir, series_uid);
  if (!info) return info.error();
  return readDicomSeries(*info, threads);
}

Status writeDicomSeries(const std::string& dir, const DicomWriteSpec& spec) {
  quietGdcm();
  const size_t count = static_cast<size_t>(spec.dims.x) * static_cast<size_t>(spec.dims.y);
  std::vector<float> hu(count, 0.0f);
  std::vector<int16_t> stored(count);
  gdcm::UIDGenerator uid;
  for (int z = 0; z < spec.dims.z; ++z) {
    std::fill(hu.begin(), hu.end(), 0.0f);
    if (spec.slice) spec.slice(z, hu);
    for (size_t i = 0; i < count; ++i) {
      const double v = std::round((hu[i] - spec.intercept) / spec.slope);
      stored[i] = static_cast<int16_t>(std::clamp(v, -32768.0, 32767.0));
    }
    gdcm::ImageWriter writer;
    gdcm::Image& image = writer.GetImage();
    image.SetNumberOfDimensions(2);
    image.SetDimension(0, static_cast<unsigned>(spec.dims.x));
    image.SetDimension(1, static_cast<unsigned>(spec.dims.y));
    image.SetPixelFormat(gdcm::PixelFormat(gdcm::PixelFormat::INT16));
    image.SetPhotometricInterpretation(gdcm::PhotometricInterpretation::MONOCHROME2);
    image.SetSpacing(0, spec.spacing.x);
    image.SetSpacing(1, spec.spacing.y);
    image.SetSpacing(2, spec.spacing.z);
    image.SetOrigin(0, spec.origin.x);
    image.SetOrigin(1, spec.origin.y);
    image.SetOrigin(2, spec.origin.z + static_cast<float>(z) * spec.spacing.z);
    const double cosines[6] = {1, 0, 0, 0, 1, 0};
    image.SetDirectionCosines(cosines);
    image.SetSlope(spec.slope);
    image.SetIntercept(spec.intercept);
    gdcm::DataElement pixels(kPixelData);
    pixels.SetByteValue(reinterpret_cast<const char*>(stored.data()),
                        static_cast<uint32_t>(stored.size() * sizeof(int16_t)));
    image.SetDataElement(pixels);

    gdcm::DataSet& ds = writer.GetFile().GetDataSet();
    setString(ds, kSopClassUid, gdcm::VR::UI, gdcm::UIDs::GetUIDString(gdcm::UIDs::CTImageStorage));
    setString(ds, gdcm::Tag(0x0008, 0x0018), gdcm::VR::UI, uid.Generate());
    setString(ds, kModality, gdcm::VR::CS, "CT");
    setString(ds, kSeriesDescription, gdcm::VR::LO, spec.description);
    setString(ds, gdcm::Tag(0x0020, 0x000d), gdcm::VR::UI, spec.study_uid);
    setString(ds, kSeriesInstanceUid, gdcm::VR::UI, spec.series_uid);
    setString(ds, gdcm::Tag(0x0020, 0x0013), gdcm::VR::IS, std::to_string(z + 1));
    setString(ds, gdcm::Tag(0x0018, 0x0050), gdcm::VR::DS, fmt::format("{}", spec.spacing.z));

    const std::string name = spec.file_name ? spec.file_name(z) : fmt::format("slice_{:04}.dcm", z);
    const std::string path = (fs::path(dir) / name).string();
    writer.SetFileName(path.c_str());
    if (!writer.Write()) return Error(path + ": cannot write the DICOM file");
  }
  return {};
}

}  // namespace metawall::mesh

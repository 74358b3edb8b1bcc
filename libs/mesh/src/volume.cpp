#include "metawall/mesh/volume.h"

#include <zlib.h>

#include <algorithm>
#include <bit>
#include <cassert>
#include <cerrno>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <memory>
#include <new>
#include <optional>

#include <fmt/format.h>

#include "metawall/core/text.h"

namespace metawall::mesh {
namespace {

using core::Error;
using core::Result;
using core::Status;

// More voxels than this is surely a wrong --dims (2^36 floats would be 256 GiB).
constexpr uint64_t kMaxVoxels = uint64_t{1} << 36;
constexpr size_t kChunkBytes = size_t{4} << 20;

std::string dimsText(glm::ivec3 d) {
  return fmt::format("{},{},{}", d.x, d.y, d.z);
}

// Voxel count of `d`, or an error when a component is < 1 or the count is absurd.
Result<uint64_t> voxelCount(glm::ivec3 d, std::string_view what) {
  if (d.x < 1 || d.y < 1 || d.z < 1) {
    return Error(fmt::format("{} {} must all be >= 1", what, dimsText(d)));
  }
  uint64_t n = 1;
  for (int i = 0; i < 3; ++i) {
    n *= static_cast<uint64_t>(d[i]);
    if (n > kMaxVoxels) {
      return Error(fmt::format("{} {} give more than 2^36 voxels", what, dimsText(d)));
    }
  }
  return n;
}

// The sample types a file may hold.
enum class Elem { kU8, kU16, kI16, kF32 };

size_t elemBytes(Elem e) {
  switch (e) {
    case Elem::kU8:
      return 1;
    case Elem::kU16:
    case Elem::kI16:
      return 2;
    case Elem::kF32:
      return 4;
  }
  return 1;
}

const char* elemName(Elem e) {
  switch (e) {
    case Elem::kU8:
      return "uint8";
    case Elem::kU16:
      return "uint16";
    case Elem::kI16:
      return "int16";
    case Elem::kF32:
      return "float";
  }
  return "?";
}

// Converts `count` samples at `in` (file byte order; `swap` when it differs from the host's).
void convert(const uint8_t* in, size_t count, Elem e, bool swap, float* out) {
  switch (e) {
    case Elem::kU8:
      for (size_t i = 0; i < count; ++i) out[i] = static_cast<float>(in[i]);
      return;
    case Elem::kU16:
    case Elem::kI16:
      for (size_t i = 0; i < count; ++i) {
        uint16_t v;
        std::memcpy(&v, in + 2 * i, 2);
        if (swap) v = static_cast<uint16_t>((v >> 8) | (v << 8));
        out[i] =
            e == Elem::kU16 ? static_cast<float>(v) : static_cast<float>(static_cast<int16_t>(v));
      }
      return;
    case Elem::kF32:
      for (size_t i = 0; i < count; ++i) {
        uint32_t v;
        std::memcpy(&v, in + 4 * i, 4);
        if (swap) v = __builtin_bswap32(v);
        out[i] = std::bit_cast<float>(v);
      }
      return;
  }
}

struct FileCloser {
  void operator()(std::FILE* f) const { std::fclose(f); }
};
using FilePtr = std::unique_ptr<std::FILE, FileCloser>;

Result<FilePtr> openFile(const std::string& path) {
  std::error_code ec;
  if (std::filesystem::is_directory(path, ec)) return Error(path + ": is a directory");
  FilePtr f(std::fopen(path.c_str(), "rb"));
  if (!f) return Error(fmt::format("{}: cannot open: {}", path, std::strerror(errno)));
  return f;
}

Result<uint64_t> fileSize(const std::string& path) {
  std::error_code ec;
  const auto size = std::filesystem::file_size(path, ec);
  if (ec) return Error(fmt::format("{}: cannot read its size: {}", path, ec.message()));
  return static_cast<uint64_t>(size);
}

// A byte stream of sample data: plain file bytes or gzip-decompressed ones.
class ByteSource {
 public:
  virtual ~ByteSource() = default;
  // Reads up to n bytes; fewer only at the end of the data. Errors are I/O or corrupt data.
  virtual Result<size_t> read(uint8_t* dst, size_t n) = 0;
};

class FileSource final : public ByteSource {
 public:
  explicit FileSource(std::FILE* f) : f_(f) {}
  Result<size_t> read(uint8_t* dst, size_t n) override {
    const size_t got = std::fread(dst, 1, n, f_);
    if (got < n && std::ferror(f_))
      return Error(fmt::format("read error: {}", std::strerror(errno)));
    return got;
  }

 private:
  std::FILE* f_;
};

class GzipSource final : public ByteSource {
 public:
  explicit GzipSource(std::FILE* f) : f_(f), in_(kChunkBytes) {
    std::memset(&z_, 0, sizeof(z_));
    // 15 + 32: the largest window, and accept both gzip and zlib headers.
    ok_ = inflateInit2(&z_, 15 + 32) == Z_OK;
  }
  ~GzipSource() override {
    if (ok_) inflateEnd(&z_);
  }
  GzipSource(const GzipSource&) = delete;
  GzipSource& operator=(const GzipSource&) = delete;

  Result<size_t> read(uint8_t* dst, size_t n) override {
    if (!ok_) return Error("cannot initialise zlib");
    z_.next_out = dst;
    z_.avail_out = static_cast<uInt>(n);
    while (z_.avail_out > 0 && !ended_) {
      if (z_.avail_in == 0) {
        const size_t got = std::fread(in_.data(), 1, in_.size(), f_);
        if (got == 0) {
          if (std::ferror(f_)) return Error(fmt::format("read error: {}", std::strerror(errno)));
          return Error("gzip data end before the stream is complete (truncated file?)");
        }
        z_.next_in = in_.data();
        z_.avail_in = static_cast<uInt>(got);
      }
      const int rc = inflate(&z_, Z_NO_FLUSH);
      if (rc == Z_STREAM_END) {
        ended_ = true;
      } else if (rc != Z_OK) {
        return Error(fmt::format("corrupt gzip data ({})", z_.msg ? z_.msg : zError(rc)));
      }
    }
    return n - z_.avail_out;
  }

 private:
  std::FILE* f_;
  std::vector<uint8_t> in_;
  z_stream z_;
  bool ok_ = false;
  bool ended_ = false;
};

// Reads exactly `voxels` samples of `e` from `src` into floats, then checks that the data end
// there. `need_text` describes the expected size for messages ("dims 10,10,11 of u8").
Result<std::vector<float>> readSamples(ByteSource& src, glm::ivec3 dims, uint64_t voxels, Elem e,
                                       bool swap, const std::string& need_text) {
  // Reserved, not resized: the pages are touched only as samples arrive, so data that end early
  // (a header that declares more than the file holds) cost only what they hold.
  std::vector<float> out;
  try {
    out.reserve(voxels);
  } catch (const std::bad_alloc&) {
    return Error(fmt::format("not enough memory for {} voxels", voxels));
  }
  const size_t eb = elemBytes(e);
  const uint64_t need = voxels * eb;
  std::vector<uint8_t> buf(kChunkBytes);
  uint64_t done = 0;  // samples converted
  while (done < voxels) {
    const size_t want =
        static_cast<size_t>(std::min<uint64_t>(voxels - done, kChunkBytes / eb)) * eb;
    auto got = src.read(buf.data(), want);
    if (!got) return got.error();
    out.resize(done + *got / eb);  // within the reservation: never moves
    convert(buf.data(), *got / eb, e, swap, out.data() + done);
    done += *got / eb;
    if (*got < want) {
      return Error(fmt::format("{} bytes of data but {} need {} (truncated file?)",
                               done * eb + *got % eb, need_text, need));
    }
  }
  uint8_t extra[1];
  auto more = src.read(extra, 1);
  if (!more) return more.error();
  if (*more != 0)
    return Error(fmt::format("the data hold more than the {} bytes {} need", need, need_text));
  if (e == Elem::kF32) {
    for (uint64_t i = 0; i < voxels; ++i) {
      if (!std::isfinite(out[i])) {
        const uint64_t nx = static_cast<uint64_t>(dims.x), ny = static_cast<uint64_t>(dims.y);
        return Error(fmt::format("voxel ({},{},{}) is {}; only finite values are allowed", i % nx,
                                 i / nx % ny, i / (nx * ny),
                                 std::isnan(out[i]) ? "NaN" : "infinite"));
      }
    }
  }
  return out;
}

// NRRD headers separate words with spaces and tabs; a header written on Windows ends its lines
// with "\r\n".
std::string_view trim(std::string_view s) {
  return core::trim(s, " \t\r");
}

std::vector<std::string_view> splitWords(std::string_view s) {
  return core::splitWords(s, " \t");
}

// Header values written by other programs may sign their numbers with '+'.
std::optional<double> parseNumber(std::string_view s) {
  return core::parseDouble(s, core::PlusSign::kAccepted);
}

std::optional<long long> parseInteger(std::string_view s) {
  return core::parseInt<long long>(s, core::PlusSign::kAccepted);
}

std::optional<Elem> parseNrrdType(std::string_view t) {
  for (const char* s : {"uchar", "unsigned char", "uint8", "uint8_t"}) {
    if (t == s) return Elem::kU8;
  }
  for (const char* s : {"ushort", "unsigned short", "unsigned short int", "uint16", "uint16_t"}) {
    if (t == s) return Elem::kU16;
  }
  for (const char* s :
       {"short", "short int", "signed short", "signed short int", "int16", "int16_t"}) {
    if (t == s) return Elem::kI16;
  }
  if (t == "float") return Elem::kF32;
  return std::nullopt;
}

// Fields that describe the data without changing how the samples are read.
bool isInformationalField(std::string_view f) {
  for (const char* s : {"content",
                        "space",
                        "space dimension",
                        "space origin",
                        "space units",
                        "units",
                        "kinds",
                        "labels",
                        "centers",
                        "centerings",
                        "min",
                        "max",
                        "old min",
                        "oldmin",
                        "old max",
                        "oldmax",
                        "measurement frame",
                        "sample units",
                        "sampleunits",
                        "thicknesses",
                        "axis mins",
                        "axismins",
                        "axis maxs",
                        "axismaxs",
                        "number"}) {
    if (f == s) return true;
  }
  return false;
}

// Parses "(1,0,0) (0,1,0) (0,0,2.5)" into the lengths of the three vectors.
Result<glm::vec3> parseSpaceDirections(std::string_view v) {
  glm::vec3 lengths(0.0f);
  int axis = 0;
  size_t i = 0;
  while (true) {
    while (i < v.size() && (v[i] == ' ' || v[i] == '\t')) ++i;
    if (i >= v.size()) break;
    if (axis == 3) return Error("more than 3 vectors");
    if (v.substr(i, 4) == "none") {
      return Error(
          fmt::format("axis {} has no direction ('none'); all 3 axes must be spatial", axis));
    }
    if (v[i] != '(') return Error(fmt::format("expected '(' at '{}'", v.substr(i)));
    const size_t close = v.find(')', i);
    if (close == std::string_view::npos) return Error("missing ')'");
    std::string_view inner = v.substr(i + 1, close - i - 1);
    double sum = 0.0;
    int comps = 0;
    while (true) {
      const size_t comma = inner.find(',');
      auto x = parseNumber(trim(inner.substr(0, comma)));
      if (!x || !std::isfinite(*x)) return Error(fmt::format("bad vector '({})'", inner));
      sum += *x * *x;
      ++comps;
      if (comma == std::string_view::npos) break;
      inner.remove_prefix(comma + 1);
    }
    if (comps < 1) return Error("empty vector");
    lengths[axis++] = static_cast<float>(std::sqrt(sum));
    i = close + 1;
  }
  if (axis != 3) return Error(fmt::format("{} vectors for 3 axes", axis));
  return lengths;
}

}  // namespace

Result<VoxelType> parseVoxelType(std::string_view text) {
  if (text == "u8") return VoxelType::kU8;
  if (text == "u16") return VoxelType::kU16;
  if (text == "f32") return VoxelType::kF32;
  return Error(fmt::format("unknown voxel type '{}' (u8, u16, f32)", text));
}

std::string_view voxelTypeName(VoxelType type) {
  switch (type) {
    case VoxelType::kU8:
      return "u8";
    case VoxelType::kU16:
      return "u16";
    case VoxelType::kF32:
      return "f32";
  }
  return "?";
}

size_t voxelBytes(VoxelType type) {
  switch (type) {
    case VoxelType::kU8:
      return 1;
    case VoxelType::kU16:
      return 2;
    case VoxelType::kF32:
      return 4;
  }
  return 1;
}

Volume::Volume(glm::ivec3 dims, glm::vec3 spacing, std::vector<float> samples)
    : dims_(dims), spacing_(spacing), samples_(std::move(samples)) {
  assert(dims.x >= 1 && dims.y >= 1 && dims.z >= 1);
  assert(samples_.size() ==
         static_cast<size_t>(dims.x) * static_cast<size_t>(dims.y) * static_cast<size_t>(dims.z));
}

void Volume::sampleSlice(int z, std::span<float> out) const {
  const size_t n = static_cast<size_t>(dims_.x) * static_cast<size_t>(dims_.y);
  assert(z >= 0 && z < dims_.z && out.size() == n);
  std::copy_n(samples_.begin() + static_cast<std::ptrdiff_t>(n * static_cast<size_t>(z)), n,
              out.begin());
}

float Volume::at(int x, int y, int z) const {
  return samples_[static_cast<size_t>(x) +
                  static_cast<size_t>(dims_.x) *
                      (static_cast<size_t>(y) +
                       static_cast<size_t>(dims_.y) * static_cast<size_t>(z))];
}

Result<Volume> readRawVolume(const std::string& path, glm::ivec3 dims, VoxelType type) {
  auto voxels = voxelCount(dims, "dims");
  if (!voxels) return voxels.error().context(path);
  const Elem elem = type == VoxelType::kU8    ? Elem::kU8
                    : type == VoxelType::kU16 ? Elem::kU16
                                              : Elem::kF32;
  auto f = openFile(path);
  if (!f) return f.error();
  auto size = fileSize(path);
  if (!size) return size.error();
  const uint64_t need = *voxels * voxelBytes(type);
  const std::string need_text = fmt::format("dims {} of {}", dimsText(dims), voxelTypeName(type));
  if (*size != need) {
    return Error(fmt::format("{}: {} bytes but {} need {}", path, *size, need_text, need));
  }
  FileSource src(f->get());
  auto samples =
      readSamples(src, dims, *voxels, elem, std::endian::native != std::endian::little, need_text);
  if (!samples) return samples.error().context(path);
  return Volume(dims, glm::vec3(1.0f), std::move(*samples));
}

namespace {

// A NRRD header as far as reading the samples needs it.
struct NrrdHeader {
  Elem elem = Elem::kU8;
  glm::ivec3 sizes{0};
  uint64_t voxels = 0;
  std::string encoding = "raw";
  std::optional<bool> big_endian;
  glm::vec3 spacing{1.0f};
  std::string data_file;  // empty: the data follow the header in the same file
  long long byte_skip = 0;
  long long line_skip = 0;
};

// Reads the header from `f` (left just after it) and checks it; nothing of the data is read.
Result<NrrdHeader> parseNrrdHeader(std::FILE* f, const std::string& path) {
  // The header: text lines up to a blank line (inline data follow) or the end of the file.
  auto readLine = [&](std::string& line) -> bool {
    line.clear();
    int c;
    while ((c = std::fgetc(f)) != EOF) {
      if (c == '\n') return true;
      line.push_back(static_cast<char>(c));
      if (line.size() > 1'000'000) return true;  // not a text header; the parse below says so
    }
    return !line.empty();
  };
  std::string line;
  const bool got_magic = readLine(line);
  if (!line.empty() && line.back() == '\r') line.pop_back();
  if (!got_magic || line.size() != 8 || line.compare(0, 7, "NRRD000") != 0 || line[7] < '1' ||
      line[7] > '5') {
    return Error(
        fmt::format("{}: not a NRRD file (the first line must be NRRD0001 … NRRD0005)", path));
  }
  int line_no = 1;
  auto lineError = [&](const std::string& msg) {
    return Error(fmt::format("{}:{}: {}", path, line_no, msg));
  };

  std::optional<Elem> elem;
  std::optional<int> dimension;
  std::optional<glm::ivec3> sizes;
  std::string encoding = "raw";
  std::optional<bool> big_endian;
  std::optional<glm::vec3> spacings;
  std::optional<glm::vec3> directions;
  std::string data_file;
  long long byte_skip = 0;
  long long line_skip = 0;
  bool blank_seen = false;
  while (readLine(line)) {
    ++line_no;
    const std::string_view l = trim(line);
    if (l.empty()) {
      blank_seen = true;
      break;
    }
    if (l.front() == '#') continue;
    if (l.find(":=") != std::string_view::npos) continue;  // key/value pair: not ours to read
    const size_t colon = l.find(": ");
    if (colon == std::string_view::npos) {
      return lineError(fmt::format("'{}' is not a 'field: value' line", l.substr(0, 80)));
    }
    const std::string field = core::lowerAscii(l.substr(0, colon));
    const std::string_view value = trim(l.substr(colon + 2));
    if (field == "type") {
      elem = parseNrrdType(value);
      if (!elem) {
        return lineError(
            fmt::format("type '{}' is not supported (uint8, uint16, int16, float)", value));
      }
    } else if (field == "dimension") {
      auto d = parseInteger(value);
      if (!d || *d != 3)
        return lineError(fmt::format("dimension '{}' is not supported (only 3)", value));
      dimension = 3;
    } else if (field == "sizes") {
      const auto words = splitWords(value);
      if (words.size() != 3) return lineError(fmt::format("sizes '{}' must be 3 numbers", value));
      glm::ivec3 s;
      for (int i = 0; i < 3; ++i) {
        auto v = parseInteger(words[static_cast<size_t>(i)]);
        if (!v || *v < 1 || *v > (1 << 30)) {
          return lineError(fmt::format("sizes '{}' must be 3 positive integers", value));
        }
        s[i] = static_cast<int>(*v);
      }
      sizes = s;
    } else if (field == "encoding") {
      if (value == "raw") {
        encoding = "raw";
      } else if (value == "gzip" || value == "gz") {
        encoding = "gzip";
      } else {
        return lineError(fmt::format("encoding '{}' is not supported (raw, gzip)", value));
      }
    } else if (field == "endian") {
      if (value == "little") {
        big_endian = false;
      } else if (value == "big") {
        big_endian = true;
      } else {
        return lineError(fmt::format("endian '{}' must be little or big", value));
      }
    } else if (field == "spacings") {
      const auto words = splitWords(value);
      if (words.size() != 3)
        return lineError(fmt::format("spacings '{}' must be 3 numbers", value));
      glm::vec3 s;
      for (int i = 0; i < 3; ++i) {
        auto v = parseNumber(words[static_cast<size_t>(i)]);
        if (!v || !std::isfinite(*v) || *v <= 0.0) {
          return lineError(
              fmt::format("spacings '{}': axis {} must be a positive number", value, i));
        }
        s[i] = static_cast<float>(*v);
      }
      spacings = s;
    } else if (field == "space directions") {
      auto d = parseSpaceDirections(value);
      if (!d) return lineError("space directions: " + d.error().message());
      for (int i = 0; i < 3; ++i) {
        if (!((*d)[i] > 0.0f) || !std::isfinite((*d)[i])) {
          return lineError(fmt::format("space directions: axis {} has zero length", i));
        }
      }
      directions = *d;
    } else if (field == "data file" || field == "datafile") {
      if (value == "LIST" || value.starts_with("LIST ") || splitWords(value).size() != 1) {
        return lineError(fmt::format(
            "data file '{}': only a single detached file is supported (no LIST or file sequences)",
            value));
      }
      data_file = std::string(value);
    } else if (field == "byte skip" || field == "byteskip") {
      auto v = parseInteger(value);
      if (!v || *v < -1) return lineError(fmt::format("byte skip '{}' must be -1 or >= 0", value));
      byte_skip = *v;
    } else if (field == "line skip" || field == "lineskip") {
      auto v = parseInteger(value);
      if (!v || *v < 0) return lineError(fmt::format("line skip '{}' must be >= 0", value));
      line_skip = *v;
    } else if (field == "block size" || field == "blocksize") {
      return lineError("block types are not supported");
    } else if (!isInformationalField(field)) {
      return lineError(fmt::format("field '{}' is not supported", field));
    }
  }
  if (!elem) return Error(path + ": the header has no 'type' field");
  if (!dimension) return Error(path + ": the header has no 'dimension' field");
  if (!sizes) return Error(path + ": the header has no 'sizes' field");
  if (spacings && directions) {
    return Error(path + ": the header has both 'spacings' and 'space directions'; keep one");
  }
  if (elemBytes(*elem) > 1 && !big_endian) {
    return Error(fmt::format("{}: the header has no 'endian' field, required for type {}", path,
                             elemName(*elem)));
  }
  if (data_file.empty() && !blank_seen) {
    return Error(path + ": the header does not end with a blank line and names no 'data file'");
  }
  if (encoding == "gzip" && byte_skip == -1) {
    return Error(path + ": byte skip -1 is only allowed with encoding raw");
  }
  auto voxels = voxelCount(*sizes, "sizes");
  if (!voxels) return voxels.error().context(path);
  NrrdHeader h;
  h.elem = *elem;
  h.sizes = *sizes;
  h.voxels = *voxels;
  h.encoding = encoding;
  h.big_endian = big_endian;
  h.spacing = spacings ? *spacings : directions ? *directions : glm::vec3(1.0f);
  h.data_file = data_file;
  h.byte_skip = byte_skip;
  h.line_skip = line_skip;
  return h;
}

}  // namespace

Result<NrrdInfo> readNrrdInfo(const std::string& path) {
  auto f = openFile(path);
  if (!f) return f.error();
  auto h = parseNrrdHeader(f->get(), path);
  if (!h) return h.error();
  NrrdInfo info;
  info.dims = h->sizes;
  info.spacing = h->spacing;
  info.type = elemName(h->elem);
  info.sample_bytes = elemBytes(h->elem);
  info.encoding = h->encoding;
  return info;
}

Result<Volume> readNrrd(const std::string& path) {
  auto f = openFile(path);
  if (!f) return f.error();
  auto header = parseNrrdHeader(f->get(), path);
  if (!header) return header.error();
  const NrrdHeader& h = *header;
  const uint64_t need = h.voxels * elemBytes(h.elem);
  const std::string need_text =
      fmt::format("sizes {} {} {} of {}", h.sizes.x, h.sizes.y, h.sizes.z, elemName(h.elem));

  // Position a stream at the first sample.
  FilePtr detached;
  std::FILE* data = f->get();
  std::string data_path = path;
  if (!h.data_file.empty()) {
    if (h.data_file == "LIST") return Error(path + ": data file LIST is not supported");
    std::filesystem::path p(h.data_file);
    if (p.is_relative()) p = std::filesystem::path(path).parent_path() / p;
    data_path = p.string();
    auto df = openFile(data_path);
    if (!df) return df.error().context(path);
    detached = std::move(*df);
    data = detached.get();
  }
  for (long long i = 0; i < h.line_skip; ++i) {
    int c;
    while ((c = std::fgetc(data)) != EOF && c != '\n') {
    }
    if (c == EOF)
      return Error(
          fmt::format("{}: line skip {} passes the end of the data", data_path, h.line_skip));
  }
  std::unique_ptr<ByteSource> src;
  if (h.encoding == "raw") {
    if (h.byte_skip == -1) {
      auto size = fileSize(data_path);
      if (!size) return size.error();
      const long here = std::ftell(data);
      if (here < 0 || *size < need + static_cast<uint64_t>(here)) {
        return Error(fmt::format(
            "{}: {} bytes of data but {} need {} (truncated file?)", data_path,
            *size - std::min<uint64_t>(*size, static_cast<uint64_t>(std::max(0L, here))), need_text,
            need));
      }
      if (std::fseek(data, static_cast<long>(*size - need), SEEK_SET) != 0) {
        return Error(fmt::format("{}: cannot seek: {}", data_path, std::strerror(errno)));
      }
    } else if (h.byte_skip > 0 && std::fseek(data, static_cast<long>(h.byte_skip), SEEK_CUR) != 0) {
      return Error(fmt::format("{}: cannot seek: {}", data_path, std::strerror(errno)));
    }
    src = std::make_unique<FileSource>(data);
  } else {
    src = std::make_unique<GzipSource>(data);
    // For compressed data the byte skip counts decompressed bytes (as teem reads it).
    std::vector<uint8_t> skip(
        std::min<size_t>(kChunkBytes, static_cast<size_t>(std::max(0LL, h.byte_skip))));
    for (long long left = h.byte_skip; left > 0;) {
      const size_t n =
          static_cast<size_t>(std::min<long long>(left, static_cast<long long>(skip.size())));
      auto got = src->read(skip.data(), n);
      if (!got) return got.error().context(data_path);
      if (*got < n)
        return Error(
            fmt::format("{}: byte skip {} passes the end of the data", data_path, h.byte_skip));
      left -= static_cast<long long>(n);
    }
  }
  const bool swap = h.big_endian.value_or(false) != (std::endian::native == std::endian::big);
  auto samples = readSamples(*src, h.sizes, h.voxels, h.elem, swap, need_text);
  if (!samples) return samples.error().context(data_path);
  return Volume(h.sizes, h.spacing, std::move(*samples));
}

}  // namespace metawall::mesh

// MovieWriter: RGBA8 frames in, an H.264 MP4 file out, through FFmpeg's libraries (libavformat,
// libavcodec, libswscale). The encoder behind MovieSink; usable alone by tools.
#pragma once

#include <cstddef>
#include <cstdint>
#include <filesystem>
#include <memory>
#include <span>
#include <string>

#include "metawall/core/result.h"

namespace metawall::scanout {

// Encoder: "libx264" when FFmpeg has it; otherwise the first other H.264 encoder that opens with
// yuv420p; otherwise "mpeg4" (MPEG-4 part 2, still in MP4), with a logged warning. Pixels are
// converted to yuv420p, which needs even sizes: an odd width or height is padded by one column or
// row that repeats the last one, so a 321 × 241 source gives a 322 × 242 movie.
//
// Files: everything is written to `path.tmp-PID`; finish() flushes the encoder, writes the MP4
// trailer and renames the file onto `path`. So `path` appears only complete, and only after
// finish(); a writer destroyed unfinished removes its temporary file.
//
// FFmpeg's own log lines at warning level and above go to core logging (set once per process).
// Threads: one thread at a time; instances are independent.
class MovieWriter {
 public:
  // Opens the encoder and the temporary file; creates the parent directory if needed.
  // Preconditions none: width, height >= 1 and fps in [1, 1000] are checked ("fps must be in
  // [1, 1000], got 0").
  static core::Result<std::unique_ptr<MovieWriter>> open(const std::filesystem::path& path,
                                                         int width, int height, int fps);
  ~MovieWriter();
  MovieWriter(const MovieWriter&) = delete;
  MovieWriter& operator=(const MovieWriter&) = delete;

  // Encodes one frame of width × height RGBA8 pixels (rows `stride` bytes apart, stride >=
  // 4·width) at presentation index `index` (frame k is shown at k / fps seconds). Indices must
  // increase; gaps are allowed (the previous picture stays up). Alpha is ignored.
  core::Status pushFrame(std::span<const uint8_t> rgba, size_t stride, int64_t index);

  // Flushes, writes the trailer, closes and renames. Call once; afterwards pushFrame() fails.
  core::Status finish();

  int width() const;  // the source size given to open()
  int height() const;
  int encodedWidth() const;  // even: the size in the file
  int encodedHeight() const;
  // The encoder in use, e.g. "libx264".
  std::string codecName() const;
  int64_t framesPushed() const;
  const std::filesystem::path& path() const;

 private:
  struct State;
  explicit MovieWriter(std::unique_ptr<State> state);
  std::unique_ptr<State> s_;
};

}  // namespace metawall::scanout

// Sinks: where a compositor's finished tiles go after each frame's swap barrier
// (docs/ARCHITECTURE.md data flow step 8: "scan out: to the display (KMS or a window), to PNG
// files, to a movie").
//
// A compositor daemon owns one or several display tiles of the wall. After swap N it hands every
// sink the tiles it scans out, fully composited, in one present() call; the master compositor,
// which gathers the other compositors' tiles for a stitched view, may hand the tiles of one frame
// over in several present() calls. At the end of the run it calls finish() once.
#pragma once

#include <cstdint>
#include <span>
#include <string>

#include "metawall/core/result.h"
#include "metawall/pixels/image.h"

namespace metawall::scanout {

// One composited display tile of frame N and where it lies on the wall: column and row of the
// wall's tile grid, (0, 0) top-left (wall::WallGeometry::tileRect). `tile` is borrowed: it stays
// valid and unchanged only for the duration of the present() call it is passed to.
struct TileView {
  int column = 0, row = 0;
  const pixels::TileBuffer* tile = nullptr;
};

// A scan-out destination.
//
// Threads: a sink is used from one thread only, the compositor's loop thread (a window or a KMS
// device also wants every call from the thread that opened it); it is not thread-safe.
// Errors: every failure is a returned Status whose message names the file or device; no exception
// leaves a sink. A failed present() leaves the sink usable for the next frame.
class Sink {
 public:
  virtual ~Sink();

  // Scans out `tiles`, all of frame `frame` (1, 2, …), after the swap barrier of that frame.
  // Frames come in increasing order; the tiles of one frame may be split over several calls (each
  // tile once per frame). Copies what it needs before it returns and keeps no pointer into
  // `tiles`. May block for I/O (a file write, an encoder, a page flip) but not for input.
  virtual core::Status present(uint64_t frame, std::span<const TileView> tiles) = 0;

  // Ends the output: flushes encoders, closes files and devices, makes final files appear. Call
  // once, after the last present(); present() after finish() is an error. The destructor of a
  // sink that was not finished releases its resources but need not leave complete files.
  virtual core::Status finish() = 0;

  // A short description for logs, e.g. "png:out/run1" or "movie:out/wall.mp4".
  virtual std::string name() const = 0;
};

}  // namespace metawall::scanout

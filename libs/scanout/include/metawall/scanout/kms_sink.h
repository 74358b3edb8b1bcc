// KmsSink: one tile straight to a display through the kernel's mode setting (docs/ARCHITECTURE.md
// step 8, "to the display (KMS ...)"), with libdrm dumb buffers: no GPU, no window system. Built
// only where libdrm was found; then METAWALL_HAVE_KMS is defined for every user of this library.
#pragma once

#ifdef METAWALL_HAVE_KMS

#include <filesystem>
#include <memory>

#include "metawall/scanout/kms_spec.h"
#include "metawall/scanout/sink.h"

namespace metawall::scanout {

struct KmsOptions {
  std::filesystem::path device = "/dev/dri/card0";
  KmsSpec spec;    // connector and mode
  TileCoord tile;  // the tile it shows
};

// Opens `device`, finds the connector (the named one, else the first connected), the mode (the
// asked one, else the connector's preferred one, else its first) and a CRTC that can drive it,
// creates two XRGB8888 dumb buffers of the mode's size and shows the first, black. present()
// copies the tile into the buffer that is not on screen (the tile's top-left at the screen's
// top-left; cropped or bordered in black where sizes differ) and page-flips to it, first waiting
// for the previous flip (so present() blocks up to one refresh); where page flips are refused it
// sets the CRTC instead. finish() puts the CRTC back as it found it and frees the buffers.
//
// The process must be allowed to set modes (DRM master: no X or Wayland session on that device).
// Threads: one thread at a time.
class KmsSink final : public Sink {
 public:
  // Errors name the device and say what is missing, e.g.
  // "no KMS device: /dev/dri/card0: No such file or directory",
  // "/dev/dri/card0: no connector named 'HDMI-A-3' (have: HDMI-A-1 (connected), DP-1)",
  // "/dev/dri/card0: HDMI-A-1 has no mode 1920x1080@75 (have: 1920x1080@60, 1280x720@60)".
  static core::Result<std::unique_ptr<KmsSink>> open(const KmsOptions& options);
  ~KmsSink() override;

  core::Status present(uint64_t frame, std::span<const TileView> tiles) override;
  core::Status finish() override;
  std::string name() const override;

  // What was chosen, e.g. "HDMI-A-1" and 1920x1080@60.
  const std::string& connectorName() const;
  ModeSpec mode() const;

 private:
  struct Device;
  KmsSink(KmsOptions options, std::unique_ptr<Device> device);

  KmsOptions options_;
  std::unique_ptr<Device> dev_;
  bool finished_ = false;
};

}  // namespace metawall::scanout

#endif  // METAWALL_HAVE_KMS

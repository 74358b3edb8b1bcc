// HID boot-protocol mouse reports (USB HID 1.11 Appendix B.2) and their integration into a gaze
// point on the wall. Pure: no libusb, no I/O.
#pragma once

#include <cstdint>
#include <span>

#include "metawall/wall/geometry.h"

namespace metawall::usb {

// Byte 0: buttons (bit 0 left, 1 right, 2 middle, 3..7 device-specific); byte 1: X displacement,
// byte 2: Y displacement, both int8 counts, y down; byte 3 when present: wheel, int8. Devices may
// send more bytes than the boot protocol's three; the extra ones (after the wheel) are ignored.
struct BootMouseReport {
  uint32_t buttons = 0;
  int dx = 0, dy = 0, wheel = 0;
};

// Fills `out` and returns true for a report of at least 3 bytes; false (and `out` untouched) for
// a shorter one. Never reads past `report`.
bool parseBootMouseReport(std::span<const uint8_t> report, BootMouseReport& out);

// Integrates relative motion into a point on the wall: it starts at the wall's centre, moves by
// `pixels_per_count` wall pixels per mouse count, and is clamped to the wall plane [0, widthPx] x
// [0, heightPx] (so motion past an edge is lost, as with a desktop cursor: moving back starts at
// once). Gaze is that point divided by the plane's size: normalized, origin top-left, in [0, 1].
class MouseIntegrator {
 public:
  // Preconditions: `geometry` passes wall::validateGeometry. pixels_per_count <= 0 or not finite
  // reads as 1 (the wall file's default).
  MouseIntegrator(const wall::WallGeometry& geometry, double pixels_per_count);

  void apply(const BootMouseReport& report);
  // Back to the wall's centre (a replugged mouse starts there again).
  void recentre();

  double xPx() const { return x_px_; }
  double yPx() const { return y_px_; }
  double gazeX() const { return x_px_ / width_px_; }
  double gazeY() const { return y_px_ / height_px_; }
  double pixelsPerCount() const { return pixels_per_count_; }

 private:
  double width_px_, height_px_;
  double pixels_per_count_;
  double x_px_ = 0, y_px_ = 0;
};

}  // namespace metawall::usb

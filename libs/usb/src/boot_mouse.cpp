#include "metawall/usb/boot_mouse.h"

#include <algorithm>
#include <cmath>

namespace metawall::usb {

bool parseBootMouseReport(std::span<const uint8_t> report, BootMouseReport& out) {
  if (report.size() < 3) return false;
  out.buttons = report[0];
  out.dx = static_cast<int8_t>(report[1]);
  out.dy = static_cast<int8_t>(report[2]);
  out.wheel = report.size() >= 4 ? static_cast<int8_t>(report[3]) : 0;
  return true;
}

MouseIntegrator::MouseIntegrator(const wall::WallGeometry& geometry, double pixels_per_count)
    : width_px_(geometry.widthPx()),
      height_px_(geometry.heightPx()),
      pixels_per_count_(std::isfinite(pixels_per_count) && pixels_per_count > 0 ? pixels_per_count
                                                                                : 1.0) {
  recentre();
}

void MouseIntegrator::apply(const BootMouseReport& report) {
  x_px_ = std::clamp(x_px_ + report.dx * pixels_per_count_, 0.0, width_px_);
  y_px_ = std::clamp(y_px_ + report.dy * pixels_per_count_, 0.0, height_px_);
}

void MouseIntegrator::recentre() {
  x_px_ = width_px_ / 2;
  y_px_ = height_px_ / 2;
}

}  // namespace metawall::usb

#include "metawall/handheld/ui_geometry.h"

#include <algorithm>
#include <cmath>

namespace metawall::handheld {

Miniature layoutMiniature(const wall::WallGeometry& geometry, const RectF& area) {
  const double aspect = geometry.width_m / geometry.height_m;
  double w = area.w, h = area.w / aspect;
  if (h > area.h) {
    h = area.h;
    w = area.h * aspect;
  }
  Miniature m;
  m.plane = {static_cast<float>(area.x + (area.w - w) / 2),
             static_cast<float>(area.y + (area.h - h) / 2), static_cast<float>(w),
             static_cast<float>(h)};
  const double sx = w / geometry.widthPx(), sy = h / geometry.heightPx();
  for (int row = 0; row < geometry.rows; ++row) {
    for (int col = 0; col < geometry.columns; ++col) {
      const wall::Rect t = geometry.tileRect(col, row);
      m.tiles.push_back({static_cast<float>(m.plane.x + t.x * sx),
                         static_cast<float>(m.plane.y + t.y * sy), static_cast<float>(t.width * sx),
                         static_cast<float>(t.height * sy)});
    }
  }
  return m;
}

std::array<double, 2> gazeAt(const Miniature& miniature, float x, float y) {
  const RectF& p = miniature.plane;
  const double gx = p.w > 0 ? (x - p.x) / static_cast<double>(p.w) : 0.5;
  const double gy = p.h > 0 ? (y - p.y) / static_cast<double>(p.h) : 0.5;
  return {std::clamp(gx, 0.0, 1.0), std::clamp(gy, 0.0, 1.0)};
}

std::array<float, 2> gazePoint(const Miniature& miniature, double gaze_x, double gaze_y) {
  const RectF& p = miniature.plane;
  return {static_cast<float>(p.x + gaze_x * p.w), static_cast<float>(p.y + gaze_y * p.h)};
}

wall::Axis2 axisAt(const AxisPad& pad, float x, float y) {
  wall::Axis2 a{(x - pad.center_x) / static_cast<double>(pad.unit_px),
                (pad.center_y - y) / static_cast<double>(pad.unit_px)};
  const double length = std::hypot(a.x, a.y);
  if (length > pad.max_length) {
    a.x *= pad.max_length / length;
    a.y *= pad.max_length / length;
  }
  return a;
}

std::array<float, 2> axisPoint(const AxisPad& pad, const wall::Axis2& axis) {
  return {static_cast<float>(pad.center_x + axis.x * pad.unit_px),
          static_cast<float>(pad.center_y - axis.y * pad.unit_px)};
}

int pickHandle(const AxisPad& pad, const std::array<wall::Axis2, 3>& axes, float x, float y,
               float radius_px) {
  int best = -1;
  float best_d = radius_px;
  for (int i = 0; i < 3; ++i) {
    const auto tip = axisPoint(pad, axes[static_cast<size_t>(i)]);
    const float d = std::hypot(tip[0] - x, tip[1] - y);
    if (d <= best_d) {
      best = i;
      best_d = d;
    }
  }
  return best;
}

UiLayout layoutUi(const wall::WallGeometry& geometry, int width, int height) {
  const float margin = 16;
  const float w = static_cast<float>(std::max(width, 200));
  const float h = static_cast<float>(std::max(height, 200));
  UiLayout l;
  const float top = 40;  // room for the title line
  l.miniature_area = {margin, top, w - 2 * margin, (h - top) * 0.48f};
  l.miniature = layoutMiniature(geometry, l.miniature_area);
  const float below = l.miniature_area.y + l.miniature_area.h + margin;
  const float side = 120;  // zoom slider and readouts column
  const float pad_size = std::max(48.0f, std::min(w - 3 * margin - side, h - below - margin));
  l.pad_area = {margin, below, pad_size, pad_size};
  l.pad.center_x = l.pad_area.x + pad_size / 2;
  l.pad.center_y = l.pad_area.y + pad_size / 2;
  l.pad.max_length = 2.0;
  l.pad.unit_px = pad_size / 2 / static_cast<float>(l.pad.max_length + 0.15);
  const float right_x = l.pad_area.x + pad_size + 2 * margin;
  l.reset_button = {right_x, below, side, 56};
  l.zoom_slider = {right_x + (side - 64) / 2, below + 56 + margin, 64,
                   std::max(48.0f, h - margin - (below + 56 + margin))};
  return l;
}

}  // namespace metawall::handheld

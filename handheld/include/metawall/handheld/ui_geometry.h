// Geometry of the handheld's touch UI (the paper's Figure 4), pure so that it is tested without a
// window and so that a test driving the window knows where to touch: the miniature of the wall's
// tiles where a touch places the gaze, the pad of X/Y/Z axis handles whose length and angle turn
// the model, and the zoom slider. Window pixels: origin top-left, y down.
#pragma once

#include <array>
#include <vector>

#include "metawall/handheld/handheld_state.h"
#include "metawall/wall/geometry.h"

namespace metawall::handheld {

struct RectF {
  float x = 0, y = 0, w = 0, h = 0;
  bool contains(float px, float py) const { return px >= x && px < x + w && py >= y && py < y + h; }
};

// The miniature: the wall's whole pixel plane (bezels included) drawn in `plane`, its tiles in
// `tiles` (row-major, top-left first); what lies between them are the bezels.
struct Miniature {
  RectF plane;
  std::vector<RectF> tiles;
};

// Fits the wall into `area` keeping its physical aspect ratio (width_m : height_m), centred.
// Precondition: validateGeometry(geometry) is ok, area not empty.
Miniature layoutMiniature(const wall::WallGeometry& geometry, const RectF& area);

// The gaze a touch at (x, y) asks for: normalized wall coordinates clamped to [0, 1] (a drag that
// leaves the miniature holds the gaze at its edge).
std::array<double, 2> gazeAt(const Miniature& miniature, float x, float y);
// Where the gaze icon of normalized (gaze_x, gaze_y) is drawn.
std::array<float, 2> gazePoint(const Miniature& miniature, double gaze_x, double gaze_y);

// The axis pad: handles are drawn from the centre; a vector of length 1 (scale 1) is `unit_px`
// long; lengths are capped at `max_length` so a handle stays on the pad.
struct AxisPad {
  float center_x = 0, center_y = 0, unit_px = 1;
  double max_length = 2;
};
// The axis vector (x right, y up) of a handle tip dragged to (x, y).
wall::Axis2 axisAt(const AxisPad& pad, float x, float y);
// Where the tip of `axis` is drawn.
std::array<float, 2> axisPoint(const AxisPad& pad, const wall::Axis2& axis);
// The handle whose tip is nearest to (x, y) within `radius_px`, or -1. On a tie the later handle
// wins (Z, which starts at the centre, before Y and X), matching the drawing order (last on top).
int pickHandle(const AxisPad& pad, const std::array<wall::Axis2, 3>& axes, float x, float y,
               float radius_px);

// The whole window.
struct UiLayout {
  Miniature miniature;
  RectF miniature_area;  // the touch area around the miniature (touches there are clamped)
  RectF pad_area;
  AxisPad pad;
  RectF zoom_slider;
  RectF reset_button;
};
// Layout for a `width` x `height` window: the miniature across the top ~half, the axis pad
// bottom-left, the zoom slider and a reset button bottom-right. Touch targets are at least 48 px.
UiLayout layoutUi(const wall::WallGeometry& geometry, int width, int height);

// Zoom range of the slider (logarithmic).
inline constexpr float kMinZoom = 0.25f, kMaxZoom = 4.0f;

}  // namespace metawall::handheld

// The view of one frame (docs/ARCHITECTURE.md data flow step 4, "Plan"): from the wall, the
// pyramid's level scales, the snapshot's devices (by their roles) and the model's bounds,
// everything a renderer needs to draw its level — the gaze in wall pixels, every level's viewport,
// one model-view matrix and one near/far pair — and, per level, the fields of its render request
// (its sub-frustum, the finer level it must leave to, its own seam band).
//
// Pure and deterministic: every renderer of a wall computes bit-identical results from the same
// snapshot, so viewports abut exactly and depths compare across renderers and levels (the near
// and far planes are shared by every level, not fitted per viewport). No I/O; thread-safe.
#pragma once

#include <optional>
#include <span>
#include <string>
#include <string_view>
#include <vector>

#include <glm/mat4x4.hpp>
#include <glm/vec3.hpp>

#include "metawall/v1/snapshot.pb.h"
#include "metawall/v1/wall.pb.h"
#include "metawall/wall/frustum.h"
#include "metawall/wall/geometry.h"
#include "metawall/wall/hypervolume.h"
#include "metawall/wall/pyramid.h"

namespace metawall::wall {

// How the wall is drawn: the foveated pyramid, or the full-resolution baseline where every
// renderer draws the whole wall at scale 1 (a W × H framebuffer, origin (0, 0)) and the
// compositor depth-composites their partitions of the full LOD.
enum class ViewMode { kFoveated, kFullres };

// "foveated" or "fullres": the mode's name on every command line (renderd, compositord,
// metawall-launch --mode), in stats.json's "mode" and as the data set's layout name.
std::string_view viewModeName(ViewMode mode);
// The mode of such a name, exactly as viewModeName spells it; nullopt for anything else (the
// caller says which flag or field held it).
std::optional<ViewMode> parseViewMode(std::string_view name);
// Every mode's name, foveated first: the choices of a --mode flag.
std::vector<std::string> viewModeNames();

// The model's axis-aligned bounds in model units (DatasetManifest.bounds_min / bounds_max).
struct ModelBounds {
  glm::dvec3 min{-1.0}, max{1.0};
};

// What the frame's snapshot says about the view: the gaze device's gaze (normalized wall
// coordinates, origin top-left), the orientation device's axis images and zoom, the head
// device's eye point. The defaults are the view without devices: centre gaze, identity axes (an
// empty list), zoom 1, the eye at the wall's viewing position.
struct ViewInput {
  double gaze_x = 0.5, gaze_y = 0.5;
  std::vector<Axis2> axes;       // empty: identity rotation, scale 1
  double zoom = 1.0;             // <= 0 or non-finite reads as 1
  bool has_device = false;       // a gaze device was found in the snapshot
  uint64_t arrival_time_us = 0;  // its DeviceState.arrival_time_us; 0 without a device
  // Its packet's send_time_us on stated's clock (plus DeviceState.clock_offset_us, saturating);
  // 0 without a device or a send time.
  uint64_t send_time_us = 0;
  // Its packet's frame (HandheldPacket.frame: the script frame a frame-locked handheld sent
  // that state for); 0 without a device or when not frame-locked.
  uint64_t state_frame = 0;
  // The eye in the wall's frame (HeadPose: metres from the plane's centre, z towards the
  // viewer) where a head device drives it; none: defaultEye, on the normal at viewer_distance_m.
  std::optional<glm::dvec3> eye_m;
};

// The eye positions a head pose may give: in front of the wall by [kMinEyeDistanceM,
// kMaxEyeDistanceM] and at most kMaxEyeDistanceM to either side. A pose outside (or NaN) is
// not drawn from: the eye stays at the wall's viewing position.
inline constexpr double kMinEyeDistanceM = 0.05;
inline constexpr double kMaxEyeDistanceM = 100.0;

// `snapshot` as a ViewInput, each part from the device that drives it (roles.h driversOf with
// `roles`): the gaze device's predicted gaze where the snapshot has one (Snapshot.predicted, gaze
// prediction on) and its packet's gaze elsewhere, the orientation device's axes and zoom, the
// head device's position; the defaults where no device drives a part.
// Values are taken as sent: layoutPyramid and modelViewMatrix sanitize NaN, out-of-range gaze and
// bad zoom; a head outside the bounds above is ignored.
ViewInput viewInputOf(const v1::Snapshot& snapshot, const v1::Roles& roles);
// The same with the default roles (every role to the lowest-numbered live device carrying it).
ViewInput viewInputOf(const v1::Snapshot& snapshot);

// The wall-wide part of a frame's view configuration, fixed for a run.
struct FrameViewConfig {
  WallGeometry geometry;    // validateGeometry(geometry) is ok
  std::vector<int> scales;  // the pyramid's level scales; validateScales(geometry, scales) is ok
  int border_band_px = 4;   // the wall file's border_band_px: seam band in higher-level pixels
  ModelBounds bounds;       // the data set's model bounds
  ViewMode mode = ViewMode::kFoveated;
};

// The part of a frame's view every level shares.
struct FrameView {
  // The gaze in wall pixels: the normalized gaze, clamped to [0, 1] (NaN read as 0.5, as
  // layoutPyramid does), times the plane's size.
  double gaze_x_px = 0, gaze_y_px = 0;
  // Foveated: layoutPyramid(geometry, scales, gaze), level k at index k. Fullres: one viewport,
  // level 0, scale 1, the whole plane.
  std::vector<Viewport> viewports;
  HypervolumeView hypervolume;  // from the axes (identity for none)
  // The eye in the wall's frame: ViewInput.eye_m, else defaultEye(geometry).
  glm::dvec3 eye_m{0.0};
  // modelViewMatrix(hypervolume, zoom, centre, radius, geometry), then moved by the eye's offset
  // from defaultEye: the model stays where it is in front of the wall while the viewer moves.
  glm::dmat4 model_view{1.0};
  // Eye-space distances along −z enclosing the model's bounding sphere after the model-view
  // transform, with a margin of 1% of its radius on either side; near is at least far / 1000
  // (the sphere may hold the eye when zoomed in). Shared by every level: one depth mapping.
  double near_plane = 0, far_plane = 0;
};

// Precondition: config as documented in FrameViewConfig. Degenerate bounds (inverted, NaN,
// infinite or a single point) are read as the unit cube around the origin / a radius of 1, so
// the result is always finite with 0 < near_plane < far_plane.
FrameView computeFrameView(const FrameViewConfig& config, const ViewInput& input);

// One level's render request, as libs/render's ViewRequest wants it.
struct LevelView {
  int level = 0;
  int scale = 1;
  Rect viewport_px;  // wall pixels; the framebuffer's footprint (may overhang the wall)
  // Framebuffer size in renderer pixels: one tile (foveated) or the whole plane (fullres).
  int width = 0, height = 0;
  Frustum frustum;  // subFrustum of viewport_px with the frame's near/far, from its eye
  // Scale 1 only (level 0, fullres): wallFrustum with the frame's near/far, from its eye, and the
  // plane's size,
  // which the renderer draws with through an offset viewport so that level 0's pixels equal the
  // whole-wall render's (render::ViewRequest::plane_frustum). Scale > 1: plane_width = 0.
  Frustum plane_frustum;
  int plane_width = 0, plane_height = 0;
  // The next finer level's viewport and scale (level − 1): its interior is stencilled out of
  // this level. Empty Rect{} and 1 for level 0 and in fullres mode.
  Rect higher_level_px;
  int higher_scale = 1;
  // Width of the seam band in the higher level's pixels (the wall file's border_band_px): in the
  // outer band of higher_level_px this level draws with its depth pushed back.
  int border_band_px = 0;
  // border_band_px when a coarser level surrounds this one (every level but the last of a
  // pyramid with more than one level), else 0 (the last level, a one-level pyramid, fullres).
  int own_border_band_px = 0;
  // The plane, Rect{0, 0, widthPx, heightPx} (render::ViewRequest::wall_px): the sides of
  // viewport_px and higher_level_px on or beyond its edge have no seam band, as there is nothing
  // outside them to blend with.
  Rect wall_px;
};

// The request of `level` in `view`. Precondition: 0 <= level < view.viewports.size() (fullres:
// level 0 only), `view` computed from `config`.
LevelView levelView(const FrameViewConfig& config, const FrameView& view, int level);

}  // namespace metawall::wall

// Several viewers at one wall (docs/ARCHITECTURE.md "Several viewers"): a pyramid around each
// viewer's gaze, the renderers split between the pyramids at every frame, and which viewport's
// pixels win where pyramids overlap.
//
// Who the viewers are comes from the frame's snapshot, and everything else from the wall (and the
// data set's model, for the work), so every renderer computes the same split from the same
// snapshot without talking to the others, and a viewer who joins or leaves re-deals the renderers
// at the next frame.
//
// Where viewports overlap, the finer level wins, and of two viewports of one level the earlier
// viewer's (its interior: the band around it is drawn by both and depth picks). Viewer 0's last
// level covers the wall, so the other viewers' last levels are never drawn, and nothing is drawn
// twice at one level. A viewport whose interior lies inside the interior of a viewport that wins
// over it is not drawn at all.
//
// Pure and deterministic; no I/O; thread-safe.
#pragma once

#include <cstdint>
#include <functional>
#include <optional>
#include <span>
#include <vector>

#include <glm/mat4x4.hpp>
#include <glm/vec2.hpp>
#include <glm/vec3.hpp>

#include "metawall/core/result.h"
#include "metawall/v1/snapshot.pb.h"
#include "metawall/v1/wall.pb.h"
#include "metawall/wall/geometry.h"
#include "metawall/wall/pyramid.h"

namespace metawall::wall {

// The most viewers a wall serves at once (WallFile.max_viewers).
inline constexpr int kMaxViewers = 4;

// One viewer: its gaze device (none: no device drives the gaze, the wall's centre) and its gaze
// in normalized wall coordinates (origin top-left), as viewInputOf takes it: the device's
// predicted gaze where the snapshot has one, its packet's gaze elsewhere.
struct ViewerGaze {
  std::optional<uint32_t> device;
  double gaze_x = 0.5, gaze_y = 0.5;

  bool operator==(const ViewerGaze&) const = default;
};

// The viewers of `snapshot`, at most max_viewers (values below 1 read as 1) of them. Viewer 0 is
// the device of the gaze role (roles.h driversOf; the frame view's gaze), or no device when none
// drives it. Then every other live (not stale) device whose packet carries a gaze: those listed
// in roles.viewers, in that order, when the list is not empty; otherwise every such device in id
// order. With max_viewers 1 the result is viewer 0 alone, the single viewer of today's frame.
std::vector<ViewerGaze> viewersOf(const v1::Snapshot& snapshot, const v1::Roles& roles,
                                  int max_viewers);

// One viewport that is drawn: level `level` of viewer `viewer`'s pyramid, and its renderers.
struct ViewerGroup {
  int viewer = 0;
  int level = 0;
  Viewport viewport;              // layoutPyramid's for the viewer's gaze
  std::vector<int> renderer_ids;  // consecutive ids, at least one
};

struct ViewerSplit {
  // In order of priority: viewer 0's levels, finest first; then the other viewers' foveae in
  // viewer order; then their next levels (level 1 of each, then level 2, ...), their last level
  // excepted. Renderer ids run consecutively in this order, so with one viewer and the levels'
  // fractions as the work the split is the planner's (makePlanForCounts): the same renderers draw
  // the same levels.
  std::vector<ViewerGroup> groups;
  // Per viewer: its gaze is drawn at full detail, by its own fovea or by an earlier viewer's
  // whose interior holds it. False for a viewer whose fovea got no renderer (more pyramids than
  // renderers).
  std::vector<bool> served;
  // Viewports left out because every renderer was taken by earlier ones (a stated degradation:
  // where they would be, a coarser level of some viewer shows).
  int dropped_viewports = 0;
  // The wall plane and the seam band the split was made for (winnersOver's interiors).
  Rect plane;
  int border_band_px = 0;
};

// The work of drawing a level-`level` viewport at `viewport` (wall pixels) whose own pyramid's
// finer level lies at `finer` (empty for a fovea), in any positive unit, the same for every
// renderer of the wall (see ModelWork).
using ViewportWork = std::function<double(int level, const Rect& viewport, const Rect& finer)>;

// The split of `renderer_count` renderers between the pyramids of `viewers` (at least one; viewer
// 0 first) on the pyramid of `scales`, with `fractions` the planner's LOD fraction per level
// (lodFractions): the work of a viewport, unless `work` says it (a work of 0 or less, or not
// finite, reads as the smallest positive one). Candidates are taken in the priority order above;
// one whose interior (its rect less border_band_px · its scale on each side) lies inside the
// interior of a viewport already taken, of its own level or a finer one, is skipped (it would add
// only pixels of that viewport's seam band); the others are taken while renderers remain for one
// each. The renderers are then dealt over the viewports taken in proportion to their work with
// the planner's rule (renderersPerLevel: largest remainder, at least one each).
// Errors: no viewers, more than kMaxViewers, sizes of scales and fractions differ, fewer renderers
// than levels, a bad fraction (renderersPerLevel's). Preconditions: validateGeometry(geometry) and
// validateScales(geometry, scales) are ok.
core::Result<ViewerSplit> splitViewers(const WallGeometry& geometry, std::span<const int> scales,
                                       std::span<const double> fractions,
                                       std::span<const ViewerGaze> viewers, int renderer_count,
                                       int border_band_px, const ViewportWork& work = {});

// The model's work where a frame's viewports lie: a sample of the full mesh's clusters (their
// centres in model space and their triangles), projected once per frame with the whole wall's
// projection, so that the work of a viewport is the triangles whose sample centres land in it.
// A viewport of level k then costs fractions[k] times the triangles in its ring (its rect less
// its own finer level's), plus 1% of the level's whole model so that an empty viewport still
// costs something. Every renderer holds the same sample and projects it alike, so all compute
// the same split. Thread-compatible.
class ModelWork {
 public:
  struct Probe {
    glm::dvec3 centre{0.0};  // model space
    double triangles = 0;
  };
  // `probes` may be empty: every viewport then costs its level's fraction, the planner's work.
  ModelWork(std::vector<Probe> probes, std::vector<double> fractions);

  // Projects the probes for a frame: `clip_from_model` is the whole wall's projection times the
  // frame's model-view; `plane` the wall in pixels.
  void project(const glm::dmat4& clip_from_model, const Rect& plane);
  // The ViewportWork of the projected frame, for splitViewers (valid while this object is);
  // empty without probes, so that the split takes the levels' fractions.
  ViewportWork viewportWork() const;
  // The sampled triangles whose centres fall in `r`.
  double trianglesIn(const Rect& r) const;

 private:
  std::vector<Probe> probes_;
  std::vector<double> fractions_;
  std::vector<glm::dvec2> projected_;  // wall pixels; NaN behind the eye
  double total_ = 0;
};

// What one renderer draws in a split: group `group`, as renderer `rank` of `count`.
struct ViewerAssignment {
  size_t group = 0;
  uint32_t rank = 0, count = 1;
};
// The assignment of renderer `renderer_id`; nullopt when no group holds it (an id outside the
// split's renderers).
std::optional<ViewerAssignment> assignmentOf(const ViewerSplit& split, int renderer_id);

// A viewport whose pixels win over group `group`'s: every group taken of a finer level (push:
// true, its border band drawn by this one with pushed-back depth), and every earlier group of the
// same level (push: false). Only those that overlap the group's viewport. `interior` is where the
// winner alone shows: its rect less its seam band (border_band_px · scale) on the sides that are
// not on the wall plane's edge (along the edge there is no band).
struct WinningViewport {
  Rect rect;
  int scale = 1;
  bool push = true;
  Rect interior;

  bool operator==(const WinningViewport&) const = default;
};
std::vector<WinningViewport> winnersOver(const ViewerSplit& split, size_t group);

}  // namespace metawall::wall

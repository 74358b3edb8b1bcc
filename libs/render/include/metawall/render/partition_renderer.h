// Rendering one renderer's partition of a level's LOD into its viewport (docs/ARCHITECTURE.md data
// flow step 5, "Render"): cluster culling against the viewport's sub-frustum and normal cones,
// stencil masking of the finer level's interior, screen-door seams in the border bands, and the
// readback of colour and depth into a pixels::ViewportImage for the fragment codec (step 6).
//
// Seams (docs/ARCHITECTURE.md step 5). Let H be the next finer level's viewport (wall pixels) and
// b = border_band_px * higher_scale the width of its border band in wall pixels; H's interior is
// H shrunk by b on every inner side. Wall edges: a side of a viewport that lies on or beyond the
// edge of ViewRequest::wall_px (an open side) has nothing outside it to blend with, so it has no
// seam band: H's interior reaches past H's open sides (to the image's edge), and a level's own
// checkerboard band (below) runs along its inner sides only. An empty wall_px means no side is
// open: bands on all four sides.
//  - Stencil: a pixel of this level whose footprint (s × s wall pixels) lies entirely inside H's
//    interior is stencilled out before anything is drawn: it stays vacant (depth kFarDepth).
//  - Pushed-back depth: a pixel whose footprint meets H but is not stencilled (H's band, and the
//    pixels straddling the interior's edge) is drawn with its depth pushed back: the fragment's
//    eye-space distance d becomes d·(1 + kBandDepthPush), re-projected with the request's own
//    near/far planes and written through gl_FragDepth (clamped so it never reads as vacant). The
//    push depends only on the fragment's depth and the shared near/far pair, so every renderer of
//    a level pushes the same surface to the same depth and sort-last compositing stays exact.
//  - Checkerboard: a level with own_border_band_px = n > 0 draws, in its outer band of n of its
//    own pixels (on its inner sides; the image's footprint is placement's origin and
//    width·s x height·s wall pixels), only the pixels whose wall cell (floor(wall_x / s) +
//    floor(wall_y / s)) is even, so the phase comes from wall coordinates and every renderer of the
//    level agrees. The other half stays vacant and the coarser level's pushed-back pixels show
//    through: half fine, half coarse pixels across the seam.
//
// Several viewers (ViewRequest::exclusions). Each viewer has its own pyramid of viewports, and a
// pixel of this level may lie under several other viewports whose pixels win over it: a finer
// level of any viewer, or this same level of an earlier viewer. Each is a StencilExclusion and is
// treated exactly as H above (interior, band, open sides), with one difference: push = false
// leaves its band at plain depth (both draw there and depth compositing picks, as between two
// renderers of one level). All pushed bands are written first and then all masked interiors, so
// an interior wins over any band. higher_level_px is simply the first exclusion of the list (one
// code path): a request with one exclusion equal to it renders the same image. Pass 1 skips a
// cluster whose box projects inside any masked interior; pass 2 draws the clusters reaching any
// push band, scissored to the bounding box of all push bands (the stencil selects the pixels).
//
// Runtime deal (ViewRequest::deal_count, deal_rank). Any renderer may be asked to draw any
// level's share at run time, so it may hold the whole level (mesh::mergeDealtPartitions, the
// clusters in prep's deal order) and draw only clusters i with i mod deal_count == deal_rank:
// for a level dealt cluster g to renderer g mod n, that is exactly what prep's partition of
// renderer deal_rank among deal_count would draw, and the deal_count shares together draw the
// whole level once. Every other decision (cut, culling, stencil) is per cluster, so the shares
// depth-composite into the deal_count 1 image.
//
// LOD. With LodMode::kCluster each cluster is first tested against the cut (its own projected
// error at most tau_px, its parent's above, in this viewport's pixels at the request's frustum);
// with kExact only depth 0 is drawn. Every renderer of a level makes the same choice for the same
// view, cluster by cluster, so their shares join into one crack-free surface.
//
// Culling. A cluster is skipped when its bounding sphere or box lies outside one of the six
// planes of projection·model_view (the sub-frustum, near and far included), or when its normal
// cone faces away from the eye. Back faces are culled by GL too (counter-clockwise triangles are
// front faces, as the partitioner's meshoptimizer cones assume), so culling changes nothing in
// the image: a culled render equals the unculled one pixel for pixel.
//
// Colour. kShaded: a bone-white surface lit by a headlight (a light at the eye), Lambert on the
// per-vertex normals plus ambient, both faces lit alike; a partition with vertex colours
// (mesh::PartitionView::colors) has the lighting multiplied by its interpolated vertex colour
// instead of bone white (their alpha is not used: pixels stay opaque). kByRenderer: the same
// lighting on rendererColour(renderer_id), a distinct hue per renderer (the paper's figures). Alpha
// is 255.
//
// Threads: everything here runs on the thread where the GlContext is current.
#pragma once

#include <cstdint>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include <glm/mat4x4.hpp>

#include "metawall/core/result.h"
#include "metawall/mesh/partition_file.h"
#include "metawall/pixels/fragment_codec.h"
#include "metawall/pixels/image.h"
#include "metawall/render/gl_context.h"
#include "metawall/wall/frustum.h"
#include "metawall/wall/geometry.h"

namespace metawall::render {

enum class ColourMode { kShaded, kByRenderer };

// Which clusters of the partition's LOD hierarchy (metawall/mesh/cluster_lod.h) are drawn:
// kExact draws depth 0, the level's own LOD mesh (the paper's discrete LODs); kCluster draws the
// view-dependent cut for ViewRequest::tau_px.
enum class LodMode { kExact, kCluster };

// Relative push-back of the eye-space distance in the band where a coarser level meets a finer
// one (1%: more than the distance between two LODs' surfaces at the pyramid's fractions, far
// less than the model's depth).
inline constexpr double kBandDepthPush = 0.01;

// A distinct, saturated colour per renderer id (RGBA8 as pixels::packRgba, alpha 255); ids that
// differ by less than the palette's size (12) get different hues.
uint32_t rendererColour(uint32_t renderer_id);

// Another viewport whose pixels win over this one's (several viewers): a finer level of any
// viewer, or this same level of an earlier viewer. Treated as ViewRequest::higher_level_px is
// (see the top of this file): its interior (rect shrunk by band_px * scale wall pixels on its
// inner sides, reaching past its open sides) is masked, and the pixels meeting rect but not
// masked are its band.
struct StencilExclusion {
  wall::Rect rect;   // its viewport, wall pixels; an empty rect excludes nothing
  int scale = 1;     // its level's scale, >= 1
  int band_px = 0;   // its border band, in its own pixels (the wall file's border_band_px), >= 0
  bool push = true;  // true: in its band this level draws with pushed-back depth (stencil 2),
                     // as for higher_level_px; false: the band is drawn normally (the same
                     // level: both draw there and depth compositing picks)
};

struct ViewRequest {
  int width = 0, height = 0;            // framebuffer = one tile's pixels (fullres: the whole wall)
  pixels::ViewportPlacement placement;  // origin on the wall (may be negative) and scale s
  wall::Frustum frustum;                // this viewport's off-axis sub-frustum (wall::subFrustum)
  glm::dmat4 model_view{1.0};
  // Optional, for a scale-1 viewport (level 0; fullres): the whole plane's frustum
  // (wall::wallFrustum with the same near/far) and the plane's size W x H in pixels. When
  // plane_width > 0, scale is 1 and the viewport lies on the plane, the geometry is drawn with
  // plane_frustum's projection and the GL viewport (0, 0, W, H) into a W x H framebuffer of
  // which only the viewport's width x height pixels are cleared, drawn (scissored) and read back
  // (memory is committed for those pages only). Every vertex then has the clip and window
  // coordinates of a whole-wall render, bit for bit, so the fovea equals the full-resolution
  // frame pixel for pixel. The sub-frustum's different matrix, or the plane's
  // matrix with an offset viewport on a width x height framebuffer (window coordinates shifted
  // in float), leaves one-unit colour differences and flipped edge pixels. `frustum` still
  // drives culling. A plane beyond GL_MAX_VIEWPORT_DIMS or GL_MAX_RENDERBUFFER_SIZE falls back to
  // drawing with `frustum` on a width x height framebuffer, logged once.
  wall::Frustum plane_frustum;
  int plane_width = 0, plane_height = 0;
  // The next higher (finer) level's viewport in wall pixels, empty Rect for level 0 / fullres:
  // its interior is stencilled out; in its outer band of `border_band_px` pixels of the higher
  // level (band_wall_px = border_band_px * higher_scale) this level draws with depth pushed back.
  wall::Rect higher_level_px;
  int higher_scale = 1;
  // The width of the higher level's band in its pixels: the wall file's border_band_px (the
  // higher level's own_border_band_px). Only read when higher_level_px is not empty.
  int border_band_px = 4;
  // This level's own border band: when > 0 this (higher) level draws only a checkerboard of
  // pixels in its outer band of that many of its own pixels (level 0 of a pyramid with >1 level,
  // and every level that has a lower level around it).
  int own_border_band_px = 0;
  // The wall (the plane) in wall pixels, Rect{0, 0, W, H}: a side of this viewport's footprint or
  // of higher_level_px with x <= wall_px.x, y <= wall_px.y, right() >= wall_px.right() or
  // bottom() >= wall_px.bottom() lies on the wall's edge and gets no seam band (see the top of
  // this file). Empty: no side lies on an edge, bands on every side.
  wall::Rect wall_px;
  // Further viewports that win over this one (several viewers), after higher_level_px (which is
  // the first exclusion when not empty). Every exclusion's pushed band is written before any
  // masked interior, so a masked pixel stays masked whatever band it also lies in.
  std::vector<StencilExclusion> exclusions;
  // The runtime deal: only the partition's clusters i with i % deal_count == deal_rank are drawn
  // (a merged level dealt to deal_count renderers, this one being deal_rank; see the top of this
  // file). 1 and 0: every cluster. deal_count >= 1 and deal_rank < deal_count.
  uint32_t deal_count = 1, deal_rank = 0;
  ColourMode colour = ColourMode::kShaded;
  uint32_t renderer_id = 0;
  bool cull = true;
  // The LOD cut: with kCluster a cluster is drawn when its projected error is at most tau_px of
  // this viewport's own pixels (each placement.scale wall pixels wide) and its parent's is above.
  LodMode lod = LodMode::kExact;
  double tau_px = 0.5;
  // kCluster only: the level's triangle budget for this view (all its renderers together). When
  // > 0, tau_px is raised along mesh::budgetCut's ladder to the finest rung at which the level
  // sample (mesh::LevelSample) estimates the level's cut in view within it; every renderer of the
  // level holds the same sample and is given the same budget, so all draw one cut. A partition
  // without a sample draws at tau_px. 0: no budget.
  double triangle_budget = 0;
};

struct RenderStats {
  // Triangles of the clusters drawn (before GL's back-face cull): both passes, and each apart
  // (the partition pass, and the seam band's pass with pushed-back depth).
  uint64_t triangles_drawn = 0;
  uint64_t partition_triangles = 0, band_triangles = 0;
  // Clusters of pass 1, and the clusters of this renderer's share (ViewRequest::deal_rank of
  // deal_count), drawn or not.
  uint64_t clusters_drawn = 0, clusters_total = 0;
  // kCluster: the tau the cut used (ViewRequest::tau_px, or the budget's rung); 0 with kExact.
  double tau_px = 0;
  // With a triangle budget: the level sample's estimate of the level's cut in view at
  // ViewRequest::tau_px, before the budget (the whole level's, all renderers together); else 0.
  double estimated_triangles = 0;
  double render_ms = 0;    // culling, drawing and glFinish
  double readback_ms = 0;  // reading colour and depth into the image, row flip included
};

// What a renderer requires of the partition it is given; unset fields are not checked.
struct PartitionExpectation {
  std::optional<uint64_t> wall_fingerprint = std::nullopt;  // wall::wallFingerprint of the wall
  std::optional<uint32_t> layout = std::nullopt;  // mesh::kLayoutFoveated / kLayoutFullres
  std::optional<uint32_t> level = std::nullopt;
  std::optional<uint32_t> renderer_id = std::nullopt;
};

// Ok when `info` meets `expected`; otherwise an Error naming the field and both values, e.g.
// "partition made for another wall (fingerprint 0x1234..., this wall 0xabcd...)". Pure.
core::Status checkPartition(const mesh::PartitionInfo& info, const PartitionExpectation& expected);

class PartitionRenderer {  // uploads one partition once; renders views of it
 public:
  // Checks `partition` against `expected` (nothing is uploaded when that fails), then uploads its
  // positions, normals, indices (and colours, when it has them) once into immutable GL buffers
  // and keeps a copy of its cluster records for culling; the data the view points at may be
  // freed afterwards (a file closed, a mesh::MergedPartition destroyed). The view must meet
  // mesh::PartitionView's contract (parsePartition's checks: indices below the vertex count,
  // cluster ranges inside the triangles, as many normals and colours as positions); it is not
  // checked again. Compiles the embedded shaders (shaders/*.glsl). Errors: a mismatched
  // partition, a shader that does not compile or link, GL out of memory. `context` must be
  // current and outlive the renderer.
  static core::Result<std::unique_ptr<PartitionRenderer>> create(
      GlContext& context, const mesh::PartitionView& partition,
      const PartitionExpectation& expected = {});
  // The same for an open partition file: create(context, partition.view(), expected).
  static core::Result<std::unique_ptr<PartitionRenderer>> create(
      GlContext& context, const mesh::PartitionFile& partition,
      const PartitionExpectation& expected = {});

  PartitionRenderer(const PartitionRenderer&) = delete;
  PartitionRenderer& operator=(const PartitionRenderer&) = delete;
  ~PartitionRenderer();

  // Renders into `out` (resized to width x height): colour RGBA8 and 24-bit depth, vacant where
  // nothing was drawn or stencilled out (pixels::ViewportImage conventions: row 0 is the top of
  // the viewport, depth kFarDepth = vacant). The framebuffer is
  // (re)allocated when width x height changes. Errors (out is then unspecified): width or height
  // outside 1..pixels::kMaxViewportSize or above GL_MAX_RENDERBUFFER_SIZE, placement.scale
  // outside 1..pixels::kMaxScale, a frustum that is not a valid perspective (left >= right,
  // bottom >= top, not 0 < near < far), non-finite matrices, higher_scale or an exclusion's
  // scale below 1, a negative band width, deal_count 0 or deal_rank >= deal_count, a GL error.
  core::Result<RenderStats> render(const ViewRequest& request, pixels::ViewportImage& out);

  const mesh::PartitionInfo& info() const;
  uint64_t triangleCount() const;
  uint64_t clusterCount() const;

 private:
  struct State;
  explicit PartitionRenderer(std::unique_ptr<State> state);
  std::unique_ptr<State> state_;
};

// One-shot, no sockets (tests, reference images, tools): opens the partition file, makes a
// context (`context_options`), checks the partition against `expected`, renders `request` once.
// Errors gain the file's path; nothing is written to `out` on error.
core::Result<RenderStats> renderPartitionFile(const std::string& partition_path,
                                              const ViewRequest& request,
                                              pixels::ViewportImage& out,
                                              const PartitionExpectation& expected = {},
                                              const ContextOptions& context_options = {});

}  // namespace metawall::render

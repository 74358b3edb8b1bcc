#include "metawall/render/partition_renderer.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstring>
#include <limits>

#include <fmt/format.h>
#include <glm/gtc/type_ptr.hpp>
#include <glm/matrix.hpp>

#include "gl_util.h"
#include "metawall/core/int_math.h"
#include "metawall/core/log.h"
#include "metawall/mesh/cluster_lod.h"
#include "metawall/mesh/culling.h"

namespace metawall::render {
namespace {

using core::ceilDiv;
using core::floorDiv;

using core::Error;

// Stencil values: 0 draw normally, 1 never draw (the finer level's interior, the holes of this
// level's own checkerboard band), 2 draw with pushed-back depth (the finer level's band).
constexpr GLint kStencilMasked = 1;
constexpr GLint kStencilPushed = 2;

// Surface colour of kShaded: bone white.
constexpr float kBoneColour[3] = {0.93f, 0.89f, 0.80f};

double msSince(std::chrono::steady_clock::time_point start) {
  return std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - start)
      .count();
}

// A rectangle of framebuffer pixels in image coordinates (row 0 at the top), half-open.
struct PixelRect {
  int x0 = 0, y0 = 0, x1 = 0, y1 = 0;
  bool empty() const { return x0 >= x1 || y0 >= y1; }
};

// The pixels of a w x h viewport at `p` whose footprint meets wall rectangle `r` (outer) or lies
// entirely inside it (inner), clipped to the image.
PixelRect pixelsMeeting(const wall::Rect& r, const pixels::ViewportPlacement& p, int w, int h) {
  if (r.empty()) return {};
  PixelRect q{floorDiv(r.x - p.x, p.scale), floorDiv(r.y - p.y, p.scale),
              ceilDiv(r.right() - p.x, p.scale), ceilDiv(r.bottom() - p.y, p.scale)};
  q = {std::clamp(q.x0, 0, w), std::clamp(q.y0, 0, h), std::clamp(q.x1, 0, w),
       std::clamp(q.y1, 0, h)};
  return q;
}
PixelRect pixelsInside(const wall::Rect& r, const pixels::ViewportPlacement& p, int w, int h) {
  if (r.empty()) return {};
  PixelRect q{ceilDiv(r.x - p.x, p.scale), ceilDiv(r.y - p.y, p.scale),
              floorDiv(r.right() - p.x, p.scale), floorDiv(r.bottom() - p.y, p.scale)};
  q = {std::clamp(q.x0, 0, w), std::clamp(q.y0, 0, h), std::clamp(q.x1, 0, w),
       std::clamp(q.y1, 0, h)};
  return q;
}

// Which sides of `r` lie on or beyond the edge of `wall` (ViewRequest::wall_px): those have no
// seam band. None for an empty `wall`.
struct OpenSides {
  bool left = false, top = false, right = false, bottom = false;
};
OpenSides openSides(const wall::Rect& r, const wall::Rect& wall) {
  if (wall.empty()) return {};
  return {r.x <= wall.x, r.y <= wall.y, r.right() >= wall.right(), r.bottom() >= wall.bottom()};
}

// One StencilExclusion in image pixels: `band` the pixels whose footprint meets its viewport
// (stencil 2 when `push`), `inner` those whose footprint lies inside its interior (stencil 1).
struct ExclusionPixels {
  PixelRect band, inner;
  bool push = true;
};

// The pixels of exclusion `e` for the w x h image at `place` (see the top of
// partition_renderer.h): its interior is its rect shrunk by band_px * scale on its inner sides;
// past its open sides the interior reaches one pixel beyond this image, so the pixels straddling
// the wall's edge there are masked too (the exclusion covers their part on the wall, and nothing
// lies beyond it).
ExclusionPixels exclusionPixels(const StencilExclusion& e, const pixels::ViewportPlacement& place,
                                int w, int h, const wall::Rect& wall_px) {
  const wall::Rect& hr = e.rect;
  const int b = e.band_px * e.scale;
  const OpenSides open = openSides(hr, wall_px);
  const int s = place.scale;
  const int ix0 = open.left ? std::min(hr.x, place.x) - s : hr.x + b;
  const int iy0 = open.top ? std::min(hr.y, place.y) - s : hr.y + b;
  const int ix1 = open.right ? std::max(hr.right(), place.x + w * s) + s : hr.right() - b;
  const int iy1 = open.bottom ? std::max(hr.bottom(), place.y + h * s) + s : hr.bottom() - b;
  const wall::Rect interior{ix0, iy0, ix1 - ix0, iy1 - iy0};
  return {pixelsMeeting(hr, place, w, h), pixelsInside(interior, place, w, h), e.push};
}

// The smallest rectangle holding `a` and `b` (either may be empty).
PixelRect boundingBox(const PixelRect& a, const PixelRect& b) {
  if (a.empty()) return b;
  if (b.empty()) return a;
  return {std::min(a.x0, b.x0), std::min(a.y0, b.y0), std::max(a.x1, b.x1), std::max(a.y1, b.y1)};
}

// The pixels of a w x h image that a box of model space (projected with clip_from_model, the
// image's own projection) can cover, with a pixel to spare for rounding: the whole image when a
// corner lies behind the eye.
PixelRect projectedPixels(const glm::dmat4& clip_from_model, const glm::vec3& lo,
                          const glm::vec3& hi, int w, int h) {
  double x0 = std::numeric_limits<double>::max(), y0 = x0, x1 = -x0, y1 = -x0;
  for (int corner = 0; corner < 8; ++corner) {
    const glm::dvec4 c =
        clip_from_model * glm::dvec4((corner & 1) ? hi.x : lo.x, (corner & 2) ? hi.y : lo.y,
                                     (corner & 4) ? hi.z : lo.z, 1.0);
    if (!(c.w > 1e-9)) return {0, 0, w, h};
    const double px = (c.x / c.w + 1.0) * 0.5 * w, py = (1.0 - c.y / c.w) * 0.5 * h;
    x0 = std::min(x0, px);
    x1 = std::max(x1, px);
    y0 = std::min(y0, py);
    y1 = std::max(y1, py);
  }
  auto clampTo = [](double v, int limit) {
    return static_cast<int>(std::clamp(v, 0.0, static_cast<double>(limit)));
  };
  return {clampTo(std::floor(x0) - 1, w), clampTo(std::floor(y0) - 1, h),
          clampTo(std::ceil(x1) + 1, w), clampTo(std::ceil(y1) + 1, h)};
}

// Where the w x h image lies in the framebuffer, in GL coordinates (origin bottom-left): (0, 0)
// for a w x h framebuffer; the image's place on the plane when drawing on the whole plane.
struct GlOrigin {
  int x = 0, y = 0;
};

// Scissor (GL coordinates: origin bottom-left) of an image rectangle.
void scissorTo(const PixelRect& r, int height, GlOrigin o) {
  glScissor(o.x + r.x0, o.y + height - r.y1, r.x1 - r.x0, r.y1 - r.y0);
}

bool finite(const glm::dmat4& m) {
  for (int c = 0; c < 4; ++c)
    for (int r = 0; r < 4; ++r)
      if (!std::isfinite(m[c][r])) return false;
  return true;
}

// The matrix that maps the NDC rectangle of image rectangle `r` onto the whole NDC square, so
// that frustumPlanes(sub · projection · model_view) is the frustum of just those pixels.
glm::dmat4 subRectMatrix(const PixelRect& r, int w, int h) {
  const double xa = 2.0 * r.x0 / w - 1.0, xb = 2.0 * r.x1 / w - 1.0;
  // Image rows run down, NDC y up.
  const double ya = 1.0 - 2.0 * r.y1 / h, yb = 1.0 - 2.0 * r.y0 / h;
  glm::dmat4 m(1.0);
  m[0][0] = 2.0 / (xb - xa);
  m[3][0] = -(xa + xb) / (xb - xa);
  m[1][1] = 2.0 / (yb - ya);
  m[3][1] = -(ya + yb) / (yb - ya);
  return m;
}

}  // namespace

uint32_t rendererColour(uint32_t renderer_id) {
  // Twelve hues 30 degrees apart, in an order that puts neighbours' hues far apart.
  static constexpr uint32_t kPalette[12] = {
      pixels::packRgba(230, 25, 75),  pixels::packRgba(60, 180, 75),
      pixels::packRgba(0, 130, 200),  pixels::packRgba(255, 225, 25),
      pixels::packRgba(145, 30, 180), pixels::packRgba(245, 130, 48),
      pixels::packRgba(70, 240, 240), pixels::packRgba(240, 50, 230),
      pixels::packRgba(210, 245, 60), pixels::packRgba(0, 128, 128),
      pixels::packRgba(170, 110, 40), pixels::packRgba(128, 128, 255)};
  return kPalette[renderer_id % 12];
}

core::Status checkPartition(const mesh::PartitionInfo& info, const PartitionExpectation& e) {
  if (e.wall_fingerprint && info.wall_fingerprint != *e.wall_fingerprint)
    return Error(
        fmt::format("partition made for another wall (fingerprint {:#018x}, this wall "
                    "{:#018x}); run metawall-prep again for this wall",
                    info.wall_fingerprint, *e.wall_fingerprint));
  if (e.layout && info.layout != *e.layout)
    return Error(fmt::format("partition of layout {} ({}), want layout {}", info.layout,
                             info.layout == mesh::kLayoutFullres ? "fullres" : "foveated",
                             *e.layout));
  if (e.level && info.level != *e.level)
    return Error(fmt::format("partition of level {}, want level {}", info.level, *e.level));
  if (e.renderer_id && info.renderer_id != *e.renderer_id)
    return Error(fmt::format("partition of renderer {}, want renderer {}", info.renderer_id,
                             *e.renderer_id));
  return {};
}

struct PartitionRenderer::State {
  GlContext* context = nullptr;
  mesh::PartitionInfo info;
  std::vector<mesh::ClusterRecord> clusters;
  std::vector<mesh::ClusterRecord> level_sample;  // the level's sample (mesh::LevelSample)
  uint32_t sample_weight = 0;
  uint64_t triangle_count = 0;

  GlBuffer positions, normals, indices, colors;  // colors: only when the partition has them
  bool has_colors = false;
  GlVertexArray vao;
  GlVertexArray empty_vao;  // for the full-screen checker triangle
  GlProgram mesh_program, pushed_program, checker_program;
  struct MeshUniforms {
    GLint clip_from_model = -1, eye_from_model = -1, eye_normal_from_model = -1, base_colour = -1,
          use_vertex_colour = -1;
    GLint near_plane = -1, far_plane = -1, push = -1;
  } mesh_u, pushed_u;
  GLint checker_inner = -1, checker_height = -1, checker_parity = -1;

  int fb_width = 0, fb_height = 0;
  int rb_width = 0, rb_height = 0;  // the readback's size (the pixel pack buffers')
  GlFramebuffer fbo;
  bool plane_fallback_logged = false;  // the note that a plane exceeds the viewport limits
  GlRenderbuffer colour_rb, depth_rb;
  GlBuffer colour_pbo, depth_pbo;

  // Scratch reused across frames.
  std::vector<ExclusionPixels> exclusions;       // higher_level_px, then request.exclusions
  std::vector<mesh::TriangleRange> ranges;       // pass 1: stencil 0, plain depth
  std::vector<mesh::TriangleRange> band_ranges;  // pass 2: stencil 2, pushed-back depth
  PixelRect drawn;  // the image pixels the clusters of both passes can cover (cullForPasses)
  std::vector<GLsizei> counts;
  std::vector<const void*> offsets;

  // The framebuffer fb_width x fb_height; the pixel pack buffers hold read_width x read_height.
  core::Status ensureFramebuffer(int width, int height, int read_width, int read_height);
  // Culls this renderer's share (request.deal_rank of deal_count) against `exclusions`.
  void cullForPasses(const ViewRequest& request, const glm::dmat4& projection,
                     const glm::dmat4& clip_from_model, int w, int h, RenderStats& stats);
  // Draws `ranges` (already culled) with the bound program; returns the triangles submitted.
  uint64_t draw(const std::vector<mesh::TriangleRange>& r);
};

core::Status PartitionRenderer::State::ensureFramebuffer(int width, int height, int read_width,
                                                         int read_height) {
  if (fbo.get() != 0 && width == fb_width && height == fb_height && read_width == rb_width &&
      read_height == rb_height)
    return {};
  fbo.reset();
  colour_rb.reset();
  depth_rb.reset();
  colour_pbo.reset();
  depth_pbo.reset();
  GLuint name = 0;
  glCreateRenderbuffers(1, &name);
  colour_rb = GlRenderbuffer(name);
  glNamedRenderbufferStorage(colour_rb.get(), GL_RGBA8, width, height);
  glCreateRenderbuffers(1, &name);
  depth_rb = GlRenderbuffer(name);
  glNamedRenderbufferStorage(depth_rb.get(), GL_DEPTH24_STENCIL8, width, height);
  glCreateFramebuffers(1, &name);
  fbo = GlFramebuffer(name);
  glNamedFramebufferRenderbuffer(fbo.get(), GL_COLOR_ATTACHMENT0, GL_RENDERBUFFER, colour_rb.get());
  glNamedFramebufferRenderbuffer(fbo.get(), GL_DEPTH_STENCIL_ATTACHMENT, GL_RENDERBUFFER,
                                 depth_rb.get());
  const GLenum status = glCheckNamedFramebufferStatus(fbo.get(), GL_FRAMEBUFFER);
  if (status != GL_FRAMEBUFFER_COMPLETE)
    return Error(fmt::format("framebuffer {}x{} incomplete: 0x{:x}", width, height, status));
  // Pixel pack buffers for the readback: both reads are queued before either is mapped.
  const auto bytes = static_cast<GLsizeiptr>(read_width) * read_height * 4;
  glCreateBuffers(1, &name);
  colour_pbo = GlBuffer(name);
  glNamedBufferStorage(colour_pbo.get(), bytes, nullptr, GL_MAP_READ_BIT);
  glCreateBuffers(1, &name);
  depth_pbo = GlBuffer(name);
  glNamedBufferStorage(depth_pbo.get(), bytes, nullptr, GL_MAP_READ_BIT);
  if (auto s = checkGl(fmt::format("framebuffer {}x{}", width, height)); !s) {
    fbo.reset();
    return s;
  }
  fb_width = width;
  fb_height = height;
  rb_width = read_width;
  rb_height = read_height;
  return {};
}

uint64_t PartitionRenderer::State::draw(const std::vector<mesh::TriangleRange>& r) {
  counts.clear();
  offsets.clear();
  uint64_t triangles = 0;
  for (const mesh::TriangleRange& range : r) {
    counts.push_back(static_cast<GLsizei>(range.triangle_count * 3));
    offsets.push_back(reinterpret_cast<const void*>(static_cast<uintptr_t>(range.first_triangle) *
                                                    3 * sizeof(uint32_t)));
    triangles += range.triangle_count;
  }
  if (!counts.empty()) {
    glMultiDrawElements(GL_TRIANGLES, counts.data(), GL_UNSIGNED_INT, offsets.data(),
                        static_cast<GLsizei>(counts.size()));
  }
  return triangles;
}

PartitionRenderer::PartitionRenderer(std::unique_ptr<State> state) : state_(std::move(state)) {}
PartitionRenderer::~PartitionRenderer() = default;

const mesh::PartitionInfo& PartitionRenderer::info() const {
  return state_->info;
}
uint64_t PartitionRenderer::triangleCount() const {
  return state_->triangle_count;
}
uint64_t PartitionRenderer::clusterCount() const {
  return state_->clusters.size();
}

core::Result<std::unique_ptr<PartitionRenderer>> PartitionRenderer::create(
    GlContext& context, const mesh::PartitionFile& partition,
    const PartitionExpectation& expected) {
  return create(context, partition.view(), expected);
}

core::Result<std::unique_ptr<PartitionRenderer>> PartitionRenderer::create(
    GlContext& context, const mesh::PartitionView& view, const PartitionExpectation& expected) {
  if (auto s = checkPartition(view.info, expected); !s) return s.error();
  auto st = std::make_unique<State>();
  st->context = &context;
  st->info = view.info;
  st->clusters.assign(view.clusters.begin(), view.clusters.end());
  st->level_sample.assign(view.level_sample.begin(), view.level_sample.end());
  st->sample_weight = view.sample_weight;
  st->triangle_count = view.triangleCount();

  auto mesh_program = buildProgram("mesh", "");
  if (!mesh_program) return mesh_program.error();
  auto pushed_program = buildProgram("mesh", "#define METAWALL_PUSH_BACK 1\n");
  if (!pushed_program) return pushed_program.error().context("push-back variant");
  auto checker_program = buildProgram("checker", "");
  if (!checker_program) return checker_program.error();
  st->mesh_program = std::move(*mesh_program);
  st->pushed_program = std::move(*pushed_program);
  st->checker_program = std::move(*checker_program);
  auto uniforms = [](GLuint p) {
    State::MeshUniforms u;
    u.clip_from_model = glGetUniformLocation(p, "clip_from_model");
    u.eye_from_model = glGetUniformLocation(p, "eye_from_model");
    u.eye_normal_from_model = glGetUniformLocation(p, "eye_normal_from_model");
    u.base_colour = glGetUniformLocation(p, "base_colour");
    u.use_vertex_colour = glGetUniformLocation(p, "use_vertex_colour");
    u.near_plane = glGetUniformLocation(p, "near_plane");
    u.far_plane = glGetUniformLocation(p, "far_plane");
    u.push = glGetUniformLocation(p, "push");
    return u;
  };
  st->mesh_u = uniforms(st->mesh_program.get());
  st->pushed_u = uniforms(st->pushed_program.get());
  st->checker_inner = glGetUniformLocation(st->checker_program.get(), "inner_rect");
  st->checker_height = glGetUniformLocation(st->checker_program.get(), "image_height");
  st->checker_parity = glGetUniformLocation(st->checker_program.get(), "cell_parity");

  GLuint name = 0;
  glCreateVertexArrays(1, &name);
  st->vao = GlVertexArray(name);
  glCreateVertexArrays(1, &name);
  st->empty_vao = GlVertexArray(name);
  if (!view.positions.empty() && !view.indices.empty()) {
    // Immutable buffers (no flags: never mapped or updated), straight from the view's memory
    // (a file's mapping, a merged level): GL copies it, the caller may free it afterwards.
    glCreateBuffers(1, &name);
    st->positions = GlBuffer(name);
    glNamedBufferStorage(name, static_cast<GLsizeiptr>(view.positions.size_bytes()),
                         view.positions.data(), 0);
    glCreateBuffers(1, &name);
    st->normals = GlBuffer(name);
    glNamedBufferStorage(name, static_cast<GLsizeiptr>(view.normals.size_bytes()),
                         view.normals.data(), 0);
    glCreateBuffers(1, &name);
    st->indices = GlBuffer(name);
    glNamedBufferStorage(name, static_cast<GLsizeiptr>(view.indices.size_bytes()),
                         view.indices.data(), 0);
    const GLuint vao = st->vao.get();
    glVertexArrayVertexBuffer(vao, 0, st->positions.get(), 0, sizeof(glm::vec3));
    glVertexArrayVertexBuffer(vao, 1, st->normals.get(), 0, sizeof(glm::vec3));
    glVertexArrayAttribFormat(vao, 0, 3, GL_FLOAT, GL_FALSE, 0);
    glVertexArrayAttribFormat(vao, 1, 3, GL_FLOAT, GL_FALSE, 0);
    glVertexArrayAttribBinding(vao, 0, 0);
    glVertexArrayAttribBinding(vao, 1, 1);
    glEnableVertexArrayAttrib(vao, 0);
    glEnableVertexArrayAttrib(vao, 1);
    glVertexArrayElementBuffer(vao, st->indices.get());
    if (!view.colors.empty()) {
      glCreateBuffers(1, &name);
      st->colors = GlBuffer(name);
      glNamedBufferStorage(name, static_cast<GLsizeiptr>(view.colors.size_bytes()),
                           view.colors.data(), 0);
      // RGBA8 in memory order R, G, B, A (0xAABBGGRR little-endian), normalized to [0, 1].
      glVertexArrayVertexBuffer(vao, 2, st->colors.get(), 0, sizeof(uint32_t));
      glVertexArrayAttribFormat(vao, 2, 4, GL_UNSIGNED_BYTE, GL_TRUE, 0);
      glVertexArrayAttribBinding(vao, 2, 2);
      glEnableVertexArrayAttrib(vao, 2);
      st->has_colors = true;
    }
  }
  if (auto s = checkGl(fmt::format("uploading {} triangles", st->triangle_count)); !s)
    return s.error();
  return std::unique_ptr<PartitionRenderer>(new PartitionRenderer(std::move(st)));
}

namespace {

void appendCluster(std::vector<mesh::TriangleRange>& ranges, const mesh::ClusterRecord& c) {
  if (!ranges.empty() &&
      ranges.back().first_triangle + ranges.back().triangle_count == c.first_triangle) {
    ranges.back().triangle_count += c.triangle_count;
  } else {
    ranges.push_back({c.first_triangle, c.triangle_count});
  }
}

}  // namespace

// Fills st.ranges (pass 1) and st.band_ranges (pass 2) from this renderer's share of the
// clusters (i = deal_rank, deal_rank + deal_count, ...). Pass 1 keeps the clusters that can show
// in the viewport (frustum and normal cone), less those whose box projects entirely into one
// exclusion's stencilled interior (they could only draw masked pixels). Pass 2 keeps the visible
// clusters that reach one of the four strips of a push band around its interior (each strip's
// own sub-frustum), since only those pixels can have stencil 2. Without culling pass 1 draws
// every cluster of the share, and pass 2 still only those reaching a push band: it could draw
// nothing elsewhere, and drawing the whole partition twice would double the unculled frame's
// work.
void PartitionRenderer::State::cullForPasses(const ViewRequest& request,
                                             const glm::dmat4& projection,
                                             const glm::dmat4& clip_from_model, int w, int h,
                                             RenderStats& stats) {
  State& st = *this;
  st.ranges.clear();
  st.band_ranges.clear();
  st.drawn = {};
  auto draws = [&](const mesh::ClusterRecord& c) {
    if (st.drawn.x0 == 0 && st.drawn.y0 == 0 && st.drawn.x1 == w && st.drawn.y1 == h) return;
    st.drawn =
        boundingBox(st.drawn, projectedPixels(clip_from_model, c.bounds_min, c.bounds_max, w, h));
  };
  const size_t first = request.deal_rank, step = request.deal_count, n = st.clusters.size();
  const bool any_push =
      std::any_of(st.exclusions.begin(), st.exclusions.end(),
                  [](const ExclusionPixels& e) { return e.push && !e.band.empty(); });
  const mesh::CullView view = mesh::makeCullView(projection, request.model_view);
  // The cut: pixels of this viewport per unit at unit distance, the near plane in model units.
  const wall::Frustum& f = request.frustum;
  mesh::LodView lod_view;
  lod_view.eye = view.eye;
  lod_view.projection_scale =
      std::max(w * f.near_plane / (f.right - f.left), h * f.near_plane / (f.top - f.bottom));
  const double mv_scale = std::cbrt(std::abs(glm::determinant(glm::dmat3(request.model_view))));
  lod_view.min_distance = f.near_plane / std::max(mv_scale, 1e-300);
  // The interiors in NDC, shrunk by a hundredth of a pixel against rounding.
  std::vector<mesh::NdcRect> inner_ndcs;
  for (const ExclusionPixels& e : st.exclusions) {
    const PixelRect& inner = e.inner;
    if (inner.empty()) continue;
    const double ex = 0.02 / w, ey = 0.02 / h;
    inner_ndcs.push_back({2.0 * inner.x0 / w - 1.0 + ex, 1.0 - 2.0 * inner.y1 / h + ey,
                          2.0 * inner.x1 / w - 1.0 - ex, 1.0 - 2.0 * inner.y0 / h - ey});
  }
  const bool cluster_lod = request.lod == LodMode::kCluster;
  // The triangle budget raises tau to the ladder's rung whose cut the level sample estimates
  // within it; every renderer of the level computes the same rung.
  double tau = request.tau_px;
  if (cluster_lod && request.triangle_budget > 0) {
    const mesh::BudgetCut cut =
        mesh::budgetCut(st.level_sample, st.sample_weight, view, lod_view, clip_from_model,
                        request.cull ? std::span<const mesh::NdcRect>(inner_ndcs)
                                     : std::span<const mesh::NdcRect>(),
                        request.tau_px, request.triangle_budget);
    tau = cut.tau_px;
    stats.estimated_triangles = cut.unbudgeted_triangles;
  }
  stats.tau_px = cluster_lod ? tau : 0.0;
  auto inCut = [&](const mesh::ClusterRecord& c) {
    return cluster_lod ? mesh::lodSelected(c, lod_view, tau) : c.depth == 0;
  };
  if (!request.cull) {
    // No frustum or cone tests, but the LOD cut still holds: it decides what the surface is.
    // The paper's method: the whole viewport is cleared, drawn and read back.
    st.drawn = {0, 0, w, h};
    for (size_t i = first; i < n; i += step) {
      const mesh::ClusterRecord& c = st.clusters[i];
      if (c.triangle_count == 0 || !inCut(c)) continue;
      appendCluster(st.ranges, c);
      ++stats.clusters_drawn;
    }
    if (!any_push) return;
  }

  // Each push band's strips: top, bottom, left, right of its interior (just the band without
  // one). Strips of different exclusions may overlap, and parts of them may be masked by another
  // exclusion's interior: the stencil sorts that out, the strips only bound where stencil 2 is.
  std::vector<PixelRect> strips;
  for (const ExclusionPixels& e : st.exclusions) {
    const PixelRect& band = e.band;
    const PixelRect& inner = e.inner;
    if (!e.push || band.empty()) continue;
    // The interior reaches past the band along open sides (ViewRequest::wall_px): clip it to
    // the band first.
    const PixelRect in{std::max(inner.x0, band.x0), std::max(inner.y0, band.y0),
                       std::min(inner.x1, band.x1), std::min(inner.y1, band.y1)};
    if (in.empty()) {
      strips.push_back(band);
    } else {
      for (const PixelRect& r :
           {PixelRect{band.x0, band.y0, band.x1, in.y0},
            PixelRect{band.x0, in.y1, band.x1, band.y1}, PixelRect{band.x0, in.y0, in.x0, in.y1},
            PixelRect{in.x1, in.y0, band.x1, in.y1}})
        if (!r.empty()) strips.push_back(r);
    }
  }
  std::vector<mesh::CullView> strip_views;
  for (const PixelRect& r : strips) {
    mesh::CullView v = view;
    v.frustum = mesh::frustumPlanes(subRectMatrix(r, w, h) * clip_from_model);
    strip_views.push_back(v);
  }
  for (size_t i = first; i < n; i += step) {
    const mesh::ClusterRecord& c = st.clusters[i];
    if (c.triangle_count == 0 || !inCut(c) || !mesh::clusterVisible(c, view)) continue;
    if (request.cull) {  // without culling pass 1 holds every cluster already
      if (!mesh::clusterMasked(c, clip_from_model, inner_ndcs)) {
        appendCluster(st.ranges, c);
        draws(c);
        ++stats.clusters_drawn;
      }
    }
    for (const mesh::CullView& sv : strip_views) {
      if (mesh::clusterVisible(c, sv)) {
        appendCluster(st.band_ranges, c);
        draws(c);
        break;
      }
    }
  }
}

core::Result<RenderStats> PartitionRenderer::render(const ViewRequest& request,
                                                    pixels::ViewportImage& out) {
  State& st = *state_;
  const int w = request.width, h = request.height;
  GLint max_rb = 0;
  glGetIntegerv(GL_MAX_RENDERBUFFER_SIZE, &max_rb);
  if (w < 1 || h < 1 || w > pixels::kMaxViewportSize || h > pixels::kMaxViewportSize ||
      w > max_rb || h > max_rb)
    return Error(fmt::format("viewport {}x{} outside 1..{}", w, h,
                             std::min<int>(pixels::kMaxViewportSize, max_rb)));
  const pixels::ViewportPlacement& place = request.placement;
  if (place.scale < 1 || place.scale > static_cast<int>(pixels::kMaxScale))
    return Error(fmt::format("scale {} outside 1..{}", place.scale, pixels::kMaxScale));
  if (std::abs(place.x) > pixels::kMaxViewportOffset ||
      std::abs(place.y) > pixels::kMaxViewportOffset)
    return Error(fmt::format("viewport origin ({}, {}) too far out", place.x, place.y));
  const wall::Frustum& f = request.frustum;
  if (!(f.left < f.right) || !(f.bottom < f.top) || !(0 < f.near_plane) ||
      !(f.near_plane < f.far_plane) || !std::isfinite(f.far_plane) || !std::isfinite(f.left) ||
      !std::isfinite(f.right) || !std::isfinite(f.bottom) || !std::isfinite(f.top))
    return Error(fmt::format("not a perspective frustum: l={} r={} b={} t={} n={} f={}", f.left,
                             f.right, f.bottom, f.top, f.near_plane, f.far_plane));
  if (!finite(request.model_view) || std::abs(glm::determinant(request.model_view)) < 1e-300)
    return Error("model-view matrix is not finite or not invertible");
  if (request.higher_scale < 1 || request.border_band_px < 0 || request.own_border_band_px < 0)
    return Error(
        fmt::format("bad seam parameters: higher_scale {}, border_band_px {}, "
                    "own_border_band_px {}",
                    request.higher_scale, request.border_band_px, request.own_border_band_px));
  for (size_t i = 0; i < request.exclusions.size(); ++i) {
    const StencilExclusion& e = request.exclusions[i];
    if (e.scale < 1 || e.band_px < 0)
      return Error(fmt::format("bad exclusion {}: scale {}, band_px {} (scale >= 1, band_px >= 0)",
                               i, e.scale, e.band_px));
  }
  if (request.deal_count == 0)
    return Error("deal_count 0: a share is dealt to at least 1 renderer");
  if (request.deal_rank >= request.deal_count)
    return Error(fmt::format("deal_rank {} is not below deal_count {}", request.deal_rank,
                             request.deal_count));

  // Drawing on the whole plane (ViewRequest::plane_frustum): the plane's projection and the
  // viewport (0, 0, W, H) on a W x H framebuffer of which only the image's w x h pixels are
  // cleared, drawn (scissored) and read. The window coordinates, and so every value the
  // rasterizer interpolates, are then bit-identical to a whole-wall render's: an offset viewport
  // on a w x h framebuffer gives the same clip coordinates but window coordinates shifted by
  // (x, y) in float, and llvmpipe's attribute set-up (plane equations at the framebuffer's
  // origin) then rounds differently, one unit of colour in about 1 of 1,000 pixels. Linux
  // commits only the pages touched, so the large framebuffer costs about the image's memory.
  bool draw_on_plane = false;
  if (request.plane_width > 0 && request.plane_height > 0 && place.scale == 1) {
    const wall::Frustum& pf = request.plane_frustum;
    if (!(pf.left < pf.right) || !(pf.bottom < pf.top) || !(0 < pf.near_plane) ||
        !(pf.near_plane < pf.far_plane) || !std::isfinite(pf.far_plane) ||
        !std::isfinite(pf.left) || !std::isfinite(pf.right) || !std::isfinite(pf.bottom) ||
        !std::isfinite(pf.top))
      return Error(
          fmt::format("plane frustum is not a perspective frustum: l={} r={} b={} t={} "
                      "n={} f={}",
                      pf.left, pf.right, pf.bottom, pf.top, pf.near_plane, pf.far_plane));
    GLint max_rb_plane = 0;
    glGetIntegerv(GL_MAX_RENDERBUFFER_SIZE, &max_rb_plane);
    GLint max_dims[2] = {0, 0};
    glGetIntegerv(GL_MAX_VIEWPORT_DIMS, max_dims);
    const bool inside = place.x >= 0 && place.y >= 0 && place.x + w <= request.plane_width &&
                        place.y + h <= request.plane_height;
    draw_on_plane = inside && request.plane_width <= max_dims[0] &&
                    request.plane_height <= max_dims[1] && request.plane_width <= max_rb_plane &&
                    request.plane_height <= max_rb_plane &&
                    request.plane_width <= pixels::kMaxViewportSize &&
                    request.plane_height <= pixels::kMaxViewportSize;
    if (!draw_on_plane && !st.plane_fallback_logged) {
      st.plane_fallback_logged = true;
      MW_INFO(
          "plane {}x{} exceeds GL_MAX_VIEWPORT_DIMS {}x{} or GL_MAX_RENDERBUFFER_SIZE {}, or "
          "the viewport {}x{} at ({}, {}) leaves it: drawing with the sub-frustum, so level 0 "
          "may differ from a whole-wall render in the last bit of a few pixels",
          request.plane_width, request.plane_height, max_dims[0], max_dims[1], max_rb_plane, w, h,
          place.x, place.y);
    }
  }
  const int fb_w = draw_on_plane ? request.plane_width : w;
  const int fb_h = draw_on_plane ? request.plane_height : h;
  const GlOrigin origin =
      draw_on_plane ? GlOrigin{place.x, request.plane_height - place.y - h} : GlOrigin{};

  const auto start = std::chrono::steady_clock::now();
  // Matrices in double, uploaded as float: every renderer computes the same values. Culling
  // always uses the viewport's sub-frustum (the pixels it covers are the same).
  const glm::dmat4 projection = f.projection();
  const glm::dmat4 clip_from_model = projection * request.model_view;

  // The exclusions' bands (stencil 2 where pushed) and interiors (stencil 1, masked), in image
  // pixels: the finer level's (higher_level_px) first, then request.exclusions. push_box bounds
  // every pushed band: pass 2's scissor.
  st.exclusions.clear();
  if (!request.higher_level_px.empty())
    st.exclusions.push_back(exclusionPixels(
        {request.higher_level_px, request.higher_scale, request.border_band_px, true}, place, w, h,
        request.wall_px));
  for (const StencilExclusion& e : request.exclusions)
    if (!e.rect.empty()) st.exclusions.push_back(exclusionPixels(e, place, w, h, request.wall_px));
  PixelRect push_box;
  for (const ExclusionPixels& e : st.exclusions)
    if (e.push) push_box = boundingBox(push_box, e.band);

  RenderStats stats;
  // This renderer's share: clusters deal_rank, deal_rank + deal_count, ...
  stats.clusters_total =
      st.clusters.size() > request.deal_rank
          ? (st.clusters.size() - request.deal_rank + request.deal_count - 1) / request.deal_count
          : 0;
  if (st.indices.get() != 0) st.cullForPasses(request, projection, clip_from_model, w, h, stats);
  if ((st.ranges.empty() && st.band_ranges.empty()) || st.drawn.empty()) {
    // Nothing can reach a pixel: the image is all vacant whatever the stencil holds, so GL is
    // left alone (no clear, no draw, no readback). A renderer whose share of the model lies
    // outside its viewport -- most of level 0's, wherever the viewer looks -- then costs next
    // to nothing.
    out.resize(w, h);
    out.clear();
    stats.render_ms = msSince(start);
    return stats;
  }
  if (auto s = st.ensureFramebuffer(fb_w, fb_h, w, h); !s) return s.error();

  const glm::dmat4 draw_clip_from_model =
      draw_on_plane ? request.plane_frustum.projection() * request.model_view : clip_from_model;
  const glm::mat4 clip_f(draw_clip_from_model);
  const glm::mat4 eye_f(request.model_view);
  const glm::mat3 normal_f(glm::transpose(glm::inverse(glm::dmat3(request.model_view))));
  float colour[3] = {kBoneColour[0], kBoneColour[1], kBoneColour[2]};
  // kShaded with vertex colours: the lighting times the vertex colour (base 1, 1, 1) instead of
  // bone white; kByRenderer ignores the vertex colours.
  const bool vertex_colours = st.has_colors && request.colour == ColourMode::kShaded;
  if (vertex_colours) colour[0] = colour[1] = colour[2] = 1.0f;
  if (request.colour == ColourMode::kByRenderer) {
    const uint32_t c = rendererColour(request.renderer_id);
    for (int i = 0; i < 3; ++i) colour[i] = static_cast<float>((c >> (8 * i)) & 0xFF) / 255.0f;
  }
  for (auto [program, u] : {std::pair{st.mesh_program.get(), st.mesh_u},
                            std::pair{st.pushed_program.get(), st.pushed_u}}) {
    glProgramUniformMatrix4fv(program, u.clip_from_model, 1, GL_FALSE, glm::value_ptr(clip_f));
    glProgramUniformMatrix4fv(program, u.eye_from_model, 1, GL_FALSE, glm::value_ptr(eye_f));
    glProgramUniformMatrix3fv(program, u.eye_normal_from_model, 1, GL_FALSE,
                              glm::value_ptr(normal_f));
    glProgramUniform3fv(program, u.base_colour, 1, colour);
    glProgramUniform1i(program, u.use_vertex_colour, vertex_colours ? 1 : 0);
  }
  glProgramUniform1f(st.pushed_program.get(), st.pushed_u.near_plane,
                     static_cast<float>(f.near_plane));
  glProgramUniform1f(st.pushed_program.get(), st.pushed_u.far_plane,
                     static_cast<float>(f.far_plane));
  glProgramUniform1f(st.pushed_program.get(), st.pushed_u.push, static_cast<float>(kBandDepthPush));

  glBindFramebuffer(GL_FRAMEBUFFER, st.fbo.get());
  glViewport(0, 0, fb_w, fb_h);
  // Only the pixels the clusters can cover are cleared and read back (the image's drawn box):
  // the rest of the image stays vacant. A share that covers a corner of the viewport costs
  // that corner, not the viewport.
  const PixelRect& box = st.drawn;
  const int box_w = box.x1 - box.x0, box_h = box.y1 - box.y0;
  const int box_gl_x = origin.x + box.x0, box_gl_y = origin.y + h - box.y1;
  glEnable(GL_SCISSOR_TEST);
  glScissor(box_gl_x, box_gl_y, box_w, box_h);
  glDisable(GL_BLEND);
  glColorMask(GL_TRUE, GL_TRUE, GL_TRUE, GL_TRUE);
  glDepthMask(GL_TRUE);
  glStencilMask(0xFF);
  glClearColor(0, 0, 0, 0);
  glClearDepth(1.0);
  glClearStencil(0);
  glClear(GL_COLOR_BUFFER_BIT | GL_DEPTH_BUFFER_BIT | GL_STENCIL_BUFFER_BIT);
  glDisable(GL_SCISSOR_TEST);

  // Stencil: every exclusion's pushed band, then every interior (masked, so that an interior
  // wins over any band), by scissored clears; then the holes of this level's own checkerboard
  // band, by a pass over the band. A band that is not pushed stays 0: drawn normally.
  if (!st.exclusions.empty()) {
    glEnable(GL_SCISSOR_TEST);
    for (const ExclusionPixels& e : st.exclusions) {
      if (!e.push || e.band.empty()) continue;
      scissorTo(e.band, h, origin);
      glClearStencil(kStencilPushed);
      glClear(GL_STENCIL_BUFFER_BIT);
    }
    for (const ExclusionPixels& e : st.exclusions) {
      if (e.inner.empty()) continue;
      scissorTo(e.inner, h, origin);
      glClearStencil(kStencilMasked);
      glClear(GL_STENCIL_BUFFER_BIT);
    }
    glDisable(GL_SCISSOR_TEST);
  }
  if (request.own_border_band_px > 0) {
    const int n = request.own_border_band_px;
    // No band along the open sides of this image's footprint: the inside reaches the image's
    // edge there. GL rows count from the bottom: the image's top is the inside's y1.
    const OpenSides open =
        openSides(wall::Rect{place.x, place.y, w * place.scale, h * place.scale}, request.wall_px);
    glUseProgram(st.checker_program.get());
    // The shader sees framebuffer pixels: shift the band's inside by the origin, count rows
    // from the image's top, and fold the origin's column into the parity.
    const int in_x0 = origin.x + (open.left ? 0 : n), in_y0 = origin.y + (open.bottom ? 0 : n);
    const int in_x1 = origin.x + w - (open.right ? 0 : n),
              in_y1 = origin.y + h - (open.top ? 0 : n);
    glProgramUniform4i(st.checker_program.get(), st.checker_inner, in_x0, in_y0, in_x1, in_y1);
    glProgramUniform1i(st.checker_program.get(), st.checker_height, origin.y + h);
    const int parity =
        (floorDiv(place.x, place.scale) + floorDiv(place.y, place.scale) + origin.x) & 1;  // 0 or 1
    glProgramUniform1i(st.checker_program.get(), st.checker_parity, parity);
    glColorMask(GL_FALSE, GL_FALSE, GL_FALSE, GL_FALSE);
    glDepthMask(GL_FALSE);
    glDisable(GL_DEPTH_TEST);
    glDisable(GL_CULL_FACE);
    glEnable(GL_STENCIL_TEST);
    glStencilFunc(GL_ALWAYS, kStencilMasked, 0xFF);
    glStencilOp(GL_KEEP, GL_KEEP, GL_REPLACE);
    glBindVertexArray(st.empty_vao.get());
    glEnable(GL_SCISSOR_TEST);
    // The shader discards the inside: only the band's four strips (GL x, y, width, height) are
    // rasterized, not the whole image.
    const int strips[4][4] = {{origin.x, origin.y, w, in_y0 - origin.y},
                              {origin.x, in_y1, w, origin.y + h - in_y1},
                              {origin.x, in_y0, in_x0 - origin.x, in_y1 - in_y0},
                              {in_x1, in_y0, origin.x + w - in_x1, in_y1 - in_y0}};
    if (in_x0 >= in_x1 || in_y0 >= in_y1) {  // the band fills the image
      glScissor(origin.x, origin.y, w, h);
      glDrawArrays(GL_TRIANGLES, 0, 3);
    } else {
      for (const auto& r : strips) {
        if (r[2] <= 0 || r[3] <= 0) continue;
        glScissor(r[0], r[1], r[2], r[3]);
        glDrawArrays(GL_TRIANGLES, 0, 3);
      }
    }
    glDisable(GL_SCISSOR_TEST);
    glColorMask(GL_TRUE, GL_TRUE, GL_TRUE, GL_TRUE);
    glDepthMask(GL_TRUE);
  }

  // The geometry: stencil 0 with the plain program, then stencil 2 (the pushed bands) with the
  // pushed-back one, culled to the bands' strips and scissored to their bounding box.
  glEnable(GL_DEPTH_TEST);
  glDepthFunc(GL_LESS);
  glEnable(GL_CULL_FACE);
  glCullFace(GL_BACK);
  // Triangles wind counter-clockwise seen from outside (marching cubes, meshoptimizer's cones).
  // A model-view with a reflection flips the winding on screen but not which side faces the eye.
  glFrontFace(glm::determinant(glm::dmat3(request.model_view)) < 0 ? GL_CW : GL_CCW);
  glEnable(GL_STENCIL_TEST);
  glStencilOp(GL_KEEP, GL_KEEP, GL_KEEP);
  glBindVertexArray(st.vao.get());
  if (draw_on_plane) {
    // Only the image's pixels of the plane are drawn.
    glEnable(GL_SCISSOR_TEST);
    glScissor(origin.x, origin.y, w, h);
  }
  if (st.indices.get() != 0) {
    glUseProgram(st.mesh_program.get());
    glStencilFunc(GL_EQUAL, 0, 0xFF);
    stats.partition_triangles = st.draw(st.ranges);
    if (!st.band_ranges.empty()) {
      glUseProgram(st.pushed_program.get());
      glStencilFunc(GL_EQUAL, kStencilPushed, 0xFF);
      glEnable(GL_SCISSOR_TEST);
      scissorTo(push_box, h, origin);
      stats.band_triangles = st.draw(st.band_ranges);
      glDisable(GL_SCISSOR_TEST);
    }
  }
  glDisable(GL_SCISSOR_TEST);
  glDisable(GL_STENCIL_TEST);
  glBindVertexArray(0);
  glUseProgram(0);
  glFinish();
  stats.triangles_drawn = stats.partition_triangles + stats.band_triangles;
  if (auto s = checkGl("drawing"); !s) return s.error();
  stats.render_ms = msSince(start);

  // Readback: colour and depth-stencil into their pixel pack buffers, then both mapped and
  // flipped (GL's row 0 is the bottom, the image's the top); depth is the top 24 bits of
  // GL_UNSIGNED_INT_24_8. Stencilled pixels were never drawn, so their depth is the cleared far
  // value and they read as vacant.
  const auto readback_start = std::chrono::steady_clock::now();
  glPixelStorei(GL_PACK_ALIGNMENT, 4);
  glPixelStorei(GL_PACK_ROW_LENGTH, 0);
  glNamedFramebufferReadBuffer(st.fbo.get(), GL_COLOR_ATTACHMENT0);
  glBindBuffer(GL_PIXEL_PACK_BUFFER, st.colour_pbo.get());
  glReadPixels(box_gl_x, box_gl_y, box_w, box_h, GL_RGBA, GL_UNSIGNED_BYTE, nullptr);
  glBindBuffer(GL_PIXEL_PACK_BUFFER, st.depth_pbo.get());
  glReadPixels(box_gl_x, box_gl_y, box_w, box_h, GL_DEPTH_STENCIL, GL_UNSIGNED_INT_24_8, nullptr);
  glBindBuffer(GL_PIXEL_PACK_BUFFER, 0);
  glBindFramebuffer(GL_FRAMEBUFFER, 0);
  const auto bytes = static_cast<GLsizeiptr>(box_w) * box_h * 4;
  const auto* rgba = static_cast<const uint32_t*>(
      glMapNamedBufferRange(st.colour_pbo.get(), 0, bytes, GL_MAP_READ_BIT));
  const auto* depth = static_cast<const uint32_t*>(
      glMapNamedBufferRange(st.depth_pbo.get(), 0, bytes, GL_MAP_READ_BIT));
  if (rgba == nullptr || depth == nullptr) {
    if (rgba) glUnmapNamedBuffer(st.colour_pbo.get());
    if (depth) glUnmapNamedBuffer(st.depth_pbo.get());
    auto s = checkGl("mapping the readback");
    return Error(s ? "mapping the readback failed" : s.error().message());
  }
  out.resize(w, h);
  out.clear();  // the last frame's drawn box only
  const pixels::ViewportImage::Arrays arrays = out.drawInto({box.x0, box.y0, box.x1, box.y1});
  const auto row_pixels = static_cast<size_t>(box_w);
  for (int y = box.y0; y < box.y1; ++y) {
    // The read block's rows are bottom-up: its row 0 is image row box.y1 - 1.
    const size_t src = static_cast<size_t>(box.y1 - 1 - y) * row_pixels;
    const size_t dst =
        static_cast<size_t>(y) * static_cast<size_t>(w) + static_cast<size_t>(box.x0);
    std::memcpy(arrays.rgba.data() + dst, rgba + src, row_pixels * 4);
    uint32_t* out_depth = arrays.depth.data() + dst;
    const uint32_t* in_depth = depth + src;
    for (size_t x = 0; x < row_pixels; ++x) out_depth[x] = in_depth[x] >> 8;
  }
  glUnmapNamedBuffer(st.colour_pbo.get());
  glUnmapNamedBuffer(st.depth_pbo.get());
  if (auto s = checkGl("reading back"); !s) return s.error();
  stats.readback_ms = msSince(readback_start);
  return stats;
}

core::Result<RenderStats> renderPartitionFile(const std::string& partition_path,
                                              const ViewRequest& request,
                                              pixels::ViewportImage& out,
                                              const PartitionExpectation& expected,
                                              const ContextOptions& context_options) {
  auto file = mesh::PartitionFile::open(partition_path);
  if (!file) return file.error();
  if (auto s = checkPartition(file->view().info, expected); !s)
    return s.error().context(partition_path);
  auto context = GlContext::create(context_options);
  if (!context) return context.error();
  auto renderer = PartitionRenderer::create(**context, *file, expected);
  if (!renderer) return renderer.error().context(partition_path);
  pixels::ViewportImage image;
  auto stats = (*renderer)->render(request, image);
  if (!stats) return stats.error().context(partition_path);
  out = std::move(image);
  return stats;
}

}  // namespace metawall::render

// Headlight shading: a light at the eye, Lambert on the interpolated normal plus ambient, both
// faces lit alike. With METAWALL_PUSH_BACK (the seam band of a coarser level, see
// libs/render/partition_renderer.h) the fragment's eye distance d is pushed back to
// d * (1 + push) and re-projected with the frustum's near and far planes, so every renderer of a
// level pushes the same surface to the same depth.
in vec3 eye_position;
in vec3 eye_normal;
in vec3 vertex_colour;

uniform vec3 base_colour;
// Nonzero: the surface colour is base_colour times the vertex colour (a partition with colours,
// shaded); zero: base_colour alone, bit for bit what it was before vertex colours.
uniform int use_vertex_colour;

#ifdef METAWALL_PUSH_BACK
uniform float near_plane;
uniform float far_plane;
uniform float push;
// Largest window depth that still reads back below 0xFFFFFF (vacant).
const float kLastDepth = 16777214.0 / 16777215.0;
#endif

layout(location = 0) out vec4 colour;

void main() {
  vec3 n = normalize(eye_normal);
  vec3 to_eye = normalize(-eye_position);
  float diffuse = abs(dot(n, to_eye));
  vec3 surface = use_vertex_colour != 0 ? base_colour * vertex_colour : base_colour;
  colour = vec4(surface * (0.2 + 0.8 * diffuse), 1.0);
#ifdef METAWALL_PUSH_BACK
  // glFrustum's depth: z_ndc = (f + n) / (f - n) - 2 f n / ((f - n) d), window z = (z_ndc + 1) / 2.
  float n_ = near_plane, f_ = far_plane;
  float z_ndc = 2.0 * gl_FragCoord.z - 1.0;
  float d = 2.0 * f_ * n_ / ((f_ + n_) - z_ndc * (f_ - n_));
  float pushed = min(d * (1.0 + push), f_);
  float pushed_ndc = (f_ + n_) / (f_ - n_) - 2.0 * f_ * n_ / ((f_ - n_) * pushed);
  gl_FragDepth = clamp(0.5 * pushed_ndc + 0.5, gl_FragCoord.z, kLastDepth);
#endif
}

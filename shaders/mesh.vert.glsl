// Partition geometry: positions and per-vertex normals in model units, and the optional vertex
// colours (RGBA8, normalized; the attribute is disabled for a partition without colours). The
// eye-space position and normal go to the fragment stage for the headlight.
layout(location = 0) in vec3 position;
layout(location = 1) in vec3 normal;
layout(location = 2) in vec4 colour_in;

uniform mat4 clip_from_model;
uniform mat4 eye_from_model;
uniform mat3 eye_normal_from_model;  // inverse transpose of eye_from_model's 3x3

out vec3 eye_position;
out vec3 eye_normal;
out vec3 vertex_colour;

void main() {
  eye_position = (eye_from_model * vec4(position, 1.0)).xyz;
  eye_normal = eye_normal_from_model * normal;
  vertex_colour = colour_in.rgb;
  gl_Position = clip_from_model * vec4(position, 1.0);
}

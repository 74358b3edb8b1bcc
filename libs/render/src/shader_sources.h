// The GLSL sources of shaders/, embedded at build time (embed_shaders.cmake), so a renderer needs
// no files beside its binary. Each text has no #version line: the loader prepends
// "#version 450 core" and the program's defines.
#pragma once

#include <span>
#include <string_view>

namespace metawall::render {

struct ShaderSource {
  std::string_view name;  // "<program>.<stage>", e.g. "mesh.vert"
  std::string_view text;
};

// Every shader, sorted by name.
extern const std::span<const ShaderSource> kShaderSources;

// The shader called `name`, or an empty view when there is none.
inline std::string_view shaderSource(std::string_view name) {
  for (const ShaderSource& s : kShaderSources)
    if (s.name == name) return s.text;
  return {};
}

}  // namespace metawall::render

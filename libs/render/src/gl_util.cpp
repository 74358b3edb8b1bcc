#include "gl_util.h"

#include <vector>

#include <fmt/format.h>

#include "shader_sources.h"

namespace metawall::render {

std::string glErrorName(GLenum error) {
  switch (error) {
    case GL_NO_ERROR:
      return "GL_NO_ERROR";
    case GL_INVALID_ENUM:
      return "GL_INVALID_ENUM";
    case GL_INVALID_VALUE:
      return "GL_INVALID_VALUE";
    case GL_INVALID_OPERATION:
      return "GL_INVALID_OPERATION";
    case GL_INVALID_FRAMEBUFFER_OPERATION:
      return "GL_INVALID_FRAMEBUFFER_OPERATION";
    case GL_OUT_OF_MEMORY:
      return "GL_OUT_OF_MEMORY";
    default:
      return fmt::format("GL error 0x{:x}", error);
  }
}

core::Status checkGl(std::string_view what) {
  GLenum first = glGetError();
  if (first == GL_NO_ERROR) return {};
  // Drain the queue so the next check reports only its own errors.
  for (int i = 0; i < 16 && glGetError() != GL_NO_ERROR; ++i) {
  }
  return core::Error(fmt::format("{}: {}", what, glErrorName(first)));
}

void deleteBuffer(GLuint name) {
  glDeleteBuffers(1, &name);
}
void deleteVertexArray(GLuint name) {
  glDeleteVertexArrays(1, &name);
}
void deleteFramebuffer(GLuint name) {
  glDeleteFramebuffers(1, &name);
}
void deleteRenderbuffer(GLuint name) {
  glDeleteRenderbuffers(1, &name);
}
void deleteProgram(GLuint name) {
  glDeleteProgram(name);
}

namespace {

core::Result<GLuint> compileShader(GLenum stage, const std::string& name,
                                   std::string_view defines) {
  const std::string_view body = shaderSource(name);
  if (body.empty()) return core::Error(fmt::format("no embedded shader '{}'", name));
  const std::string text = fmt::format("#version 450 core\n{}#line 1\n{}", defines, body);
  GLuint shader = glCreateShader(stage);
  const char* source = text.c_str();
  glShaderSource(shader, 1, &source, nullptr);
  glCompileShader(shader);
  GLint ok = GL_FALSE;
  glGetShaderiv(shader, GL_COMPILE_STATUS, &ok);
  if (ok != GL_TRUE) {
    GLint length = 0;
    glGetShaderiv(shader, GL_INFO_LOG_LENGTH, &length);
    std::vector<char> log(static_cast<size_t>(std::max(length, 1)));
    glGetShaderInfoLog(shader, static_cast<GLsizei>(log.size()), nullptr, log.data());
    glDeleteShader(shader);
    return core::Error(fmt::format("shader {} does not compile: {}", name, log.data()));
  }
  return shader;
}

}  // namespace

core::Result<GlProgram> buildProgram(std::string_view program, std::string_view defines) {
  auto vert = compileShader(GL_VERTEX_SHADER, std::string(program) + ".vert", defines);
  if (!vert) return vert.error();
  auto frag = compileShader(GL_FRAGMENT_SHADER, std::string(program) + ".frag", defines);
  if (!frag) {
    glDeleteShader(*vert);
    return frag.error();
  }
  GlProgram result(glCreateProgram());
  glAttachShader(result.get(), *vert);
  glAttachShader(result.get(), *frag);
  glLinkProgram(result.get());
  glDetachShader(result.get(), *vert);
  glDetachShader(result.get(), *frag);
  glDeleteShader(*vert);
  glDeleteShader(*frag);
  GLint ok = GL_FALSE;
  glGetProgramiv(result.get(), GL_LINK_STATUS, &ok);
  if (ok != GL_TRUE) {
    GLint length = 0;
    glGetProgramiv(result.get(), GL_INFO_LOG_LENGTH, &length);
    std::vector<char> log(static_cast<size_t>(std::max(length, 1)));
    glGetProgramInfoLog(result.get(), static_cast<GLsizei>(log.size()), nullptr, log.data());
    return core::Error(fmt::format("program {} does not link: {}", program, log.data()));
  }
  if (auto s = checkGl(fmt::format("building program {}", program)); !s) return s.error();
  return result;
}

}  // namespace metawall::render

// Small RAII and error helpers around OpenGL objects; GL functions through GLVND's libOpenGL
// (see gl_context.h). Every function needs a current context.
#pragma once

#define GL_GLEXT_PROTOTYPES 1
#include <GL/glcorearb.h>

#include <string>
#include <string_view>
#include <utility>

#include "metawall/core/result.h"

namespace metawall::render {

// "GL_INVALID_OPERATION" and friends.
std::string glErrorName(GLenum error);

// Ok when glGetError() reports nothing (all pending errors are drained); otherwise an error
// "<what>: GL_OUT_OF_MEMORY".
core::Status checkGl(std::string_view what);

// A GL object name with its delete function; move-only.
template <void (*Delete)(GLuint)>
class GlName {
 public:
  GlName() = default;
  explicit GlName(GLuint name) : name_(name) {}
  GlName(GlName&& other) noexcept : name_(std::exchange(other.name_, 0)) {}
  GlName& operator=(GlName&& other) noexcept {
    if (this != &other) {
      reset();
      name_ = std::exchange(other.name_, 0);
    }
    return *this;
  }
  ~GlName() { reset(); }
  GLuint get() const { return name_; }
  void reset() {
    if (name_ != 0) Delete(name_);
    name_ = 0;
  }

 private:
  GLuint name_ = 0;
};

void deleteBuffer(GLuint name);
void deleteVertexArray(GLuint name);
void deleteFramebuffer(GLuint name);
void deleteRenderbuffer(GLuint name);
void deleteProgram(GLuint name);

using GlBuffer = GlName<deleteBuffer>;
using GlVertexArray = GlName<deleteVertexArray>;
using GlFramebuffer = GlName<deleteFramebuffer>;
using GlRenderbuffer = GlName<deleteRenderbuffer>;
using GlProgram = GlName<deleteProgram>;

// Compiles and links the embedded shaders "<program>.vert" and "<program>.frag" with
// "#version 450 core" and `defines` (lines like "#define X 1\n") prepended. Errors carry the
// shader's name and the driver's info log.
core::Result<GlProgram> buildProgram(std::string_view program, std::string_view defines);

}  // namespace metawall::render

// A headless OpenGL 4.5 core context through EGL (docs/ARCHITECTURE.md data flow step 5):
// no window, no display server. Rendering goes into framebuffer objects the renderer owns.
//
// Which EGL platform:
//  - "auto": the first EGL device (EGL_EXT_device_enumeration + EGL_EXT_platform_device) that is
//    not a software renderer (a device without EGL_MESA_device_software, e.g. the vendor's GPU on
//    a wall node); when there is none, or no OpenGL 4.5 core context can be made on it, Mesa's
//    surfaceless platform (EGL_MESA_platform_surfaceless), which is llvmpipe on a machine without
//    a GPU (CI, this development machine).
//  - "surfaceless": Mesa's surfaceless platform only.
//  - "gpu": like "auto" but never Mesa's software renderer: the first EGL device that is not
//    software and gives an OpenGL 4.5 core context whose GL_RENDERER is not llvmpipe/softpipe;
//    an Error when there is none, so that a wall node never draws on the CPU without saying so.
//  - "device:N": EGL device N of eglQueryDevicesEXT, and nothing else.
//
// GL functions: called directly through GLVND's libOpenGL (linked as OpenGL::OpenGL, declared with
// GL_GLEXT_PROTOTYPES from <GL/glcorearb.h>); GLVND dispatches each call to the vendor library of
// the current context, so no loader or eglGetProcAddress table is needed for core 4.5 functions.
// Only the EGL extension functions (device enumeration) go through eglGetProcAddress.
//
// Threads: the context is made current on the thread that creates it and every GL call of the
// renderers using it must come from that thread (makeCurrent() moves it to another thread).
#pragma once

#include <filesystem>
#include <memory>
#include <string>
#include <vector>

#include "metawall/core/result.h"

namespace metawall::render {

struct ContextOptions {
  // "auto", "gpu", "surfaceless" or "device:N" (see above).
  std::string device = "auto";
};

// What the context runs on, for the start-up log and for telling a GPU from llvmpipe.
struct ContextInfo {
  std::string egl_vendor;   // EGL_VENDOR of the display, e.g. "Mesa Project" or "NVIDIA"
  std::string gl_renderer;  // GL_RENDERER, e.g. "llvmpipe (LLVM 15.0.6, 256 bits)"
  std::string gl_version;   // GL_VERSION, e.g. "4.5 (Core Profile) Mesa 22.3.6"
  // The EGL device's DRM node (EGL_EXT_device_query + EGL_EXT_device_drm:
  // EGL_DRM_DEVICE_FILE_EXT), e.g. "/dev/dri/card0"; empty when the device has none (llvmpipe)
  // or the driver does not say.
  std::string drm_node;
  // Mesa's software renderer: GL_RENDERER names llvmpipe or softpipe, or the EGL device has
  // EGL_MESA_device_software. A device without a DRM node is not taken for software by itself:
  // NVIDIA's EGL device has none unless nvidia-drm is loaded.
  bool software = false;
};

// The GPU device nodes under `dev`: dri/renderD* and nvidia* (nvidiactl, nvidia0, ...), sorted;
// what tells a machine that should not be drawing on llvmpipe.
std::vector<std::string> gpuDeviceNodes(const std::filesystem::path& dev = "/dev");

class GlContext {
 public:
  // Opens an EGL display for `options.device`, creates an OpenGL 4.5 core profile context
  // (EGL_KHR_create_context) without a surface (EGL_KHR_surfaceless_context) and makes it
  // current on the calling thread. Errors say which step failed and with which EGL error, e.g.
  // "EGL device 3 does not exist (2 devices)" or "eglCreateContext (OpenGL 4.5 core) failed:
  // EGL_BAD_MATCH"; with "auto" the error lists what was tried.
  static core::Result<std::unique_ptr<GlContext>> create(const ContextOptions& options);

  GlContext(const GlContext&) = delete;
  GlContext& operator=(const GlContext&) = delete;
  // Destroys the context (and, for the last context on its display, terminates the display).
  // Objects made in it (renderers) must be destroyed first. When it is current, the context that
  // was current on this thread before create() (if any) is made current again, so a short-lived
  // context (renderPartitionFile) leaves the caller's context as it was.
  ~GlContext();

  // GL_RENDERER / GL_VERSION and the EGL platform, for logs:
  // "llvmpipe (LLVM 15.0.6, 256 bits) / 4.5 (Core Profile) Mesa 22.3.6 via EGL surfaceless".
  std::string description() const;
  // "surfaceless" or "device:N": what "auto" chose.
  const std::string& platform() const { return platform_; }
  const ContextInfo& info() const { return info_; }
  // One line for the start-up log: "EGL vendor 'Mesa Project', GL_RENDERER 'llvmpipe (...)',
  // GL_VERSION '4.5 (Core Profile) Mesa 22.3.6', EGL surfaceless, DRM node none (software)".
  std::string summary() const;

  // Makes the context current on the calling thread (it must not be current on another one).
  core::Status makeCurrent();

 private:
  GlContext() = default;

  void* display_ = nullptr;  // EGLDisplay
  void* context_ = nullptr;  // EGLContext
  // What was current on the creating thread before create(): EGLDisplay, EGLContext, surfaces.
  void* previous_display_ = nullptr;
  void* previous_context_ = nullptr;
  void* previous_draw_ = nullptr;
  void* previous_read_ = nullptr;
  std::string platform_;
  std::string description_;
  ContextInfo info_;
};

}  // namespace metawall::render

#include "metawall/render/gl_context.h"

#include <map>
#include <mutex>
#include <vector>

#include <EGL/egl.h>
#include <EGL/eglext.h>
#define GL_GLEXT_PROTOTYPES 1
#include <GL/glcorearb.h>
#include <fmt/format.h>

#include "metawall/core/text.h"

namespace metawall::render {
namespace {

using core::Error;

std::string eglErrorName(EGLint error) {
  switch (error) {
    case EGL_SUCCESS:
      return "EGL_SUCCESS";
    case EGL_NOT_INITIALIZED:
      return "EGL_NOT_INITIALIZED";
    case EGL_BAD_ACCESS:
      return "EGL_BAD_ACCESS";
    case EGL_BAD_ALLOC:
      return "EGL_BAD_ALLOC";
    case EGL_BAD_ATTRIBUTE:
      return "EGL_BAD_ATTRIBUTE";
    case EGL_BAD_CONFIG:
      return "EGL_BAD_CONFIG";
    case EGL_BAD_CONTEXT:
      return "EGL_BAD_CONTEXT";
    case EGL_BAD_CURRENT_SURFACE:
      return "EGL_BAD_CURRENT_SURFACE";
    case EGL_BAD_DISPLAY:
      return "EGL_BAD_DISPLAY";
    case EGL_BAD_MATCH:
      return "EGL_BAD_MATCH";
    case EGL_BAD_NATIVE_PIXMAP:
      return "EGL_BAD_NATIVE_PIXMAP";
    case EGL_BAD_NATIVE_WINDOW:
      return "EGL_BAD_NATIVE_WINDOW";
    case EGL_BAD_PARAMETER:
      return "EGL_BAD_PARAMETER";
    case EGL_BAD_SURFACE:
      return "EGL_BAD_SURFACE";
    case EGL_CONTEXT_LOST:
      return "EGL_CONTEXT_LOST";
    default:
      return fmt::format("EGL error 0x{:x}", error);
  }
}

Error eglFailure(std::string_view what) {
  return Error(fmt::format("{} failed: {}", what, eglErrorName(eglGetError())));
}

bool hasExtension(const char* list, std::string_view name) {
  if (list == nullptr) return false;
  std::string_view all(list);
  size_t pos = 0;
  while (pos < all.size()) {
    size_t end = all.find(' ', pos);
    if (end == std::string_view::npos) end = all.size();
    if (all.substr(pos, end - pos) == name) return true;
    pos = end + 1;
  }
  return false;
}

// Displays are shared by every context of the process (eglGetPlatformDisplay returns the same
// handle for the same arguments), so a display is terminated only with its last context.
std::mutex display_mutex;
std::map<EGLDisplay, int> display_users;

std::vector<EGLDeviceEXT> queryDevices(std::string& error) {
  const char* client = eglQueryString(EGL_NO_DISPLAY, EGL_EXTENSIONS);
  if (!hasExtension(client, "EGL_EXT_device_enumeration") &&
      !hasExtension(client, "EGL_EXT_device_base")) {
    error = "EGL_EXT_device_enumeration is not available";
    return {};
  }
  auto query = reinterpret_cast<PFNEGLQUERYDEVICESEXTPROC>(eglGetProcAddress("eglQueryDevicesEXT"));
  if (query == nullptr) {
    error = "eglQueryDevicesEXT is not available";
    return {};
  }
  EGLint count = 0;
  if (!query(0, nullptr, &count) || count <= 0) {
    error = "no EGL devices";
    return {};
  }
  std::vector<EGLDeviceEXT> devices(static_cast<size_t>(count));
  if (!query(count, devices.data(), &count)) {
    error = "eglQueryDevicesEXT failed: " + eglErrorName(eglGetError());
    return {};
  }
  devices.resize(static_cast<size_t>(count));
  return devices;
}

const char* deviceExtensions(EGLDeviceEXT device) {
  auto query = reinterpret_cast<PFNEGLQUERYDEVICESTRINGEXTPROC>(
      eglGetProcAddress("eglQueryDeviceStringEXT"));
  return query ? query(device, EGL_EXTENSIONS) : nullptr;
}

struct Made {
  EGLDisplay display = EGL_NO_DISPLAY;
  EGLContext context = EGL_NO_CONTEXT;
};

void releaseDisplay(EGLDisplay display) {
  std::lock_guard lock(display_mutex);
  if (--display_users[display] <= 0) {
    display_users.erase(display);
    eglTerminate(display);
  }
}

// Initializes `display`, makes an OpenGL 4.5 core context without a surface and makes it current.
core::Result<Made> makeContext(EGLDisplay display) {
  if (display == EGL_NO_DISPLAY) return eglFailure("eglGetPlatformDisplay");
  {
    std::lock_guard lock(display_mutex);
    EGLint major = 0, minor = 0;
    if (!eglInitialize(display, &major, &minor)) return eglFailure("eglInitialize");
    ++display_users[display];
  }
  auto fail = [&](Error e) -> core::Result<Made> {
    releaseDisplay(display);
    return e;
  };
  const char* extensions = eglQueryString(display, EGL_EXTENSIONS);
  if (!hasExtension(extensions, "EGL_KHR_create_context"))
    return fail(Error("EGL_KHR_create_context is not available"));
  if (!hasExtension(extensions, "EGL_KHR_surfaceless_context"))
    return fail(Error("EGL_KHR_surfaceless_context is not available"));
  if (!eglBindAPI(EGL_OPENGL_API)) return fail(eglFailure("eglBindAPI(EGL_OPENGL_API)"));

  // Rendering goes into FBOs, so the config only has to support desktop OpenGL; without one,
  // EGL_KHR_no_config_context lets us go on without a config.
  EGLConfig config = nullptr;
  const EGLint config_attribs[] = {EGL_RENDERABLE_TYPE, EGL_OPENGL_BIT, EGL_NONE};
  EGLint config_count = 0;
  if (!eglChooseConfig(display, config_attribs, &config, 1, &config_count) || config_count < 1) {
    if (!hasExtension(extensions, "EGL_KHR_no_config_context"))
      return fail(Error("no EGL config supports OpenGL"));
    config = EGL_NO_CONFIG_KHR;
  }
  const EGLint context_attribs[] = {EGL_CONTEXT_MAJOR_VERSION_KHR,
                                    4,
                                    EGL_CONTEXT_MINOR_VERSION_KHR,
                                    5,
                                    EGL_CONTEXT_OPENGL_PROFILE_MASK_KHR,
                                    EGL_CONTEXT_OPENGL_CORE_PROFILE_BIT_KHR,
                                    EGL_NONE};
  EGLContext context = eglCreateContext(display, config, EGL_NO_CONTEXT, context_attribs);
  if (context == EGL_NO_CONTEXT) return fail(eglFailure("eglCreateContext (OpenGL 4.5 core)"));
  if (!eglMakeCurrent(display, EGL_NO_SURFACE, EGL_NO_SURFACE, context)) {
    Error e = eglFailure("eglMakeCurrent (surfaceless)");
    eglDestroyContext(display, context);
    return fail(e);
  }
  return Made{display, context};
}

core::Result<Made> makeSurfaceless() {
  const char* client = eglQueryString(EGL_NO_DISPLAY, EGL_EXTENSIONS);
  if (!hasExtension(client, "EGL_MESA_platform_surfaceless"))
    return Error("EGL_MESA_platform_surfaceless is not available");
  auto made = makeContext(eglGetPlatformDisplay(
      EGL_PLATFORM_SURFACELESS_MESA, reinterpret_cast<void*>(EGL_DEFAULT_DISPLAY), nullptr));
  if (!made) return made.error().context("EGL surfaceless");
  return made;
}

core::Result<Made> makeOnDevice(EGLDeviceEXT device, size_t index) {
  auto get_display = reinterpret_cast<PFNEGLGETPLATFORMDISPLAYEXTPROC>(
      eglGetProcAddress("eglGetPlatformDisplayEXT"));
  if (get_display == nullptr)
    return Error(fmt::format("EGL device {}: eglGetPlatformDisplayEXT is not available", index));
  auto made = makeContext(get_display(EGL_PLATFORM_DEVICE_EXT, device, nullptr));
  if (!made) return made.error().context(fmt::format("EGL device {}", index));
  return made;
}

std::string glString(GLenum name) {
  const auto* s = reinterpret_cast<const char*>(glGetString(name));
  return s ? s : "?";
}

}  // namespace

core::Result<std::unique_ptr<GlContext>> GlContext::create(const ContextOptions& options) {
  EGLDisplay previous_display = eglGetCurrentDisplay();
  EGLContext previous_context = eglGetCurrentContext();
  EGLSurface previous_draw = eglGetCurrentSurface(EGL_DRAW);
  EGLSurface previous_read = eglGetCurrentSurface(EGL_READ);
  std::string platform;
  core::Result<Made> made = Error("unset");
  const std::string& device = options.device;
  if (device == "surfaceless") {
    made = makeSurfaceless();
    platform = "surfaceless";
  } else if (device.starts_with("device:")) {
    const std::optional<size_t> parsed = core::parseInt<size_t>(std::string_view(device).substr(7));
    if (!parsed)
      return Error(fmt::format("bad EGL device '{}': want auto, surfaceless or device:N", device));
    const size_t index = *parsed;
    std::string why;
    auto devices = queryDevices(why);
    if (devices.empty()) return Error(fmt::format("EGL device {}: {}", index, why));
    if (index >= devices.size())
      return Error(fmt::format("EGL device {} does not exist ({} devices)", index, devices.size()));
    made = makeOnDevice(devices[index], index);
    platform = fmt::format("device:{}", index);
  } else if (device == "auto") {
    std::vector<std::string> tried;
    std::string why;
    auto devices = queryDevices(why);
    if (devices.empty()) tried.push_back("devices: " + why);
    for (size_t i = 0; i < devices.size(); ++i) {
      if (hasExtension(deviceExtensions(devices[i]), "EGL_MESA_device_software")) continue;
      made = makeOnDevice(devices[i], i);
      if (made) {
        platform = fmt::format("device:{}", i);
        break;
      }
      tried.push_back(made.error().message());
    }
    if (platform.empty()) {
      made = makeSurfaceless();
      platform = "surfaceless";
      if (!made) {
        tried.push_back(made.error().message());
        std::string all;
        for (const auto& t : tried) all += (all.empty() ? "" : "; ") + t;
        return Error("no OpenGL 4.5 core context: " + all);
      }
    }
  } else {
    return Error(fmt::format("bad EGL device '{}': want auto, surfaceless or device:N", device));
  }
  if (!made) return made.error().context("no OpenGL 4.5 core context");

  auto context = std::unique_ptr<GlContext>(new GlContext());
  context->display_ = made->display;
  context->context_ = made->context;
  context->platform_ = platform;
  if (previous_context != EGL_NO_CONTEXT) {
    context->previous_display_ = previous_display;
    context->previous_context_ = previous_context;
    context->previous_draw_ = previous_draw;
    context->previous_read_ = previous_read;
  }
  GLint major = 0, minor = 0;
  glGetIntegerv(GL_MAJOR_VERSION, &major);
  glGetIntegerv(GL_MINOR_VERSION, &minor);
  context->description_ =
      fmt::format("{} / {} via EGL {}", glString(GL_RENDERER), glString(GL_VERSION), platform);
  if (major < 4 || (major == 4 && minor < 5))
    return Error(
        fmt::format("OpenGL {}.{} is older than 4.5: {}", major, minor, context->description_));
  return context;
}

GlContext::~GlContext() {
  if (context_ == nullptr) return;
  auto display = static_cast<EGLDisplay>(display_);
  const bool current = eglGetCurrentContext() == static_cast<EGLContext>(context_);
  if (current) eglMakeCurrent(display, EGL_NO_SURFACE, EGL_NO_SURFACE, EGL_NO_CONTEXT);
  eglDestroyContext(display, static_cast<EGLContext>(context_));
  releaseDisplay(display);
  if (current && previous_context_ != nullptr) {
    eglMakeCurrent(static_cast<EGLDisplay>(previous_display_),
                   static_cast<EGLSurface>(previous_draw_), static_cast<EGLSurface>(previous_read_),
                   static_cast<EGLContext>(previous_context_));
  }
}

std::string GlContext::description() const {
  return description_;
}

core::Status GlContext::makeCurrent() {
  if (!eglMakeCurrent(static_cast<EGLDisplay>(display_), EGL_NO_SURFACE, EGL_NO_SURFACE,
                      static_cast<EGLContext>(context_)))
    return eglFailure("eglMakeCurrent");
  return {};
}

}  // namespace metawall::render

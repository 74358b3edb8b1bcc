#include "metawall/render/gl_context.h"

#include <algorithm>
#include <map>
#include <mutex>
#include <system_error>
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

// The EGL device behind `display` (EGL_EXT_device_query), whichever platform made it; Mesa's
// surfaceless display has one too (its software device, or the GPU it picked).
EGLDeviceEXT deviceOf(EGLDisplay display) {
  const char* client = eglQueryString(EGL_NO_DISPLAY, EGL_EXTENSIONS);
  if (!hasExtension(client, "EGL_EXT_device_query") && !hasExtension(client, "EGL_EXT_device_base"))
    return EGL_NO_DEVICE_EXT;
  auto query = reinterpret_cast<PFNEGLQUERYDISPLAYATTRIBEXTPROC>(
      eglGetProcAddress("eglQueryDisplayAttribEXT"));
  EGLAttrib device = 0;
  if (query == nullptr || !query(display, EGL_DEVICE_EXT, &device) || device == 0)
    return EGL_NO_DEVICE_EXT;
  return reinterpret_cast<EGLDeviceEXT>(device);
}

// The device's render node if the driver names one (EGL_EXT_device_drm_render_node), else its
// primary node (EGL_EXT_device_drm); empty when it has neither.
std::string drmNodeOf(EGLDeviceEXT device) {
  if (device == EGL_NO_DEVICE_EXT) return {};
  auto query = reinterpret_cast<PFNEGLQUERYDEVICESTRINGEXTPROC>(
      eglGetProcAddress("eglQueryDeviceStringEXT"));
  if (query == nullptr) return {};
  const char* extensions = query(device, EGL_EXTENSIONS);
  if (hasExtension(extensions, "EGL_EXT_device_drm_render_node")) {
    if (const char* node = query(device, EGL_DRM_RENDER_NODE_FILE_EXT)) return node;
  }
  if (hasExtension(extensions, "EGL_EXT_device_drm")) {
    if (const char* node = query(device, EGL_DRM_DEVICE_FILE_EXT)) return node;
  }
  return {};
}

bool softwareRenderer(std::string_view gl_renderer) {
  return gl_renderer.find("llvmpipe") != std::string_view::npos ||
         gl_renderer.find("softpipe") != std::string_view::npos;
}

}  // namespace

std::vector<std::string> gpuDeviceNodes(const std::filesystem::path& dev) {
  std::vector<std::string> nodes;
  auto scan = [&](const std::filesystem::path& dir, std::string_view prefix) {
    std::error_code ec;
    for (std::filesystem::directory_iterator it(dir, ec), end; !ec && it != end; it.increment(ec)) {
      if (it->path().filename().string().starts_with(prefix)) nodes.push_back(it->path().string());
    }
  };
  scan(dev / "dri", "renderD");
  scan(dev, "nvidia");
  std::sort(nodes.begin(), nodes.end());
  return nodes;
}

core::Result<std::unique_ptr<GlContext>> GlContext::create(const ContextOptions& options) {
  EGLDisplay previous_display = eglGetCurrentDisplay();
  EGLContext previous_context = eglGetCurrentContext();
  EGLSurface previous_draw = eglGetCurrentSurface(EGL_DRAW);
  EGLSurface previous_read = eglGetCurrentSurface(EGL_READ);
  // Wraps a made (current) context; from here the destructor cleans up on every error.
  auto wrap = [&](const Made& made, std::string platform,
                  bool software_device) -> core::Result<std::unique_ptr<GlContext>> {
    auto context = std::unique_ptr<GlContext>(new GlContext());
    context->display_ = made.display;
    context->context_ = made.context;
    context->platform_ = std::move(platform);
    if (previous_context != EGL_NO_CONTEXT) {
      context->previous_display_ = previous_display;
      context->previous_context_ = previous_context;
      context->previous_draw_ = previous_draw;
      context->previous_read_ = previous_read;
    }
    ContextInfo& info = context->info_;
    const char* vendor = eglQueryString(made.display, EGL_VENDOR);
    info.egl_vendor = vendor ? vendor : "?";
    info.gl_renderer = glString(GL_RENDERER);
    info.gl_version = glString(GL_VERSION);
    const EGLDeviceEXT device = deviceOf(made.display);
    info.drm_node = drmNodeOf(device);
    info.software = software_device || softwareRenderer(info.gl_renderer) ||
                    (device != EGL_NO_DEVICE_EXT &&
                     hasExtension(deviceExtensions(device), "EGL_MESA_device_software"));
    GLint major = 0, minor = 0;
    glGetIntegerv(GL_MAJOR_VERSION, &major);
    glGetIntegerv(GL_MINOR_VERSION, &minor);
    context->description_ =
        fmt::format("{} / {} via EGL {}", info.gl_renderer, info.gl_version, context->platform_);
    if (major < 4 || (major == 4 && minor < 5))
      return Error(
          fmt::format("OpenGL {}.{} is older than 4.5: {}", major, minor, context->description_));
    return context;
  };

  const std::string& device = options.device;
  const auto bad_name = [&] {
    return Error(
        fmt::format("bad EGL device '{}': want auto, gpu, surfaceless or device:N", device));
  };
  if (device == "surfaceless") {
    auto made = makeSurfaceless();
    if (!made) return made.error().context("no OpenGL 4.5 core context");
    return wrap(*made, "surfaceless", false);
  }
  if (device.starts_with("device:")) {
    const std::optional<size_t> parsed = core::parseInt<size_t>(std::string_view(device).substr(7));
    if (!parsed) return bad_name();
    const size_t index = *parsed;
    std::string why;
    auto devices = queryDevices(why);
    if (devices.empty()) return Error(fmt::format("EGL device {}: {}", index, why));
    if (index >= devices.size())
      return Error(fmt::format("EGL device {} does not exist ({} devices)", index, devices.size()));
    auto made = makeOnDevice(devices[index], index);
    if (!made) return made.error().context("no OpenGL 4.5 core context");
    return wrap(*made, fmt::format("device:{}", index),
                hasExtension(deviceExtensions(devices[index]), "EGL_MESA_device_software"));
  }
  if (device != "auto" && device != "gpu") return bad_name();

  // auto and gpu: the first device that is not software and gives a 4.5 core context.
  std::vector<std::string> tried;
  std::string why;
  auto devices = queryDevices(why);
  if (devices.empty()) tried.push_back("devices: " + why);
  for (size_t i = 0; i < devices.size(); ++i) {
    if (hasExtension(deviceExtensions(devices[i]), "EGL_MESA_device_software")) {
      tried.push_back(fmt::format("EGL device {}: Mesa's software renderer", i));
      continue;
    }
    auto made = makeOnDevice(devices[i], i);
    if (!made) {
      tried.push_back(made.error().message());
      continue;
    }
    auto context = wrap(*made, fmt::format("device:{}", i), false);
    if (!context) {
      tried.push_back(fmt::format("EGL device {}: {}", i, context.error().message()));
    } else if (device == "gpu" && (*context)->info().software) {
      // A device that claims to be hardware but renders with llvmpipe (Mesa's swrast DRI
      // driver on a virtual GPU's node, say): not what "gpu" promises.
      tried.push_back(
          fmt::format("EGL device {}: software ({})", i, (*context)->info().gl_renderer));
    } else {
      return context;
    }
  }
  auto all = [&] {
    std::string text;
    for (const auto& t : tried) text += (text.empty() ? "" : "; ") + t;
    return text;
  };
  if (device == "gpu") {
    return Error(fmt::format(
        "no GPU: only Mesa's software renderer (llvmpipe/softpipe) or nothing is there ({})",
        all()));
  }
  auto made = makeSurfaceless();
  if (!made) {
    tried.push_back(made.error().message());
    return Error("no OpenGL 4.5 core context: " + all());
  }
  return wrap(*made, "surfaceless", false);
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

std::string GlContext::summary() const {
  return fmt::format("EGL vendor '{}', GL_RENDERER '{}', GL_VERSION '{}', EGL {}, DRM node {}{}",
                     info_.egl_vendor, info_.gl_renderer, info_.gl_version, platform_,
                     info_.drm_node.empty() ? "none" : info_.drm_node,
                     info_.software ? " (software)" : "");
}

core::Status GlContext::makeCurrent() {
  if (!eglMakeCurrent(static_cast<EGLDisplay>(display_), EGL_NO_SURFACE, EGL_NO_SURFACE,
                      static_cast<EGLContext>(context_)))
    return eglFailure("eglMakeCurrent");
  return {};
}

}  // namespace metawall::render

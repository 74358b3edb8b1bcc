// metawall_egl_devices: lists the EGL devices this machine's EGL offers
// (EGL_EXT_device_enumeration) as one JSON object on stdout, for tests/gpu/check.sh: per device its
// index (renderd's
// --egl-device device:N), its extensions, its DRM node, whether it is a software renderer
// (EGL_MESA_device_software: renderd's "auto" skips those) and, where a display on it initialises,
// EGL_VENDOR and EGL_VERSION. Also the client extensions and what Mesa's surfaceless platform
// gives. Exit status 0 when the listing was made (even with no devices), 1 when EGL has no device
// enumeration at all.
#include <cstdio>
#include <string>
#include <vector>

#include <EGL/egl.h>
#include <EGL/eglext.h>

namespace {

std::string quoted(const char* s) {
  std::string out = "\"";
  for (const char* p = s ? s : ""; *p; ++p) {
    if (*p == '"' || *p == '\\') out += '\\';
    if (static_cast<unsigned char>(*p) >= 0x20) out += *p;
  }
  return out + "\"";
}

bool hasWord(const char* list, const std::string& word) {
  if (!list) return false;
  const std::string l = std::string(" ") + list + " ";
  return l.find(" " + word + " ") != std::string::npos;
}

// "vendor" / "version" of a display, or an "error" when it does not initialise.
std::string describeDisplay(EGLDisplay display) {
  if (display == EGL_NO_DISPLAY) return "\"error\": \"no display\"";
  EGLint major = 0, minor = 0;
  if (!eglInitialize(display, &major, &minor)) {
    char buf[64];
    std::snprintf(buf, sizeof buf, "\"error\": \"eglInitialize failed: 0x%04x\"", eglGetError());
    return buf;
  }
  std::string out = "\"vendor\": " + quoted(eglQueryString(display, EGL_VENDOR)) +
                    ", \"version\": " + quoted(eglQueryString(display, EGL_VERSION)) +
                    ", \"client_apis\": " + quoted(eglQueryString(display, EGL_CLIENT_APIS));
  eglTerminate(display);
  return out;
}

}  // namespace

int main() {
  const char* client = eglQueryString(EGL_NO_DISPLAY, EGL_EXTENSIONS);
  std::string json = "{\"client_extensions\": " + quoted(client);
  auto query_devices =
      reinterpret_cast<PFNEGLQUERYDEVICESEXTPROC>(eglGetProcAddress("eglQueryDevicesEXT"));
  auto query_device_string = reinterpret_cast<PFNEGLQUERYDEVICESTRINGEXTPROC>(
      eglGetProcAddress("eglQueryDeviceStringEXT"));
  auto get_platform_display = reinterpret_cast<PFNEGLGETPLATFORMDISPLAYEXTPROC>(
      eglGetProcAddress("eglGetPlatformDisplayEXT"));
  if (!query_devices || !query_device_string || !get_platform_display ||
      !hasWord(client, "EGL_EXT_device_enumeration")) {
    std::printf("%s, \"devices\": [], \"error\": \"no EGL_EXT_device_enumeration\"}\n",
                json.c_str());
    return 1;
  }
  EGLint count = 0;
  query_devices(0, nullptr, &count);
  std::vector<EGLDeviceEXT> devices(static_cast<size_t>(count > 0 ? count : 0));
  if (count > 0) query_devices(count, devices.data(), &count);
  json += ", \"devices\": [";
  for (EGLint i = 0; i < count; ++i) {
    const char* ext = query_device_string(devices[size_t(i)], EGL_EXTENSIONS);
    const char* drm = hasWord(ext, "EGL_EXT_device_drm")
                          ? query_device_string(devices[size_t(i)], EGL_DRM_DEVICE_FILE_EXT)
                          : nullptr;
    EGLDisplay display = get_platform_display(EGL_PLATFORM_DEVICE_EXT, devices[size_t(i)], nullptr);
    json += std::string(i ? ", " : "") + "{\"index\": " + std::to_string(i) +
            ", \"egl_device\": \"device:" + std::to_string(i) +
            "\", \"extensions\": " + quoted(ext) + ", \"drm_device_file\": " + quoted(drm) +
            ", \"software\": " + (hasWord(ext, "EGL_MESA_device_software") ? "true" : "false") +
            ", " + describeDisplay(display) + "}";
  }
  json += "]";
  if (hasWord(client, "EGL_MESA_platform_surfaceless")) {
    json += ", \"surfaceless\": {" +
            describeDisplay(
                get_platform_display(EGL_PLATFORM_SURFACELESS_MESA, EGL_DEFAULT_DISPLAY, nullptr)) +
            "}";
  }
  std::printf("%s}\n", json.c_str());
  return 0;
}

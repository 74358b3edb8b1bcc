#include "metawall/scanout/window_sink.h"

#define SDL_MAIN_HANDLED
#include <SDL.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdlib>
#include <string_view>

#include <fmt/format.h>

#if defined(__SANITIZE_ADDRESS__)
#include <sanitizer/lsan_interface.h>
#endif

namespace metawall::scanout {

struct WindowSink::Sdl {
  bool video = false;
  SDL_Window* window = nullptr;
  SDL_Surface* picture = nullptr;  // borrows the canvas' pixels

  ~Sdl() {
    if (picture != nullptr) SDL_FreeSurface(picture);
    if (window != nullptr) SDL_DestroyWindow(window);
    if (video) SDL_QuitSubSystem(SDL_INIT_VIDEO);
  }
};

namespace {

std::string noDisplayReason() {
  const char* driver = std::getenv("SDL_VIDEODRIVER");
  const char* display = std::getenv("DISPLAY");
  const char* wayland = std::getenv("WAYLAND_DISPLAY");
  if ((driver == nullptr || std::string_view(driver) == "x11") &&
      (display == nullptr || *display == '\0') && (wayland == nullptr || *wayland == '\0')) {
    return "no display (DISPLAY is not set)";
  }
  return fmt::format("cannot open the display (DISPLAY={}, SDL_VIDEODRIVER={})",
                     display != nullptr ? display : "", driver != nullptr ? driver : "");
}

// True when `list` (SDL_VIDEODRIVER's comma-separated driver names) names `driver`.
bool namesDriver(std::string_view list, std::string_view driver) {
  while (!list.empty()) {
    const size_t end = list.find(',');
    if (list.substr(0, end) == driver) return true;
    if (end == std::string_view::npos) break;
    list.remove_prefix(end + 1);
  }
  return false;
}

}  // namespace

core::Status requireVisibleVideoDriver() {
  const char* current = SDL_GetCurrentVideoDriver();
  const std::string_view driver = current != nullptr ? current : "";
  constexpr std::array<std::string_view, 3> kInvisible{"offscreen", "dummy", "evdev"};
  if (std::find(kInvisible.begin(), kInvisible.end(), driver) == kInvisible.end()) return {};
  // SDL_GetHint falls back to the environment variable of the same name.
  const char* asked = SDL_GetHint(SDL_HINT_VIDEODRIVER);
  if (asked != nullptr && namesDriver(asked, driver)) return {};
  return core::Error(fmt::format(
      "{}: SDL fell back to its '{}' video driver, where no one sees the window; set DISPLAY (or "
      "WAYLAND_DISPLAY), or SDL_VIDEODRIVER={} to run without a display on purpose",
      noDisplayReason(), driver, driver));
}

WindowSink::WindowSink(const wall::WallGeometry& geometry, WindowOptions options,
                       std::unique_ptr<Sdl> sdl)
    : options_(std::move(options)),
      canvas_(geometry, options_.region, opaqueFromRgb(options_.bezel_rgb)),
      sdl_(std::move(sdl)) {}

WindowSink::~WindowSink() = default;

core::Result<std::unique_ptr<WindowSink>> WindowSink::open(const wall::WallGeometry& geometry,
                                                           WindowOptions options) {
  if (options.region.empty()) options.region = geometry.planeRect();
  if (!geometry.planeRect().contains(options.region)) {
    return core::Error(fmt::format("window: region {}x{}+{}+{} is not inside the {}x{} wall",
                                   options.region.width, options.region.height, options.region.x,
                                   options.region.y, geometry.widthPx(), geometry.heightPx()));
  }
  // The daemon handles SIGINT and SIGTERM in its own loop (docs/ARCHITECTURE.md "Style"); SDL must
  // not turn them into SDL_QUIT events.
  SDL_SetHint(SDL_HINT_NO_SIGNAL_HANDLERS, "1");
  auto sdl = std::make_unique<Sdl>();
#if defined(__SANITIZE_ADDRESS__)
  // SDL's X11 driver opens a D-Bus connection that libdbus keeps for the life of the process
  // (SDL_Quit does not free it); without frame pointers in libdbus, LeakSanitizer cannot match it
  // to a suppression, so what SDL allocates while starting up is not leak-checked.
  __lsan::ScopedDisabler sdl_startup_is_not_ours;
#endif
  if (SDL_InitSubSystem(SDL_INIT_VIDEO) != 0) {
    return core::Error(
        fmt::format("window: {}: SDL_Init(video): {}", noDisplayReason(), SDL_GetError()));
  }
  sdl->video = true;
  if (core::Status visible = requireVisibleVideoDriver(); !visible) {
    return visible.error().context("window");
  }

  int width = options.width, height = options.height;
  if (width <= 0 || height <= 0) {
    const double scale =
        std::min({1.0, static_cast<double>(options.max_width) / options.region.width,
                  static_cast<double>(options.max_height) / options.region.height});
    width = std::max(1, static_cast<int>(std::lround(options.region.width * scale)));
    height = std::max(1, static_cast<int>(std::lround(options.region.height * scale)));
  }
  sdl->window =
      SDL_CreateWindow(options.title.c_str(), SDL_WINDOWPOS_UNDEFINED, SDL_WINDOWPOS_UNDEFINED,
                       width, height, SDL_WINDOW_SHOWN | SDL_WINDOW_RESIZABLE);
  if (sdl->window == nullptr) {
    return core::Error(
        fmt::format("window: cannot create a {}x{} window on {}: {}", width, height,
                    SDL_GetCurrentVideoDriver() != nullptr ? SDL_GetCurrentVideoDriver() : "?",
                    SDL_GetError()));
  }
  std::unique_ptr<WindowSink> sink(new WindowSink(geometry, std::move(options), std::move(sdl)));
  // SDL reads the canvas in place at each blit: the canvas never reallocates.
  WallCanvas& canvas = sink->canvas_;
  sink->sdl_->picture = SDL_CreateRGBSurfaceWithFormatFrom(
      const_cast<uint8_t*>(canvas.bytes().data()), canvas.width(), canvas.height(), 32,
      static_cast<int>(canvas.strideBytes()), SDL_PIXELFORMAT_RGBA32);
  if (sink->sdl_->picture == nullptr) {
    return core::Error(fmt::format("window: SDL_CreateRGBSurfaceFrom: {}", SDL_GetError()));
  }
  // Copy, do not blend: tiles carry whatever alpha the renderers left.
  SDL_SetSurfaceBlendMode(sink->sdl_->picture, SDL_BLENDMODE_NONE);
  if (core::Status drawn = sink->redraw(); !drawn) return drawn.error();
  return sink;
}

core::Status WindowSink::redraw() {
  if (closed_ || sdl_->window == nullptr) return {};
  SDL_Surface* screen = SDL_GetWindowSurface(sdl_->window);
  if (screen == nullptr)
    return core::Error(fmt::format("{}: SDL_GetWindowSurface: {}", name(), SDL_GetError()));
  const int cw = canvas_.width(), ch = canvas_.height();
  const double scale =
      std::min(static_cast<double>(screen->w) / cw, static_cast<double>(screen->h) / ch);
  SDL_Rect dst;
  dst.w = std::max(1, static_cast<int>(std::lround(cw * scale)));
  dst.h = std::max(1, static_cast<int>(std::lround(ch * scale)));
  dst.x = (screen->w - dst.w) / 2;
  dst.y = (screen->h - dst.h) / 2;
  if (dst.w != screen->w || dst.h != screen->h) {
    SDL_FillRect(screen, nullptr, SDL_MapRGB(screen->format, 0, 0, 0));
  }
  const int blitted = (dst.w == cw && dst.h == ch)
                          ? SDL_BlitSurface(sdl_->picture, nullptr, screen, &dst)
                          : SDL_BlitScaled(sdl_->picture, nullptr, screen, &dst);
  if (blitted != 0) return core::Error(fmt::format("{}: blit: {}", name(), SDL_GetError()));
  if (SDL_UpdateWindowSurface(sdl_->window) != 0) {
    return core::Error(fmt::format("{}: SDL_UpdateWindowSurface: {}", name(), SDL_GetError()));
  }
  return {};
}

void WindowSink::pumpEvents() {
  if (!sdl_->video) return;
  bool redraw_needed = false;
  const uint32_t id = sdl_->window != nullptr ? SDL_GetWindowID(sdl_->window) : 0;
  SDL_Event event;
  while (SDL_PollEvent(&event) != 0) {
    if (event.type == SDL_QUIT) {
      closed_ = true;
    } else if (event.type == SDL_KEYDOWN && event.key.windowID == id && event.key.repeat == 0) {
      const SDL_Keycode key = event.key.keysym.sym;
      if (key >= 0x20 && key < 0x7F && options_.on_key) options_.on_key(static_cast<char>(key));
    } else if (event.type == SDL_WINDOWEVENT && event.window.windowID == id) {
      switch (event.window.event) {
        case SDL_WINDOWEVENT_CLOSE:
          closed_ = true;
          break;
        case SDL_WINDOWEVENT_EXPOSED:
        case SDL_WINDOWEVENT_SIZE_CHANGED:
          redraw_needed = true;
          break;
        default:
          break;
      }
    }
  }
  if (closed_ && sdl_->window != nullptr) {
    SDL_DestroyWindow(sdl_->window);
    sdl_->window = nullptr;
  }
  if (closed_ && !close_reported_) {
    close_reported_ = true;
    if (options_.on_close) options_.on_close();
  }
  if (redraw_needed) (void)redraw();  // the next present() reports a lasting failure
}

core::Status WindowSink::present(uint64_t /*frame*/, std::span<const TileView> tiles) {
  if (finished_) return core::Error(name() + ": present() after finish()");
  pumpEvents();
  if (closed_) return {};
  for (const TileView& view : tiles) {
    if (view.tile == nullptr) return core::Error(name() + ": null tile");
    if (core::Status placed = canvas_.place(view.column, view.row, *view.tile); !placed) {
      return placed.error().context(name());
    }
  }
  return redraw();
}

core::Status WindowSink::finish() {
  if (sdl_->window != nullptr) {
    SDL_DestroyWindow(sdl_->window);
    sdl_->window = nullptr;
  }
  closed_ = true;
  close_reported_ = true;  // closed by the program, not the user
  finished_ = true;
  return {};
}

std::string WindowSink::name() const {
  return "window:" + options_.title;
}

uint32_t WindowSink::windowId() const {
  return sdl_->window != nullptr ? SDL_GetWindowID(sdl_->window) : 0;
}

}  // namespace metawall::scanout

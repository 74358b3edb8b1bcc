// WindowSink: a compositor's tiles, or the stitched wall, in one desktop window through SDL2
// (docs/ARCHITECTURE.md step 8, "to the display (... a window)"), for development without a wall.
// Works on any SDL video driver, including X11 under Xvfb (SDL_VIDEODRIVER=x11, DISPLAY set).
// Without a display SDL falls back to a driver that shows nothing (offscreen): that is an error
// here unless the user asked for it by name (SDL_VIDEODRIVER=offscreen), so that a window nobody
// can see is never a run that looks fine (requireVisibleVideoDriver).
#pragma once

#include <functional>
#include <memory>
#include <string>
#include <string_view>

#include "metawall/scanout/sink.h"
#include "metawall/scanout/wall_canvas.h"
#include "metawall/wall/geometry.h"

namespace metawall::scanout {

struct WindowOptions {
  std::string title = "metawall";
  // The rectangle of the wall plane the window shows: the compositor's tiles (boundingRect) or
  // the whole plane. Empty means the whole plane.
  wall::Rect region;
  // Window size in screen pixels. 0 × 0: the region's size, scaled down (aspect kept) to fit
  // within max_width × max_height. The picture is scaled to fit the window (nearest pixel),
  // letterboxed in black, also after the user resizes it.
  int width = 0, height = 0;
  int max_width = 1280, max_height = 720;
  uint32_t bezel_rgb = 0;  // 0xRRGGBB, between tiles
  // Called once, from present() or pumpEvents() on the loop thread, when the user closes the
  // window (or the window system asks the program to quit). A daemon stops its loop there.
  std::function<void()> on_close;
  // Called from present() or pumpEvents() on the loop thread for each key pressed in the window
  // that types a printable ASCII character, with that character (letters in lower case, as SDL's
  // key codes name them); other keys are ignored. A daemon toggles its options there (the
  // compositor's overlay: 'o').
  std::function<void(char)> on_key;
};

// Shows what it is given at once: each present() draws its tiles into the canvas and updates the
// window, so tiles of one frame that arrive in several calls appear as they come. present() also
// drains SDL's event queue with SDL_PollEvent, never waiting for an event, so a loop that
// presents at its frame rate keeps the window responsive; a loop that stops presenting should
// call pumpEvents() from a timer.
//
// Threads: open(), present(), pumpEvents(), finish() and the destructor must run on one thread
// (SDL's video calls belong to the thread that initialized video). SDL's video subsystem is
// initialized per sink and released with it; several sinks may exist at once.
class WindowSink final : public Sink {
 public:
  // Opens the window, shown. Precondition: wall::validateGeometry(geometry) is ok. Errors say why
  // no window could be made, e.g. "window: no display (DISPLAY is not set): SDL_Init(video): No
  // available video device", or requireVisibleVideoDriver's error after "window: ".
  static core::Result<std::unique_ptr<WindowSink>> open(const wall::WallGeometry& geometry,
                                                        WindowOptions options);
  ~WindowSink() override;

  // Tiles outside the region are skipped; a tile of the wrong size is an error. After the user
  // closed the window, present() does nothing and returns ok (the daemon may still be stopping).
  core::Status present(uint64_t frame, std::span<const TileView> tiles) override;
  // Closes the window.
  core::Status finish() override;
  std::string name() const override;

  // Handles pending window events (close, expose, resize) without waiting.
  void pumpEvents();
  bool closed() const { return closed_; }
  // SDL's id of the window (SDL_GetWindowFromID), e.g. for a test to find its X window.
  uint32_t windowId() const;
  const WallCanvas& canvas() const { return canvas_; }

 private:
  struct Sdl;
  WindowSink(const wall::WallGeometry& geometry, WindowOptions options, std::unique_ptr<Sdl> sdl);
  core::Status redraw();

  WindowOptions options_;
  WallCanvas canvas_;
  std::unique_ptr<Sdl> sdl_;
  bool closed_ = false;
  bool close_reported_ = false;
  bool finished_ = false;
};

// Ok when the video driver SDL initialised shows its windows to someone, or when the user named
// it in SDL_VIDEODRIVER (a comma-separated list, or the SDL_HINT_VIDEODRIVER hint). SDL, finding
// no display, falls back to drivers that show nothing ("offscreen", "dummy", "evdev"); a window
// there is a run that looks fine and shows nothing, so without SDL_VIDEODRIVER naming the driver
// this is an error that says so and how to ask for it: "no display (DISPLAY is not set): SDL fell
// back to its 'offscreen' video driver, where no one sees the window; set DISPLAY (or
// WAYLAND_DISPLAY), or SDL_VIDEODRIVER=offscreen to run without a display on purpose".
// Precondition: SDL's video subsystem is initialised, on this thread. Used by the window sink and
// the handheld's touch UI.
core::Status requireVisibleVideoDriver();

}  // namespace metawall::scanout

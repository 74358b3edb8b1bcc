// The handheld's touch UI, like the paper's Figure 4: an SDL2 window drawn with Dear ImGui on
// SDL's renderer (software-friendly, so it runs under Xvfb): a miniature of the wall's tiles
// where a touch or drag places the gaze icon, X/Y/Z axis handles whose tips are dragged to turn
// and scale the model (hypervolume control), a zoom slider and a reset button. Touches arrive as
// mouse events (SDL turns touches into them).
//
// Threads: the loop's thread (SDL video wants the thread that initialised it; a loop timer pumps
// SDL's events and draws a frame). One HandheldUi per process (SDL and ImGui are global).
#pragma once

#include <functional>
#include <memory>
#include <string>

#include "metawall/core/result.h"
#include "metawall/handheld/handheld_state.h"
#include "metawall/handheld/ui_geometry.h"
#include "metawall/net/event_loop.h"
#include "metawall/wall/geometry.h"

namespace metawall::handheld {

struct UiOptions {
  wall::WallGeometry geometry;  // validated
  std::string title = "metawall-handheld";
  int width = 960, height = 720;  // window size, pixels
  double frame_rate_hz = 30;      // UI frames (event pumping and drawing) per second
  // When set: after the first frame, the layout (window pixels) is written here atomically:
  // lines "window W H", "miniature X Y W H" (the wall plane), "pad CX CY UNIT_PX",
  // "zoom X Y W H", "reset X Y W H". Tests that drive the window read it.
  std::string layout_path;
};

class HandheldUi {
 public:
  using ChangeCallback = std::function<void(const HandheldState& state)>;
  using QuitCallback = std::function<void()>;

  // Opens the window and starts drawing on `loop`. `on_change` runs (on the loop thread) after a
  // UI frame in which the user changed the state; `on_quit` when the window is closed. Errors
  // name the SDL call: "SDL_Init: No available video device"; without a display, SDL's fallback
  // to a driver that shows nothing is refused unless SDL_VIDEODRIVER names it
  // (scanout::requireVisibleVideoDriver: "no display (DISPLAY is not set): SDL fell back to its
  // 'offscreen' video driver, ...; ... or SDL_VIDEODRIVER=offscreen to run without a display on
  // purpose").
  static core::Result<std::unique_ptr<HandheldUi>> create(net::EventLoop& loop, UiOptions options,
                                                          ChangeCallback on_change,
                                                          QuitCallback on_quit);
  ~HandheldUi();
  HandheldUi(const HandheldUi&) = delete;
  HandheldUi& operator=(const HandheldUi&) = delete;

  const HandheldState& state() const { return state_; }

  // Draws one more frame and writes what the window shows as an RGB PNG at `path` (temp file +
  // rename). The parent directory must exist.
  core::Status writeScreenshot(const std::string& path);

 private:
  struct Sdl;
  HandheldUi(net::EventLoop& loop, UiOptions options, ChangeCallback on_change,
             QuitCallback on_quit);
  // Pumps events, draws and presents; with `rgba`, reads the frame back before presenting.
  core::Status frame(std::vector<uint8_t>* rgba, int* width, int* height);
  void writeLayout();

  UiOptions options_;
  ChangeCallback on_change_;
  QuitCallback on_quit_;
  std::unique_ptr<Sdl> sdl_;
  net::Timer timer_;
  HandheldState state_;
  UiLayout layout_;
  int dragging_ = -1;  // axis handle being dragged
  bool layout_written_ = false;
};

}  // namespace metawall::handheld

// Reads a window's pixels back from an X server (XGetImage), as someone looking at the screen
// would see them: for the launcher's live test. Xlib's macros stay in x11_window_grab.cpp.
#pragma once

#include <cstdint>
#include <memory>
#include <optional>
#include <string>
#include <vector>

namespace metawall::testing {

// What the X server shows of a window.
struct Shot {
  int width = 0, height = 0;
  std::vector<uint32_t> pixels;  // memory bytes R, G, B, 255
  uint32_t at(int x, int y) const { return pixels[static_cast<size_t>(y) * width + x]; }
};

// A connection to `display` and the top-level window named `title` on it.
class X11WindowGrab {
 public:
  X11WindowGrab(std::string display, std::string title);
  ~X11WindowGrab();
  X11WindowGrab(const X11WindowGrab&) = delete;
  X11WindowGrab& operator=(const X11WindowGrab&) = delete;

  bool open();  // connects; false when the display cannot be opened
  bool find();  // looks for the window among the root's children; true once found
  bool found() const { return window_ != 0; }
  std::optional<Shot> grab();  // the window's pixels, nullopt when it cannot be read
  // Gives the window the input focus and types `key` (a press and a release) into it, as the
  // server would deliver a key of the keyboard. False when the key has no key code.
  bool typeKey(char key);

 private:
  struct Connection;
  std::string display_, title_;
  std::unique_ptr<Connection> c_;
  unsigned long window_ = 0;
};

}  // namespace metawall::testing

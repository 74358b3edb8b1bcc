#include "x11_window_grab.h"

#include <X11/Xlib.h>
#include <X11/Xutil.h>

#include "metawall/pixels/image.h"

namespace metawall::testing {

struct X11WindowGrab::Connection {
  Display* display = nullptr;
  ~Connection() {
    if (display != nullptr) XCloseDisplay(display);
  }
};

X11WindowGrab::X11WindowGrab(std::string display, std::string title)
    : display_(std::move(display)), title_(std::move(title)), c_(std::make_unique<Connection>()) {}

X11WindowGrab::~X11WindowGrab() = default;

bool X11WindowGrab::open() {
  c_->display = XOpenDisplay(display_.c_str());
  return c_->display != nullptr;
}

bool X11WindowGrab::find() {
  if (c_->display == nullptr) return false;
  ::Window root = DefaultRootWindow(c_->display), parent = 0, *children = nullptr;
  unsigned n = 0;
  if (XQueryTree(c_->display, root, &root, &parent, &children, &n) == 0) return false;
  for (unsigned i = 0; i < n && window_ == 0; ++i) {
    char* name = nullptr;
    if (XFetchName(c_->display, children[i], &name) != 0 && name != nullptr) {
      if (title_ == name) window_ = children[i];
      XFree(name);
    }
  }
  if (children != nullptr) XFree(children);
  return window_ != 0;
}

std::optional<Shot> X11WindowGrab::grab() {
  if (c_->display == nullptr || window_ == 0) return std::nullopt;
  XWindowAttributes a;
  if (XGetWindowAttributes(c_->display, window_, &a) == 0) return std::nullopt;
  XImage* image = XGetImage(c_->display, window_, 0, 0, static_cast<unsigned>(a.width),
                            static_cast<unsigned>(a.height), AllPlanes, ZPixmap);
  if (image == nullptr) return std::nullopt;
  Shot shot;
  shot.width = a.width;
  shot.height = a.height;
  shot.pixels.reserve(static_cast<size_t>(a.width) * static_cast<size_t>(a.height));
  for (int y = 0; y < a.height; ++y) {
    for (int x = 0; x < a.width; ++x) {
      const unsigned long v = XGetPixel(image, x, y);  // TrueColor 24: 0xRRGGBB
      shot.pixels.push_back(pixels::packRgba(
          static_cast<uint8_t>(v >> 16), static_cast<uint8_t>(v >> 8), static_cast<uint8_t>(v)));
    }
  }
  XDestroyImage(image);
  return shot;
}

bool X11WindowGrab::typeKey(char key) {
  if (c_->display == nullptr || window_ == 0) return false;
  const char name[2] = {key, '\0'};
  const KeyCode code = XKeysymToKeycode(c_->display, XStringToKeysym(name));
  if (code == 0) return false;
  XSetInputFocus(c_->display, window_, RevertToParent, CurrentTime);
  XSync(c_->display, False);
  for (const int type : {KeyPress, KeyRelease}) {
    XEvent event{};
    event.xkey.type = type;
    event.xkey.display = c_->display;
    event.xkey.window = window_;
    event.xkey.root = DefaultRootWindow(c_->display);
    event.xkey.subwindow = 0;
    event.xkey.time = CurrentTime;
    event.xkey.same_screen = True;
    event.xkey.keycode = code;
    XSendEvent(c_->display, window_, True, type == KeyPress ? KeyPressMask : KeyReleaseMask,
               &event);
  }
  XFlush(c_->display);
  return true;
}

}  // namespace metawall::testing

#include "metawall/scanout/window_sink.h"

#include <gtest/gtest.h>

#include <fmt/format.h>

#include <poll.h>
#include <signal.h>
#include <spawn.h>
#include <sys/wait.h>
#include <unistd.h>

#include <fcntl.h>

#include <chrono>
#include <cstdlib>
#include <functional>
#include <optional>
#include <thread>

#include "metawall/scanout/png_io.h"
#include "test_support.h"

#ifdef METAWALL_TEST_HAVE_X11
#define SDL_MAIN_HANDLED
#include <SDL.h>
#include <SDL_syswm.h>
#include <X11/Xlib.h>
#include <X11/Xutil.h>
#endif

extern char** environ;

namespace metawall::scanout {
namespace {

// Sets an environment variable for one scope and puts the old value back.
class ScopedEnv {
 public:
  ScopedEnv(const char* name, const char* value) : name_(name) {
    if (const char* old = std::getenv(name)) old_ = old;
    if (value != nullptr) {
      ::setenv(name, value, 1);
    } else {
      ::unsetenv(name);
    }
  }
  ~ScopedEnv() {
    if (old_) {
      ::setenv(name_, old_->c_str(), 1);
    } else {
      ::unsetenv(name_);
    }
  }

 private:
  const char* name_;
  std::optional<std::string> old_;
};

TEST(WindowSink, WithoutADisplayTheErrorSaysSo) {
  ScopedEnv display("DISPLAY", nullptr);
  ScopedEnv wayland("WAYLAND_DISPLAY", nullptr);
  ScopedEnv driver("SDL_VIDEODRIVER", "x11");
  auto sink = WindowSink::open(test::makeWall(1, 1, 32, 32), {});
  ASSERT_FALSE(sink);
  EXPECT_NE(sink.error().message().find("window: no display (DISPLAY is not set)"),
            std::string::npos)
      << sink.error().message();
}

// With no display and no driver asked for, SDL falls back to its offscreen driver, which shows
// nothing: a window there would be a run that looks fine. It is refused, saying how to ask for it.
TEST(WindowSink, WithoutADisplaySdlsInvisibleFallbackIsRefused) {
  ScopedEnv display("DISPLAY", nullptr);
  ScopedEnv wayland("WAYLAND_DISPLAY", nullptr);
  ScopedEnv driver("SDL_VIDEODRIVER", nullptr);
  auto sink = WindowSink::open(test::makeWall(1, 1, 32, 32), {});
  ASSERT_FALSE(sink) << "a window opened without a display on "
                     << "an invisible driver";
  const std::string& m = sink.error().message();
  EXPECT_EQ(m.rfind("window: no display (DISPLAY is not set)", 0), 0u) << m;
  if (m.find("SDL fell back") != std::string::npos) {
    EXPECT_NE(m.find("SDL_VIDEODRIVER=offscreen to run without a display on purpose"),
              std::string::npos)
        << m;
  }
}

// Asked for by name, the offscreen driver is the user's choice: the window opens and takes tiles.
TEST(WindowSink, OffscreenAskedForByNameOpens) {
  ScopedEnv display("DISPLAY", nullptr);
  ScopedEnv wayland("WAYLAND_DISPLAY", nullptr);
  ScopedEnv driver("SDL_VIDEODRIVER", "offscreen");
  auto sink = WindowSink::open(test::makeWall(1, 1, 32, 32), {});
  if (!sink && sink.error().message().find("SDL_Init") != std::string::npos) {
    GTEST_SKIP() << "this SDL has no offscreen driver: " << sink.error().message();
  }
  ASSERT_TRUE(sink) << sink.error().message();
  EXPECT_TRUE((*sink)->finish().ok());
}

#ifdef METAWALL_TEST_HAVE_X11

// An Xvfb server of its own on a free display number, killed at the end.
class Xvfb {
 public:
  // Starts `Xvfb :N -screen 0 1280x1024x24` on the first N from 70 with neither a socket in
  // /tmp/.X11-unix nor a lock file, and waits until it accepts clients (-displayfd).
  bool start(std::string* why) {
    for (int n = 70; n < 170; ++n) {
      if (std::filesystem::exists(fmt::format("/tmp/.X11-unix/X{}", n)) ||
          std::filesystem::exists(fmt::format("/tmp/.X{}-lock", n))) {
        continue;
      }
      if (tryStart(n, why)) return true;
    }
    return false;
  }
  ~Xvfb() {
    if (pid_ > 0) {
      ::kill(pid_, SIGTERM);
      int status = 0;
      ::waitpid(pid_, &status, 0);
    }
    if (ready_fd_ >= 0) ::close(ready_fd_);
  }
  std::string display() const { return fmt::format(":{}", number_); }

 private:
  bool tryStart(int n, std::string* why) {
    int ready[2];
    if (::pipe(ready) != 0) return false;
    posix_spawn_file_actions_t actions;
    posix_spawn_file_actions_init(&actions);
    posix_spawn_file_actions_addclose(&actions, ready[0]);
    posix_spawn_file_actions_addopen(&actions, STDERR_FILENO, "/dev/null", O_WRONLY, 0);
    const std::string display = fmt::format(":{}", n), fd = std::to_string(ready[1]);
    std::vector<std::string> args = {"Xvfb",      display, "-screen",    "0", "1280x1024x24",
                                     "-nolisten", "tcp",   "-displayfd", fd};
    std::vector<char*> argv;
    for (auto& a : args) argv.push_back(a.data());
    argv.push_back(nullptr);
    pid_t pid = 0;
    const int spawned = posix_spawnp(&pid, "Xvfb", &actions, nullptr, argv.data(), environ);
    posix_spawn_file_actions_destroy(&actions);
    ::close(ready[1]);
    if (spawned != 0) {
      ::close(ready[0]);
      *why = "cannot start Xvfb";
      return false;
    }
    // Xvfb writes the display number and a newline to the fd once it accepts connections, in
    // two writes: the pipe stays open as long as Xvfb runs, or the second write kills it.
    std::string text;
    const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(5);
    while (text.find('\n') == std::string::npos && std::chrono::steady_clock::now() < deadline) {
      pollfd p{ready[0], POLLIN, 0};
      if (::poll(&p, 1, 100) <= 0) continue;
      char buffer[16];
      const ssize_t got = ::read(ready[0], buffer, sizeof buffer);
      if (got <= 0) break;  // Xvfb exited, e.g. the display was taken meanwhile
      text.append(buffer, static_cast<size_t>(got));
    }
    if (text.find('\n') == std::string::npos) {
      ::close(ready[0]);
      ::kill(pid, SIGTERM);
      ::waitpid(pid, nullptr, 0);
      *why = fmt::format("Xvfb {} did not come up", display);
      return false;
    }
    pid_ = pid;
    ready_fd_ = ready[0];
    number_ = n;
    return true;
  }

  pid_t pid_ = -1;
  int ready_fd_ = -1;
  int number_ = -1;
};

// A screenshot of the window as the X server has it, read by a separate client connection:
// what a person looking at the screen would see.
struct Screenshot {
  int width = 0, height = 0;
  std::vector<uint32_t> pixels;  // memory bytes R, G, B, 255
  uint32_t at(int x, int y) const { return pixels[static_cast<size_t>(y) * width + x]; }
};

std::optional<Screenshot> grabWindow(const std::string& display_name, ::Window window) {
  Display* display = XOpenDisplay(display_name.c_str());
  if (display == nullptr) return std::nullopt;
  XWindowAttributes attributes;
  std::optional<Screenshot> shot;
  if (XGetWindowAttributes(display, window, &attributes) != 0) {
    XImage* image = XGetImage(display, window, 0, 0, static_cast<unsigned>(attributes.width),
                              static_cast<unsigned>(attributes.height), AllPlanes, ZPixmap);
    if (image != nullptr) {
      shot.emplace();
      shot->width = attributes.width;
      shot->height = attributes.height;
      for (int y = 0; y < attributes.height; ++y) {
        for (int x = 0; x < attributes.width; ++x) {
          const unsigned long v = XGetPixel(image, x, y);  // TrueColor 24: 0xRRGGBB
          shot->pixels.push_back(pixels::packRgba(static_cast<uint8_t>(v >> 16),
                                                  static_cast<uint8_t>(v >> 8),
                                                  static_cast<uint8_t>(v)));
        }
      }
      XDestroyImage(image);
    }
  }
  XCloseDisplay(display);
  return shot;
}

::Window x11WindowOf(const WindowSink& sink) {
  SDL_SysWMinfo info;
  SDL_VERSION(&info.version);
  SDL_Window* window = SDL_GetWindowFromID(sink.windowId());
  if (window == nullptr || SDL_GetWindowWMInfo(window, &info) != SDL_TRUE ||
      info.subsystem != SDL_SYSWM_X11) {
    return 0;
  }
  return info.info.x11.window;
}

class WindowSinkXvfb : public ::testing::Test {
 protected:
  void SetUp() override {
    if (!test::findProgram("Xvfb")) {
      GTEST_SKIP() << "Xvfb is not installed (Debian package xvfb; run deploy/install-deps.sh)";
    }
    std::string why;
    if (!xvfb_.start(&why)) GTEST_SKIP() << "no Xvfb display could be started: " << why;
    display_.emplace("DISPLAY", xvfb_.display().c_str());
    driver_.emplace("SDL_VIDEODRIVER", "x11");
  }

  // Grabs until `check` passes (the server may lag the client a little) or 3 s pass.
  Screenshot grabUntil(const WindowSink& sink,
                       const std::function<bool(const Screenshot&)>& check) {
    const ::Window window = x11WindowOf(sink);
    EXPECT_NE(window, 0u) << "no X11 window behind the SDL window";
    Screenshot last;
    const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(3);
    while (window != 0) {
      if (auto shot = grabWindow(xvfb_.display(), window)) {
        last = std::move(*shot);
        if (check(last)) break;
      }
      if (std::chrono::steady_clock::now() > deadline) break;
      std::this_thread::sleep_for(std::chrono::milliseconds(20));
    }
    return last;
  }

  static void keep(const Screenshot& shot, const std::string& name) {
    if (shot.width == 0) return;
    const std::span<const uint8_t> bytes(reinterpret_cast<const uint8_t*>(shot.pixels.data()),
                                         shot.pixels.size() * 4);
    (void)writePngAtomic(test::artifactDir() / name, shot.width, shot.height, bytes,
                         static_cast<size_t>(shot.width) * 4);
  }

  Xvfb xvfb_;
  std::optional<ScopedEnv> display_, driver_;
};

constexpr uint32_t kRed = pixels::packRgba(230, 20, 20, 0);  // alpha 0 must not hide it
constexpr uint32_t kBlue = pixels::packRgba(20, 40, 230);
constexpr uint32_t kBezelRgb = 0x20F040;

TEST_F(WindowSinkXvfb, ShowsTilesInPlaceWithBezelsOnTheScreen) {
  // 2 × 1 tiles of 64 × 48 with an 8-pixel bezel: a 136 × 48 window at scale 1.
  const wall::WallGeometry wall = test::makeWall(2, 1, 64, 48, 8, 0);
  WindowOptions options;
  options.title = "metawall test";
  options.bezel_rgb = kBezelRgb;
  auto sink = WindowSink::open(wall, options);
  ASSERT_TRUE(sink) << sink.error().message();
  const pixels::TileBuffer left = test::solidTile(64, 48, kRed);
  const pixels::TileBuffer right = test::solidTile(64, 48, kBlue);
  const TileView views[] = {{0, 0, &left}, {1, 0, &right}};
  ASSERT_TRUE((*sink)->present(1, views));
  const uint32_t red = kRed | 0xFF000000u, blue = kBlue, bezel = opaqueFromRgb(kBezelRgb);
  const Screenshot shot = grabUntil(**sink, [&](const Screenshot& s) {
    return s.width == 136 && s.height == 48 && s.at(100, 24) == blue;
  });
  keep(shot, "window_2x1.png");
  ASSERT_EQ(shot.width, 136);
  ASSERT_EQ(shot.height, 48);
  EXPECT_EQ(shot.at(0, 0), red);
  EXPECT_EQ(shot.at(63, 47), red);
  EXPECT_EQ(shot.at(64, 10), bezel);
  EXPECT_EQ(shot.at(71, 40), bezel);
  EXPECT_EQ(shot.at(72, 0), blue);
  EXPECT_EQ(shot.at(135, 47), blue);
  ASSERT_TRUE((*sink)->finish());
  EXPECT_EQ((*sink)->windowId(), 0u);  // the window is gone
  EXPECT_FALSE((*sink)->present(2, views));
}

TEST_F(WindowSinkXvfb, ScalesALargeWallDownToFit) {
  // 4 × 1 tiles of 640 × 400, no bezels: 2560 × 400, shown at half size in 1280 × 200.
  const wall::WallGeometry wall = test::makeWall(4, 1, 640, 400);
  auto sink = WindowSink::open(wall, {});
  ASSERT_TRUE(sink) << sink.error().message();
  std::vector<pixels::TileBuffer> tiles;
  const uint32_t colours[] = {kBlue, pixels::packRgba(250, 250, 0), pixels::packRgba(0, 200, 200),
                              pixels::packRgba(90, 90, 90)};
  for (const uint32_t c : colours) tiles.push_back(test::solidTile(640, 400, c));
  const TileView views[] = {
      {0, 0, &tiles[0]}, {1, 0, &tiles[1]}, {2, 0, &tiles[2]}, {3, 0, &tiles[3]}};
  ASSERT_TRUE((*sink)->present(1, views));
  const Screenshot shot = grabUntil(**sink, [&](const Screenshot& s) {
    return s.width == 1280 && s.at(1279, 199) == colours[3];
  });
  keep(shot, "window_scaled_4x1.png");
  ASSERT_EQ(shot.width, 1280);
  ASSERT_EQ(shot.height, 200);
  for (int i = 0; i < 4; ++i) {
    EXPECT_EQ(shot.at(i * 320 + 2, 2), colours[i]) << "tile " << i;
    EXPECT_EQ(shot.at(i * 320 + 317, 197), colours[i]) << "tile " << i;
  }
}

TEST_F(WindowSinkXvfb, ClosingTheWindowCallsOnCloseOnce) {
  int closes = 0;
  WindowOptions options;
  options.on_close = [&] { ++closes; };
  auto sink = WindowSink::open(test::makeWall(1, 1, 32, 32), options);
  ASSERT_TRUE(sink) << sink.error().message();
  // What a window manager sends when the user clicks the close button.
  const ::Window window = x11WindowOf(**sink);
  ASSERT_NE(window, 0u);
  Display* display = XOpenDisplay(xvfb_.display().c_str());
  ASSERT_NE(display, nullptr);
  XEvent event{};
  event.xclient.type = ClientMessage;
  event.xclient.window = window;
  event.xclient.message_type = XInternAtom(display, "WM_PROTOCOLS", False);
  event.xclient.format = 32;
  event.xclient.data.l[0] = static_cast<long>(XInternAtom(display, "WM_DELETE_WINDOW", False));
  event.xclient.data.l[1] = CurrentTime;
  XSendEvent(display, window, False, NoEventMask, &event);
  XFlush(display);
  XCloseDisplay(display);
  const pixels::TileBuffer tile = test::solidTile(32, 32, kBlue);
  const TileView views[] = {{0, 0, &tile}};
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(3);
  for (uint64_t frame = 1; !(*sink)->closed() && std::chrono::steady_clock::now() < deadline;
       ++frame) {
    ASSERT_TRUE((*sink)->present(frame, views));  // pumps events, never blocks
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  }
  EXPECT_TRUE((*sink)->closed());
  EXPECT_EQ(closes, 1);
  EXPECT_TRUE((*sink)->present(1000, views));  // after close: nothing, and no error
  EXPECT_EQ(closes, 1);
}

// A key typed in the window reaches on_key as its character, once per press; keys that type no
// printable character do not.
TEST_F(WindowSinkXvfb, KeysPressedInTheWindowReachOnKey) {
  std::string keys;
  WindowOptions options;
  options.on_key = [&](char c) { keys += c; };
  auto sink = WindowSink::open(test::makeWall(1, 1, 32, 32), options);
  ASSERT_TRUE(sink) << sink.error().message();
  auto press = [&](SDL_Keycode key, uint8_t repeat) {
    SDL_Event event{};
    event.type = SDL_KEYDOWN;
    event.key.windowID = (*sink)->windowId();
    event.key.repeat = repeat;
    event.key.keysym.sym = key;
    ASSERT_EQ(SDL_PushEvent(&event), 1) << SDL_GetError();
  };
  press(SDLK_o, 0);
  press(SDLK_o, 1);  // held down: not a new press
  press(SDLK_LEFT, 0);
  press(SDLK_q, 0);
  (*sink)->pumpEvents();
  EXPECT_EQ(keys, "oq");
}

#endif  // METAWALL_TEST_HAVE_X11

}  // namespace
}  // namespace metawall::scanout

#include "ui/handheld_ui.h"

#include <SDL.h>
#include <imgui.h>
#include <imgui_impl_sdl.h>
#include <imgui_impl_sdlrenderer.h>

#include <cmath>

#include <fmt/format.h>

#include "metawall/core/file_io.h"
#include "metawall/core/log.h"
#include "metawall/scanout/png_io.h"
#include "metawall/scanout/window_sink.h"
#include "metawall/wall/hypervolume.h"

namespace metawall::handheld {

namespace {

// Touch targets: a fingertip covers about 9 mm, some 48 px on a handheld.
constexpr float kHandleRadiusPx = 16;
constexpr float kHandlePickRadiusPx = 40;
constexpr float kGazeIconRadiusPx = 14;
constexpr std::array<ImU32, 3> kAxisColours{IM_COL32(235, 80, 70, 255), IM_COL32(90, 200, 90, 255),
                                            IM_COL32(80, 140, 245, 255)};
constexpr std::array<const char*, 3> kAxisNames{"X", "Y", "Z"};

ImVec2 vec(const std::array<float, 2>& p) {
  return {p[0], p[1]};
}

}  // namespace

struct HandheldUi::Sdl {
  SDL_Window* window = nullptr;
  SDL_Renderer* renderer = nullptr;
  bool sdl_started = false;
  bool imgui_context = false;
  bool imgui_sdl = false;
  bool imgui_renderer = false;

  ~Sdl() {
    if (imgui_renderer) ImGui_ImplSDLRenderer_Shutdown();
    if (imgui_sdl) ImGui_ImplSDL2_Shutdown();
    if (imgui_context) ImGui::DestroyContext();
    if (renderer != nullptr) SDL_DestroyRenderer(renderer);
    if (window != nullptr) SDL_DestroyWindow(window);
    if (sdl_started) SDL_Quit();
  }
};

core::Result<std::unique_ptr<HandheldUi>> HandheldUi::create(net::EventLoop& loop,
                                                             UiOptions options,
                                                             ChangeCallback on_change,
                                                             QuitCallback on_quit) {
  if (!(options.frame_rate_hz > 0)) return core::Error("ui frame rate must be > 0");
  std::unique_ptr<HandheldUi> ui(
      new HandheldUi(loop, std::move(options), std::move(on_change), std::move(on_quit)));
  auto sdl = std::make_unique<Sdl>();
  if (SDL_Init(SDL_INIT_VIDEO) != 0)
    return core::Error(fmt::format("SDL_Init: {}", SDL_GetError()));
  sdl->sdl_started = true;
  MW_INFO("ui: SDL video driver '{}'", SDL_GetCurrentVideoDriver());
  // Without a display SDL falls back to a driver that shows nothing (offscreen): a touch UI no one
  // can touch, unless the user asked for that driver by name (SDL_VIDEODRIVER=offscreen).
  if (core::Status visible = scanout::requireVisibleVideoDriver(); !visible) {
    return visible.error();
  }
  sdl->window = SDL_CreateWindow(ui->options_.title.c_str(), SDL_WINDOWPOS_CENTERED,
                                 SDL_WINDOWPOS_CENTERED, ui->options_.width, ui->options_.height,
                                 SDL_WINDOW_SHOWN | SDL_WINDOW_RESIZABLE);
  if (sdl->window == nullptr) {
    return core::Error(fmt::format("SDL_CreateWindow: {}", SDL_GetError()));
  }
  // Any renderer SDL has (SDL_RENDER_DRIVER picks one, e.g. "software" under Xvfb); no vsync, the
  // loop timer paces the frames.
  sdl->renderer = SDL_CreateRenderer(sdl->window, -1, 0);
  if (sdl->renderer == nullptr) {
    return core::Error(fmt::format("SDL_CreateRenderer: {}", SDL_GetError()));
  }
  IMGUI_CHECKVERSION();
  ImGui::CreateContext();
  sdl->imgui_context = true;
  ImGuiIO& io = ImGui::GetIO();
  io.IniFilename = nullptr;  // nothing to remember between runs
  io.FontGlobalScale = 1.5f;
  ImGui::StyleColorsDark();
  ImGui::GetStyle().ScaleAllSizes(1.5f);
  ImGui::GetStyle().GrabMinSize = 40;
  if (!ImGui_ImplSDL2_InitForSDLRenderer(sdl->window)) return core::Error("ImGui SDL2 backend");
  sdl->imgui_sdl = true;
  if (!ImGui_ImplSDLRenderer_Init(sdl->renderer)) return core::Error("ImGui SDL renderer backend");
  sdl->imgui_renderer = true;
  ui->sdl_ = std::move(sdl);
  ui->timer_.startPeriodic(std::chrono::microseconds(
      std::max<int64_t>(1000, std::llround(1e6 / ui->options_.frame_rate_hz))));
  return ui;
}

HandheldUi::HandheldUi(net::EventLoop& loop, UiOptions options, ChangeCallback on_change,
                       QuitCallback on_quit)
    : options_(std::move(options)),
      on_change_(std::move(on_change)),
      on_quit_(std::move(on_quit)),
      timer_(loop, [this] {
        if (auto s = frame(nullptr, nullptr, nullptr); !s) {
          MW_ERROR("ui: {}", s.error().message());
        }
      }) {}

HandheldUi::~HandheldUi() {
  timer_.stop();
  sdl_.reset();
}

core::Status HandheldUi::frame(std::vector<uint8_t>* rgba, int* out_width, int* out_height) {
  SDL_Event event;
  while (SDL_PollEvent(&event)) {
    ImGui_ImplSDL2_ProcessEvent(&event);
    const bool close = event.type == SDL_QUIT || (event.type == SDL_WINDOWEVENT &&
                                                  event.window.event == SDL_WINDOWEVENT_CLOSE);
    if (close && on_quit_) on_quit_();
  }
  int width = 0, height = 0;
  SDL_GetWindowSize(sdl_->window, &width, &height);
  layout_ = layoutUi(options_.geometry, width, height);
  const UiLayout& l = layout_;
  const HandheldState before = state_;

  ImGui_ImplSDLRenderer_NewFrame();
  ImGui_ImplSDL2_NewFrame();
  // The backend reads the pointer through SDL's global mouse state, which SDL's X11 driver
  // refreshes only on raw (XInput2) motion: a warped pointer (xdotool, a remote desktop) would
  // leave it stale. The window's own mouse state follows every motion event, touches included.
  if (SDL_GetMouseFocus() == sdl_->window || ImGui::IsAnyMouseDown()) {
    int mx = 0, my = 0;
    SDL_GetMouseState(&mx, &my);
    ImGui::GetIO().MousePos = {static_cast<float>(mx), static_cast<float>(my)};
  }
  ImGui::NewFrame();
  ImGui::SetNextWindowPos({0, 0});
  ImGui::SetNextWindowSize({static_cast<float>(width), static_cast<float>(height)});
  ImGui::Begin("handheld", nullptr,
               ImGuiWindowFlags_NoDecoration | ImGuiWindowFlags_NoMove |
                   ImGuiWindowFlags_NoSavedSettings | ImGuiWindowFlags_NoBringToFrontOnFocus |
                   ImGuiWindowFlags_NoScrollWithMouse);
  ImDrawList* draw = ImGui::GetWindowDrawList();
  const ImVec2 mouse = ImGui::GetIO().MousePos;

  ImGui::SetCursorScreenPos({16, 8});
  ImGui::TextUnformatted(options_.title.c_str());

  // The wall: the plane (bezels dark), its tiles, the gaze icon. A touch anywhere on the area
  // places the gaze; dragging moves it (clamped to the wall).
  ImGui::SetCursorScreenPos({l.miniature_area.x, l.miniature_area.y});
  ImGui::InvisibleButton("wall", {l.miniature_area.w, l.miniature_area.h});
  if (ImGui::IsItemActive()) {
    const auto gaze = gazeAt(l.miniature, mouse.x, mouse.y);
    state_.gaze_x = gaze[0];
    state_.gaze_y = gaze[1];
  }
  const RectF& plane = l.miniature.plane;
  draw->AddRectFilled({plane.x, plane.y}, {plane.x + plane.w, plane.y + plane.h},
                      IM_COL32(8, 8, 10, 255));
  for (const RectF& t : l.miniature.tiles) {
    draw->AddRectFilled({t.x, t.y}, {t.x + t.w, t.y + t.h}, IM_COL32(52, 62, 80, 255));
    draw->AddRect({t.x, t.y}, {t.x + t.w, t.y + t.h}, IM_COL32(90, 104, 130, 255));
  }
  const ImVec2 g = vec(gazePoint(l.miniature, state_.gaze_x, state_.gaze_y));
  draw->AddCircleFilled(g, kGazeIconRadiusPx, IM_COL32(255, 200, 40, 200));
  draw->AddCircle(g, kGazeIconRadiusPx, IM_COL32(255, 255, 255, 255), 0, 2.0f);
  draw->AddLine({g.x - 2 * kGazeIconRadiusPx, g.y}, {g.x + 2 * kGazeIconRadiusPx, g.y},
                IM_COL32(255, 255, 255, 255), 2.0f);
  draw->AddLine({g.x, g.y - 2 * kGazeIconRadiusPx}, {g.x, g.y + 2 * kGazeIconRadiusPx},
                IM_COL32(255, 255, 255, 255), 2.0f);

  // The axis pad: a touch picks the handle tip nearest to it; dragging sets that axis's image.
  ImGui::SetCursorScreenPos({l.pad_area.x, l.pad_area.y});
  ImGui::InvisibleButton("axes", {l.pad_area.w, l.pad_area.h});
  if (ImGui::IsItemActivated()) {
    dragging_ = pickHandle(l.pad, state_.axes, mouse.x, mouse.y, kHandlePickRadiusPx);
  }
  if (ImGui::IsItemActive() && dragging_ >= 0) {
    state_.axes[static_cast<size_t>(dragging_)] = axisAt(l.pad, mouse.x, mouse.y);
  } else {
    dragging_ = -1;
  }
  const ImVec2 c{l.pad.center_x, l.pad.center_y};
  draw->AddRectFilled({l.pad_area.x, l.pad_area.y},
                      {l.pad_area.x + l.pad_area.w, l.pad_area.y + l.pad_area.h},
                      IM_COL32(30, 32, 38, 255), 8.0f);
  draw->AddCircle(c, l.pad.unit_px, IM_COL32(80, 80, 90, 255), 64, 1.5f);  // scale 1
  draw->AddCircle(c, l.pad.unit_px * static_cast<float>(l.pad.max_length),
                  IM_COL32(60, 60, 70, 255), 64, 1.0f);
  for (size_t i = 0; i < 3; ++i) {
    const ImVec2 tip = vec(axisPoint(l.pad, state_.axes[i]));
    draw->AddLine(c, tip, kAxisColours[i], 4.0f);
    draw->AddCircleFilled(tip, kHandleRadiusPx, kAxisColours[i]);
    draw->AddCircle(tip, kHandleRadiusPx, IM_COL32(255, 255, 255, 200), 0,
                    static_cast<int>(i) == dragging_ ? 3.0f : 1.0f);
    draw->AddText({tip.x + kHandleRadiusPx + 2, tip.y - kHandleRadiusPx}, kAxisColours[i],
                  kAxisNames[i]);
  }

  ImGui::SetCursorScreenPos({l.reset_button.x, l.reset_button.y});
  if (ImGui::Button("Reset", {l.reset_button.w, l.reset_button.h})) {
    state_.axes = kIdentityAxes;
    state_.zoom = 1.0;
  }
  ImGui::SetCursorScreenPos({l.zoom_slider.x, l.zoom_slider.y});
  float zoom = static_cast<float>(state_.zoom);
  if (ImGui::VSliderFloat("##zoom", {l.zoom_slider.w, l.zoom_slider.h}, &zoom, kMinZoom, kMaxZoom,
                          "%.2f", ImGuiSliderFlags_Logarithmic)) {
    state_.zoom = zoom;
  }
  const wall::HypervolumeView view = wall::hypervolumeView(state_.axes);
  ImGui::SetCursorScreenPos({l.pad_area.x + 8, l.pad_area.y + 8});
  ImGui::Text("gaze %.3f, %.3f", state_.gaze_x, state_.gaze_y);
  ImGui::SetCursorScreenPos(
      {l.pad_area.x + 8, l.pad_area.y + 8 + ImGui::GetTextLineHeightWithSpacing()});
  ImGui::Text("scale %.2f%s  zoom %.2f", view.scale, view.degenerate ? " (degenerate)" : "",
              state_.zoom);
  ImGui::End();

  ImGui::Render();
  SDL_SetRenderDrawColor(sdl_->renderer, 20, 22, 26, 255);
  SDL_RenderClear(sdl_->renderer);
  ImGui_ImplSDLRenderer_RenderDrawData(ImGui::GetDrawData());
  core::Status status;
  if (rgba != nullptr) {
    int w = 0, h = 0;
    if (SDL_GetRendererOutputSize(sdl_->renderer, &w, &h) != 0) {
      status = core::Error(fmt::format("SDL_GetRendererOutputSize: {}", SDL_GetError()));
    } else {
      rgba->assign(static_cast<size_t>(w) * static_cast<size_t>(h) * 4, 0);
      // ABGR8888 is R, G, B, A in memory on a little-endian host.
      if (SDL_RenderReadPixels(sdl_->renderer, nullptr, SDL_PIXELFORMAT_ABGR8888, rgba->data(),
                               w * 4) != 0) {
        status = core::Error(fmt::format("SDL_RenderReadPixels: {}", SDL_GetError()));
      }
      *out_width = w;
      *out_height = h;
    }
  }
  SDL_RenderPresent(sdl_->renderer);

  if (!layout_written_ && !options_.layout_path.empty()) writeLayout();
  if (!(state_ == before) && on_change_) on_change_(state_);
  return status;
}

void HandheldUi::writeLayout() {
  layout_written_ = true;
  const UiLayout& l = layout_;
  const RectF& p = l.miniature.plane;
  int width = 0, height = 0;
  SDL_GetWindowSize(sdl_->window, &width, &height);
  const std::string text =
      fmt::format("window {} {}\n", width, height) +
      fmt::format("miniature {} {} {} {}\n", p.x, p.y, p.w, p.h) +
      fmt::format("pad {} {} {}\n", l.pad.center_x, l.pad.center_y, l.pad.unit_px) +
      fmt::format("zoom {} {} {} {}\n", l.zoom_slider.x, l.zoom_slider.y, l.zoom_slider.w,
                  l.zoom_slider.h) +
      fmt::format("reset {} {} {} {}\n", l.reset_button.x, l.reset_button.y, l.reset_button.w,
                  l.reset_button.h);
  if (auto s = core::writeFileAtomic(options_.layout_path, text); !s) {
    MW_ERROR("ui: {}", s.error().message());
  }
}

core::Status HandheldUi::writeScreenshot(const std::string& path) {
  std::vector<uint8_t> rgba;
  int width = 0, height = 0;
  if (auto s = frame(&rgba, &width, &height); !s) return s.error().context("screenshot");
  return scanout::writePngAtomic(path, width, height, rgba, static_cast<size_t>(width) * 4,
                                 {.drop_alpha = true, .compression_level = 6});
}

}  // namespace metawall::handheld

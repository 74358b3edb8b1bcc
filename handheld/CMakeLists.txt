# handheld/: the handheld client (docs/ARCHITECTURE.md data flow step 1): states -> numbered, signed
# HandheldPackets -> UDP to metawall-stated at a steady rate; the orbit and gaze-script paths; the
# frame window of a frame-locked handheld that follows the wall through stated's stats;
# metawall-handheld with its touch UI (SDL2 + Dear ImGui, like the paper's Figure 4).
add_library(metawall_handheld STATIC
  src/frame_window.cpp
  src/handheld_client.cpp
  src/orbit.cpp
  src/packet_sequencer.cpp
  src/path.cpp
  src/script.cpp
  src/stated_follower.cpp
  src/ui_geometry.cpp
)
target_include_directories(metawall_handheld PUBLIC include)
target_link_libraries(metawall_handheld
  PUBLIC metawall_core metawall_net metawall_wall metawall_state metawall_auth metawall_proto
  PRIVATE fmt::fmt)

# The UI: SDL2 and Dear ImGui (cmake/FindImGui.cmake). The SDL backends come as sources; they are
# compiled here, with their warnings (third-party code) silenced for those two files alone.
find_package(SDL2 CONFIG REQUIRED)
find_package(ImGui REQUIRED)
find_package(CLI11 CONFIG REQUIRED)
set_source_files_properties(${ImGui_SDL_BACKEND_SOURCES} PROPERTIES COMPILE_OPTIONS "-w")

add_executable(metawall-handheld main.cpp ui/handheld_ui.cpp ${ImGui_SDL_BACKEND_SOURCES})
target_include_directories(metawall-handheld PRIVATE ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(metawall-handheld PRIVATE metawall_handheld metawall_daemon metawall_scanout
  ImGui::ImGui SDL2::SDL2 CLI11::CLI11 fmt::fmt)

# handheld/: the handheld client (docs/ARCHITECTURE.md data flow step 1): states -> numbered, signed
# HandheldPackets -> UDP to metawall-stated at a steady rate; the orbit and gaze-script paths;
# metawall-handheld with its touch UI (SDL2 + Dear ImGui, like the paper's Figure 4).
add_library(metawall_handheld STATIC
  src/handheld_client.cpp
  src/orbit.cpp
  src/packet_sequencer.cpp
  src/path.cpp
  src/script.cpp
  src/ui_geometry.cpp
)
target_include_directories(metawall_handheld PUBLIC include)
target_link_libraries(metawall_handheld
  PUBLIC metawall_core metawall_net metawall_wall metawall_state metawall_proto
  PRIVATE fmt::fmt)

# The UI: Debian's libimgui-dev ships the SDL backends as sources only; they are compiled here,
# with their warnings (third-party code) silenced for those two files alone.
find_package(PkgConfig REQUIRED)
pkg_check_modules(HANDHELD_UI REQUIRED IMPORTED_TARGET sdl2 imgui)
set(METAWALL_IMGUI_BACKENDS /usr/share/doc/libimgui-dev/examples/backends)
set(handheld_imgui_backends
  ${METAWALL_IMGUI_BACKENDS}/imgui_impl_sdl.cpp
  ${METAWALL_IMGUI_BACKENDS}/imgui_impl_sdlrenderer.cpp)
set_source_files_properties(${handheld_imgui_backends} PROPERTIES COMPILE_OPTIONS "-w")

add_executable(metawall-handheld main.cpp ui/handheld_ui.cpp ${handheld_imgui_backends})
target_include_directories(metawall-handheld PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}
  /usr/include/imgui/backends)
target_link_libraries(metawall-handheld PRIVATE metawall_handheld metawall_scanout
  PkgConfig::HANDHELD_UI fmt::fmt)

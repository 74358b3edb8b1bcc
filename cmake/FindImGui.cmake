# FindImGui: Dear ImGui as Debian's libimgui-dev installs it (a static library, no CMake package)
# and the SDL2 backends, which Debian ships as sources only (with the examples).
#
# Provides ImGui::ImGui (the library, its headers and the backends' headers) and
# ImGui_SDL_BACKEND_SOURCES (the backend sources for SDL2 and its renderer, to compile into the
# program that uses them). Set ImGui_BACKENDS_DIR to use backends from elsewhere.
find_path(ImGui_INCLUDE_DIR imgui.h PATH_SUFFIXES imgui)
find_library(ImGui_LIBRARY imgui)
find_library(ImGui_STB_LIBRARY stb)  # Debian's imgui.pc: Requires stb
find_path(ImGui_BACKENDS_DIR imgui_impl_sdl.cpp
  PATHS /usr/share/doc/libimgui-dev/examples/backends ${ImGui_INCLUDE_DIR}/backends)

include(FindPackageHandleStandardArgs)
find_package_handle_standard_args(ImGui
  REQUIRED_VARS ImGui_LIBRARY ImGui_STB_LIBRARY ImGui_INCLUDE_DIR ImGui_BACKENDS_DIR)

if(ImGui_FOUND AND NOT TARGET ImGui::ImGui)
  add_library(ImGui::ImGui STATIC IMPORTED)
  set_target_properties(ImGui::ImGui PROPERTIES
    IMPORTED_LOCATION ${ImGui_LIBRARY}
    INTERFACE_INCLUDE_DIRECTORIES "${ImGui_INCLUDE_DIR};${ImGui_INCLUDE_DIR}/backends")
  set_property(TARGET ImGui::ImGui APPEND PROPERTY INTERFACE_LINK_LIBRARIES ${ImGui_STB_LIBRARY} m)
  set(ImGui_SDL_BACKEND_SOURCES
    ${ImGui_BACKENDS_DIR}/imgui_impl_sdl.cpp ${ImGui_BACKENDS_DIR}/imgui_impl_sdlrenderer.cpp)
endif()
mark_as_advanced(ImGui_INCLUDE_DIR ImGui_LIBRARY ImGui_STB_LIBRARY ImGui_BACKENDS_DIR)

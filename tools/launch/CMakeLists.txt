# metawall-launch: the logic as a library (loopback wall copy, stats merging, systemd units and the
# wall's stream key, each daemon's command line, the notify socket, the process supervisor, the
# progress bar, the run's outputs, the checks before any daemon starts, and the supervised run that
# wires them), unit-tested in tests/unit/launch, and the program around it. The data set check is
# the renderers' own (libs/dataset), so that the launcher refuses exactly the data sets a renderer
# would.
find_package(nlohmann_json 3 REQUIRED)

# The unit templates of deploy/systemd/, embedded so the installed program needs no source tree.
set(_units ${PROJECT_SOURCE_DIR}/deploy/systemd)
file(READ ${_units}/metawall-stated.service.in STATED_UNIT)
file(READ ${_units}/metawall-renderd@.service.in RENDERD_UNIT)
file(READ ${_units}/metawall-compositord@.service.in COMPOSITORD_UNIT)
file(READ ${_units}/metawall-bridge@.service.in BRIDGE_UNIT)
file(READ ${_units}/metawall-webd.service.in WEBD_UNIT)
file(READ ${_units}/metawall.target.in TARGET_UNIT)
file(READ ${_units}/70-metawall-usb-pointers.rules.in UDEV_RULE)
set_property(DIRECTORY APPEND PROPERTY CMAKE_CONFIGURE_DEPENDS
  ${_units}/metawall-stated.service.in ${_units}/metawall-renderd@.service.in
  ${_units}/metawall-compositord@.service.in ${_units}/metawall-bridge@.service.in
  ${_units}/metawall-webd.service.in
  ${_units}/metawall.target.in
  ${_units}/70-metawall-usb-pointers.rules.in)
configure_file(unit_templates.cpp.in ${CMAKE_CURRENT_BINARY_DIR}/unit_templates.cpp @ONLY)

add_library(metawall_launch STATIC
  src/loopback_wall.cpp
  src/stats_merge.cpp
  src/systemd_units.cpp
  src/daemon_argv.cpp
  src/notify_socket.cpp
  src/supervisor.cpp
  src/progress_bar.cpp
  src/run_outputs.cpp
  src/preflight.cpp
  src/node_check.cpp
  src/web_url.cpp
  src/launcher.cpp
  ${CMAKE_CURRENT_BINARY_DIR}/unit_templates.cpp)
target_include_directories(metawall_launch PUBLIC include PRIVATE src)
# Where the installed tree keeps its notes and data, relative to the prefix (the directory above
# the one metawall-launch runs from), so that one build serves `cmake --install --prefix ANY` and
# the Debian package (/usr) alike: the units it writes run the programs that sit beside it and
# point their Documentation= at the notes installed with it (the top CMakeLists: DOCDIR/systemd.md).
target_compile_definitions(metawall_launch PUBLIC
  METAWALL_INSTALL_REL_DOCDIR="${CMAKE_INSTALL_DOCDIR}"
  METAWALL_INSTALL_REL_DATADIR="${CMAKE_INSTALL_DATADIR}")
target_link_libraries(metawall_launch
  PUBLIC metawall_core metawall_wall metawall_net metawall_proto nlohmann_json::nlohmann_json
  PRIVATE metawall_auth metawall_handheld metawall_state metawall_state_client metawall_scanout
    metawall_dataset metawall_daemon fmt::fmt)

add_executable(metawall-launch main.cpp)
target_link_libraries(metawall-launch PRIVATE metawall_launch metawall_daemon fmt::fmt)

# frames.png of a run: the launcher runs plot_frames.py from next to itself (build/bin), where the
# build copies it whenever it changes; the source tree's copy is the fallback for a program moved
# elsewhere.
set(_plot_frames ${CMAKE_RUNTIME_OUTPUT_DIRECTORY}/plot_frames.py)
add_custom_command(OUTPUT ${_plot_frames}
  COMMAND ${CMAKE_COMMAND} -E copy ${CMAKE_CURRENT_SOURCE_DIR}/plot_frames.py ${_plot_frames}
  DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/plot_frames.py
  COMMENT "Copying plot_frames.py next to metawall-launch")
add_custom_target(metawall_plot_frames DEPENDS ${_plot_frames})
add_dependencies(metawall-launch metawall_plot_frames)
target_compile_definitions(metawall_launch PRIVATE
  METAWALL_PLOT_FRAMES_SOURCE="${CMAKE_CURRENT_SOURCE_DIR}/plot_frames.py")

# The packaged defaults (units, udev rule, sysusers.d entry) for an install prefix: the top
# CMakeLists runs it at install time. Not installed itself.
add_executable(metawall_packaged_units packaged_units.cpp)
target_link_libraries(metawall_packaged_units PRIVATE metawall_launch fmt::fmt)

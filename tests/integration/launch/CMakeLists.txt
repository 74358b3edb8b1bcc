# metawall-launch as a real process: the whole stack on demo-3x3 with a tiny data set, its
# failure paths, --live under Xvfb (the window read back from the X server), `units` checked by systemd-analyze verify, and `units --check` on a node tree
# installed from `units` and a `metawall-prep --node` data set.
find_package(nlohmann_json 3 REQUIRED)

add_executable(metawall_launch_integration_tests launch_test.cpp
  frame_locked_test.cpp
  live_test.cpp
  x11_window_grab.cpp
  units_check_test.cpp
  ${PROJECT_SOURCE_DIR}/tests/integration/compositord/compositord_harness.cpp)
target_include_directories(metawall_launch_integration_tests PRIVATE
  ${PROJECT_SOURCE_DIR}/tests/integration/compositord)
target_link_libraries(metawall_launch_integration_tests PRIVATE metawall_test_process
  metawall_core metawall_pixels metawall_wall metawall_scanout metawall_proto metawall_state
  nlohmann_json::nlohmann_json fmt::fmt GTest::gtest_main)
# The live test reads the window's pixels back from the X server (XGetImage).
find_package(X11 REQUIRED)
target_link_libraries(metawall_launch_integration_tests PRIVATE X11::X11)
# The live test's window screenshot, kept for a person to look at.
target_compile_definitions(metawall_launch_integration_tests PRIVATE
  METAWALL_LAUNCH_ARTIFACT_DIR="${CMAKE_BINARY_DIR}/test-artifacts/launch")
add_dependencies(metawall_launch_integration_tests metawall-launch metawall-prep
  metawall-compositord)
foreach(t metawall-stated metawall-renderd metawall-handheld metawall-ctl metawall-webd)
  if(TARGET ${t})
    add_dependencies(metawall_launch_integration_tests ${t})
  endif()
endforeach()
gtest_discover_tests(metawall_launch_integration_tests TEST_PREFIX "launch." PROPERTIES
  TIMEOUT 240 LABELS integration)

# tests of handheld/ (the client library: orbit, scripts, paths, packets, UI geometry, sender, the
# frame window of a handheld that follows the wall)
add_executable(metawall_handheld_tests
  orbit_test.cpp
  script_test.cpp
  path_test.cpp
  packet_sequencer_test.cpp
  ui_geometry_test.cpp
  handheld_client_test.cpp
  frame_window_test.cpp
)
target_link_libraries(metawall_handheld_tests PRIVATE metawall_handheld metawall_state fmt::fmt
  GTest::gtest_main)
target_include_directories(metawall_handheld_tests PRIVATE ${PROJECT_SOURCE_DIR}/tests/support)
gtest_discover_tests(metawall_handheld_tests TEST_PREFIX "handheld." PROPERTIES TIMEOUT 60)

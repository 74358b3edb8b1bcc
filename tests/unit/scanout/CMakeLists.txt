# tests of libs/scanout
add_executable(metawall_scanout_tests
  test_support.h
  test_support.cpp
  png_io_test.cpp
  png_tile_sink_test.cpp
  stitched_wall_sink_test.cpp
  movie_sink_test.cpp
  window_sink_test.cpp
  kms_sink_test.cpp
  make_sink_test.cpp
  thumbnail_sink_test.cpp
)
target_link_libraries(metawall_scanout_tests PRIVATE metawall_scanout GTest::gtest_main fmt::fmt)
# The window test reads the X server's pixels back itself (a screenshot, not SDL's own buffer).
find_package(SDL2 CONFIG REQUIRED)
find_package(X11)
if(X11_FOUND)
  target_link_libraries(metawall_scanout_tests PRIVATE SDL2::SDL2 X11::X11)
  target_compile_definitions(metawall_scanout_tests PRIVATE METAWALL_TEST_HAVE_X11)
endif()
# Screenshots and other files worth looking at after a run.
target_compile_definitions(metawall_scanout_tests PRIVATE
  METAWALL_SCANOUT_ARTIFACT_DIR="${CMAKE_CURRENT_BINARY_DIR}/artifacts")
# The prefix makes `ctest -R '^scanout\.'` select exactly these tests.
gtest_discover_tests(metawall_scanout_tests TEST_PREFIX "scanout." DISCOVERY_TIMEOUT 30)
target_include_directories(metawall_scanout_tests PRIVATE ${PROJECT_SOURCE_DIR}/tests/support)

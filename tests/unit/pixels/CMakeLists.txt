# tests of libs/pixels
add_executable(metawall_pixels_tests
  test_fragments.h
  image_test.cpp
  fragment_codec_test.cpp
  fragment_validate_test.cpp
  composite_kernel_test.cpp
  compositor_test.cpp
  pyramid_round_trip_test.cpp
  image_compare_test.cpp
  overlay_test.cpp
)
target_link_libraries(metawall_pixels_tests PRIVATE metawall_pixels GTest::gtest_main)
# The prefix makes `ctest -R '^pixels\.'` select exactly these tests.
gtest_discover_tests(metawall_pixels_tests TEST_PREFIX "pixels.")

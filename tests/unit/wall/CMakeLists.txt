# tests of libs/wall
add_executable(metawall_wall_tests
  test_walls.h
  geometry_test.cpp
  acuity_test.cpp
  pyramid_test.cpp
  frustum_test.cpp
  planner_test.cpp
  from_wall_file_test.cpp
  wall_file_test.cpp
  wall_warnings_test.cpp
  hypervolume_test.cpp
  frame_view_test.cpp
  lod_governor_test.cpp
  lod_tau_test.cpp
  gaze_motion_test.cpp
  roles_test.cpp
  viewers_test.cpp
  head_frame_test.cpp
)
target_link_libraries(metawall_wall_tests PRIVATE metawall_wall GTest::gtest_main)
target_compile_definitions(metawall_wall_tests PRIVATE METAWALL_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
# The prefix makes `ctest -R '^wall\.'` select exactly these tests.
gtest_discover_tests(metawall_wall_tests TEST_PREFIX "wall.")

# Unit tests of tools/launch's pure parts: the loopback wall copy, stats merging, systemd units.
add_executable(metawall_launch_tests loopback_wall_test.cpp stats_merge_test.cpp
  systemd_units_test.cpp)
target_link_libraries(metawall_launch_tests PRIVATE metawall_launch metawall_core fmt::fmt
  GTest::gtest_main)
target_include_directories(metawall_launch_tests PRIVATE ${PROJECT_SOURCE_DIR}/tests/support)
target_compile_definitions(metawall_launch_tests PRIVATE
  METAWALL_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
gtest_discover_tests(metawall_launch_tests TEST_PREFIX "launch." PROPERTIES TIMEOUT 60)

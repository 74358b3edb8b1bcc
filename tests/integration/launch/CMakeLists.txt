# metawall-launch as a real process: the whole stack on demo-3x3 with a tiny data set, its
# failure paths, `units` checked by systemd-analyze verify, and `units --check` on a node tree
# installed from `units` and a `metawall-prep --node` data set.
find_package(nlohmann_json 3 REQUIRED)

add_executable(metawall_launch_integration_tests launch_test.cpp
  frame_locked_test.cpp
  units_check_test.cpp
  ${PROJECT_SOURCE_DIR}/tests/integration/compositord/compositord_harness.cpp)
target_include_directories(metawall_launch_integration_tests PRIVATE
  ${PROJECT_SOURCE_DIR}/tests/integration/compositord)
target_link_libraries(metawall_launch_integration_tests PRIVATE metawall_test_process
  metawall_core metawall_pixels metawall_wall metawall_scanout metawall_proto
  nlohmann_json::nlohmann_json fmt::fmt GTest::gtest_main)
add_dependencies(metawall_launch_integration_tests metawall-launch metawall-prep
  metawall-compositord)
foreach(t metawall-stated metawall-renderd metawall-handheld)
  if(TARGET ${t})
    add_dependencies(metawall_launch_integration_tests ${t})
  endif()
endforeach()
gtest_discover_tests(metawall_launch_integration_tests TEST_PREFIX "launch." PROPERTIES
  TIMEOUT 240 LABELS integration)

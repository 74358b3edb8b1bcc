# The whole stack: metawall-launch on the paper's wall at a reduced tile size, faults, the fovea
# against the full-resolution frame, the stack across network namespaces, and an outsider without
# the wall's stream key against a running wall.
find_package(nlohmann_json 3 REQUIRED)

add_executable(metawall_stack_tests stack_support.cpp stack_test.cpp correctness_test.cpp
  netns_test.cpp outsider_test.cpp dashboard_test.cpp viewers_test.cpp
  ${PROJECT_SOURCE_DIR}/tests/integration/compositord/compositord_harness.cpp)
target_include_directories(metawall_stack_tests PRIVATE
  ${PROJECT_SOURCE_DIR}/tests/integration/compositord)
target_link_libraries(metawall_stack_tests PRIVATE metawall_test_process metawall_core
  metawall_auth metawall_pixels metawall_wall metawall_scanout metawall_state
  metawall_state_client metawall_launch metawall_proto nlohmann_json::nlohmann_json fmt::fmt
  GTest::gtest_main)
add_dependencies(metawall_stack_tests metawall-launch metawall-prep metawall-compositord)
foreach(t metawall-stated metawall-renderd metawall-handheld metawall-ctl)
  if(TARGET ${t})
    add_dependencies(metawall_stack_tests ${t})
  endif()
endforeach()
# RUN_SERIAL: twenty processes each; two such runs side by side on two cores would make every
# deadline meaningless.
gtest_discover_tests(metawall_stack_tests TEST_PREFIX "stack." PROPERTIES
  TIMEOUT 300 LABELS integration RUN_SERIAL TRUE)

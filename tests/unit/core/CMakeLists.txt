add_executable(metawall_core_tests
  file_io_test.cpp
  host_port_test.cpp
  log_test.cpp
  int_math_test.cpp
  parallel_for_test.cpp
  result_test.cpp
  text_test.cpp
)
target_link_libraries(metawall_core_tests PRIVATE metawall_core GTest::gtest_main)
target_include_directories(metawall_core_tests PRIVATE ${PROJECT_SOURCE_DIR}/tests/support)
gtest_discover_tests(metawall_core_tests TEST_PREFIX "core.")

add_executable(metawall_daemon_tests
  command_line_test.cpp
  daemon_shell_test.cpp
  port_file_test.cpp
)
target_link_libraries(metawall_daemon_tests PRIVATE metawall_daemon GTest::gtest_main)
target_include_directories(metawall_daemon_tests PRIVATE ${PROJECT_SOURCE_DIR}/tests/support)
gtest_discover_tests(metawall_daemon_tests TEST_PREFIX "daemon." PROPERTIES TIMEOUT 60)

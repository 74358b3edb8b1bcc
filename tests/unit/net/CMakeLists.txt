add_executable(metawall_net_tests
  address_test.cpp
  event_loop_test.cpp
  udp_socket_test.cpp
  framed_stream_test.cpp
  blocking_framed_client_test.cpp
  metrics_test.cpp
  systemd_test.cpp
  stream_limits_test.cpp
)
target_link_libraries(metawall_net_tests PRIVATE metawall_net metawall_proto GTest::gtest_main)
gtest_discover_tests(metawall_net_tests TEST_PREFIX "net." PROPERTIES TIMEOUT 60)
target_include_directories(metawall_net_tests PRIVATE ${PROJECT_SOURCE_DIR}/tests/support)

add_executable(metawall_state_tests
  clock_offset_test.cpp
  device_table_test.cpp
  message_json_test.cpp
  packet_codec_test.cpp
  query_gate_test.cpp
  rate_limiter_test.cpp
  snapshot_latch_test.cpp
  state_service_test.cpp
)
target_link_libraries(metawall_state_tests PRIVATE metawall_state metawall_state_client metawall_proto fmt::fmt
  GTest::gtest_main)
# tests/unit/wall: its test walls (test_walls.h), for the gaze prediction's geometry.
target_include_directories(metawall_state_tests PRIVATE ${PROJECT_SOURCE_DIR}/tests/support
  ${PROJECT_SOURCE_DIR}/tests/unit/wall)
gtest_discover_tests(metawall_state_tests TEST_PREFIX "state." PROPERTIES TIMEOUT 60)

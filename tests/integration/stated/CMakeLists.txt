# metawall-stated and metawall-ctl as real processes on 127.0.0.1 (DaemonProcess of the
# compositord harness), fed by packets sealed with libs/state.
add_executable(metawall_stated_integration_tests stated_test.cpp
  ${PROJECT_SOURCE_DIR}/tests/integration/compositord/compositord_harness.cpp)
target_include_directories(metawall_stated_integration_tests PRIVATE
  ${PROJECT_SOURCE_DIR}/tests/integration/compositord)
target_link_libraries(metawall_stated_integration_tests PRIVATE metawall_test_process
  metawall_state metawall_state_client metawall_auth metawall_net metawall_core metawall_pixels metawall_wall metawall_proto fmt::fmt
  GTest::gtest_main)
add_dependencies(metawall_stated_integration_tests metawall-stated metawall-ctl)
gtest_discover_tests(metawall_stated_integration_tests TEST_PREFIX "stated."
  PROPERTIES TIMEOUT 60 LABELS integration)

# metawall-webd as a real process between WebSocket clients (ws_client.h: libwebsockets' client
# API, the phones) and a real metawall-stated on 127.0.0.1; metawall-ctl pair's URL and PNG.
find_package(PkgConfig REQUIRED)
pkg_check_modules(METAWALL_TEST_LWS REQUIRED IMPORTED_TARGET libwebsockets)
add_executable(metawall_webd_integration_tests webd_test.cpp ws_client.cpp
  ${PROJECT_SOURCE_DIR}/tests/integration/compositord/compositord_harness.cpp)
target_include_directories(metawall_webd_integration_tests PRIVATE
  ${PROJECT_SOURCE_DIR}/tests/integration/compositord)
target_link_libraries(metawall_webd_integration_tests PRIVATE metawall_test_process metawall_web
  metawall_state metawall_state_client metawall_auth metawall_net metawall_core metawall_pixels
  metawall_wall metawall_proto PkgConfig::METAWALL_TEST_LWS fmt::fmt GTest::gtest_main)
add_dependencies(metawall_webd_integration_tests metawall-webd metawall-stated metawall-ctl)
gtest_discover_tests(metawall_webd_integration_tests TEST_PREFIX "webd."
  PROPERTIES TIMEOUT 90 LABELS integration)

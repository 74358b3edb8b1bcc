# metawall-renderd as real processes: metawall-prep's data set, metawall-stated, three
# metawall-compositord and six renderers on loopback, and one renderer between compositors of the
# test's own that speak (or fail) the streams' handshake. The process harness of the compositord
# tests (DaemonProcess, port files, /metrics, stats lines) is compiled in here too.
add_executable(metawall_renderd_tests renderd_test.cpp
  ${PROJECT_SOURCE_DIR}/tests/integration/compositord/compositord_harness.cpp)
target_include_directories(metawall_renderd_tests PRIVATE
  ${PROJECT_SOURCE_DIR}/tests/integration/compositord)
target_link_libraries(metawall_renderd_tests PRIVATE metawall_test_process metawall_core
  metawall_auth metawall_pacing metawall_pixels metawall_wall metawall_scanout metawall_proto
  fmt::fmt GTest::gtest_main)
add_dependencies(metawall_renderd_tests metawall-renderd metawall-compositord metawall-prep)
if(TARGET metawall-stated)
  add_dependencies(metawall_renderd_tests metawall-stated)
endif()
# Each test starts its own processes on kernel-picked ports. They are heavy (up to ten processes,
# six GL contexts), so they do not run beside each other.
gtest_discover_tests(metawall_renderd_tests PROPERTIES TIMEOUT 90 LABELS integration
  RUN_SERIAL TRUE)

# metawall-compositord as real processes: fake renderers, PNG/movie/window outputs, swap barrier,
# the stream handshake as outsiders try it, and the caps on what strangers can make it hold.
add_executable(metawall_compositord_tests compositord_test.cpp compositord_harness.cpp
  pacing_fault_test.cpp bounds_test.cpp)
target_link_libraries(metawall_compositord_tests PRIVATE metawall_test_process metawall_core
  metawall_auth metawall_pixels metawall_wall metawall_scanout metawall_proto fmt::fmt GTest::gtest_main)
add_dependencies(metawall_compositord_tests metawall-compositord)
# Each test starts its own processes on kernel-picked ports, so they may run in parallel.
gtest_discover_tests(metawall_compositord_tests PROPERTIES TIMEOUT 60 LABELS integration)

# FrameStatsLog's JSON lines (no processes), read back into v1::FrameStats as the launcher does.
add_executable(metawall_compositord_stats_tests frame_stats_log_test.cpp)
target_link_libraries(metawall_compositord_stats_tests PRIVATE metawall_compositord
  metawall_proto GTest::gtest_main)
target_include_directories(metawall_compositord_stats_tests PRIVATE
  ${PROJECT_SOURCE_DIR}/tests/support)
gtest_discover_tests(metawall_compositord_stats_tests PROPERTIES TIMEOUT 30)

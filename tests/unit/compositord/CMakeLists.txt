# Unit tests of metawall-compositord's parts without processes: the master's and the followers'
# pacing rules, the Hello checks and the peer table (over loopback in this process), the option
# and wall resolution, and the frame ring.
add_executable(metawall_compositord_unit_tests
  compositor_config_test.cpp
  follower_pacing_test.cpp
  frame_overlay_test.cpp
  frame_ring_test.cpp
  master_pacing_test.cpp
  peer_table_test.cpp
)
target_link_libraries(metawall_compositord_unit_tests PRIVATE metawall_compositord metawall_pixels
  metawall_wall metawall_scanout metawall_proto fmt::fmt GTest::gtest_main)
target_include_directories(metawall_compositord_unit_tests PRIVATE
  ${PROJECT_SOURCE_DIR}/tests/support)
# The prefix makes `ctest -R '^compositord\.'` select exactly these tests.
gtest_discover_tests(metawall_compositord_unit_tests TEST_PREFIX "compositord."
  PROPERTIES TIMEOUT 60)

# Unit tests of metawall-renderd's parts, in process (no daemons, no GL): the grant queue's skip
# and timeout policy, the Hello gate and the compositor streams' handshake (pure, against the real
# accepting side of libs/auth), the fragments a frame becomes and how they are sent or dropped,
# and the snapshot fetcher against a stated-shaped peer (stated's own query gate) on a loopback
# socket.
add_executable(metawall_renderd_unit_tests grant_queue_test.cpp hello_gate_test.cpp
  compositor_session_test.cpp fragment_sender_test.cpp snapshot_fetcher_test.cpp)
target_link_libraries(metawall_renderd_unit_tests PRIVATE metawall_renderd metawall_auth
  metawall_net metawall_pacing metawall_pixels metawall_proto metawall_state GTest::gtest_main)
gtest_discover_tests(metawall_renderd_unit_tests TEST_PREFIX "renderd." PROPERTIES TIMEOUT 60)

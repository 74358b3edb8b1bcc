add_executable(metawall_auth_tests
  handshake_test.cpp
  hmac_sha256_test.cpp
  stream_key_test.cpp
)
target_link_libraries(metawall_auth_tests PRIVATE metawall_auth GTest::gtest_main)
target_include_directories(metawall_auth_tests PRIVATE ${PROJECT_SOURCE_DIR}/tests/support)
gtest_discover_tests(metawall_auth_tests TEST_PREFIX "auth." PROPERTIES TIMEOUT 60)

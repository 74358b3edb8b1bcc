# tests of libs/web
add_executable(metawall_web_tests
  pairing_test.cpp
  phone_message_test.cpp
  phone_session_test.cpp
  page_json_test.cpp
)
target_link_libraries(metawall_web_tests PRIVATE metawall_web metawall_handheld metawall_wall
  metawall_auth metawall_proto GTest::gtest_main)
# The prefix makes `ctest -R '^web\.'` select exactly these tests.
gtest_discover_tests(metawall_web_tests TEST_PREFIX "web.")

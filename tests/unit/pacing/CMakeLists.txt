# tests of libs/pacing
add_executable(metawall_pacing_tests frame_pacing_test.cpp start_pacer_test.cpp)
target_link_libraries(metawall_pacing_tests PRIVATE metawall_pacing GTest::gtest_main)
# The prefix makes `ctest -R '^pacing\.'` select exactly these tests.
gtest_discover_tests(metawall_pacing_tests TEST_PREFIX "pacing.")

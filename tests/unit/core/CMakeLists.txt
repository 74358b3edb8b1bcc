add_executable(metawall_core_tests wall_file_test.cpp result_test.cpp)
target_link_libraries(metawall_core_tests PRIVATE metawall_core GTest::gtest_main)
target_compile_definitions(metawall_core_tests PRIVATE METAWALL_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
gtest_discover_tests(metawall_core_tests TEST_PREFIX "core.")

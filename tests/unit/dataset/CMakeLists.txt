add_executable(metawall_dataset_tests dataset_test.cpp)
target_link_libraries(metawall_dataset_tests PRIVATE metawall_dataset GTest::gtest_main)
target_compile_definitions(metawall_dataset_tests PRIVATE METAWALL_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
gtest_discover_tests(metawall_dataset_tests TEST_PREFIX "dataset." PROPERTIES TIMEOUT 30)

# metawall-handheld against a real metawall-stated, read back through QueryClient and
# metawall-ctl: --script, --orbit (frame-locked, signed), bad keys, signals, --follow (the window
# ahead of the latched frames, and a restarted stated), and the touch UI driven by xdotool under
# Xvfb (its screenshot is kept in build/test-artifacts/).
find_package(nlohmann_json 3 REQUIRED)
add_executable(metawall_handheld_integration_tests
  handheld_test.cpp
  follow_test.cpp
  ${PROJECT_SOURCE_DIR}/tests/integration/compositord/compositord_harness.cpp)
target_include_directories(metawall_handheld_integration_tests PRIVATE
  ${PROJECT_SOURCE_DIR}/tests/integration/compositord)
target_link_libraries(metawall_handheld_integration_tests PRIVATE metawall_test_process
  metawall_handheld metawall_state metawall_state_client metawall_scanout metawall_pixels metawall_wall metawall_core
  metawall_proto nlohmann_json::nlohmann_json fmt::fmt GTest::gtest_main)
target_compile_definitions(metawall_handheld_integration_tests PRIVATE
  METAWALL_ARTIFACT_DIR="${CMAKE_BINARY_DIR}/test-artifacts")
add_dependencies(metawall_handheld_integration_tests metawall-handheld)
foreach(program metawall-stated metawall-ctl)
  if(TARGET ${program})
    add_dependencies(metawall_handheld_integration_tests ${program})
  endif()
endforeach()
# Each test starts its own stated (and Xvfb) on kernel-picked ports and displays.
gtest_discover_tests(metawall_handheld_integration_tests TEST_PREFIX "handheld_integration."
  PROPERTIES TIMEOUT 90 LABELS integration)

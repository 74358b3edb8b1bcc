# Unit tests of tools/launch's parts, in process: the loopback wall copy, stats merging, systemd
# units and the wall's stream key, each daemon's command line, the progress bar, the supervisor's
# helpers and its stop, the notify socket, the checks before any daemon starts, the run's
# outputs, what a node needs (its check) and a live run's web handheld address.
add_executable(metawall_launch_tests loopback_wall_test.cpp stats_merge_test.cpp
  systemd_units_test.cpp daemon_argv_test.cpp progress_bar_test.cpp supervisor_test.cpp
  notify_socket_test.cpp preflight_test.cpp run_outputs_test.cpp node_check_test.cpp
  web_url_test.cpp)
# node_check_test makes its data sets with metawall-prep's pipeline (metawall_prep).
target_link_libraries(metawall_launch_tests PRIVATE metawall_launch metawall_auth metawall_core
  metawall_prep fmt::fmt GTest::gtest_main)
target_include_directories(metawall_launch_tests PRIVATE ${PROJECT_SOURCE_DIR}/tests/support)
target_compile_definitions(metawall_launch_tests PRIVATE
  METAWALL_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
gtest_discover_tests(metawall_launch_tests TEST_PREFIX "launch." PROPERTIES TIMEOUT 60)

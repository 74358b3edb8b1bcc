# stated benchmark (tests/bench/stated.sh runs it): a load generator simulating 1,000 handhelds on
# loopback against a real metawall-stated, snapshot queries timed under that load.
add_executable(metawall_stated_load EXCLUDE_FROM_ALL ${CMAKE_CURRENT_SOURCE_DIR}/stated_load.cpp)
target_link_libraries(metawall_stated_load PRIVATE metawall_state metawall_state_client
  metawall_net metawall_wall metawall_proto fmt::fmt)
add_dependencies(metawall_bench metawall_stated_load metawall-stated)
add_executable(metawall_state_bench EXCLUDE_FROM_ALL ${CMAKE_CURRENT_SOURCE_DIR}/state_bench.cpp)
target_link_libraries(metawall_state_bench PRIVATE metawall_state benchmark::benchmark)
add_dependencies(metawall_bench metawall_state_bench)

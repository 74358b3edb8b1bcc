# Benchmarks: built by `make bench` (target metawall_bench), never by `make test`.
find_package(benchmark REQUIRED)
add_executable(metawall_prep_bench EXCLUDE_FROM_ALL prep_bench.cpp)
target_link_libraries(metawall_prep_bench PRIVATE metawall_mesh benchmark::benchmark)
add_executable(metawall_composite_bench EXCLUDE_FROM_ALL composite_bench.cpp)
target_link_libraries(metawall_composite_bench PRIVATE metawall_pixels benchmark::benchmark)
add_custom_target(metawall_bench DEPENDS metawall_prep_bench metawall-prep metawall_composite_bench)
# Each part's benchmarks: tests/bench/<part>.cmake adds its targets to metawall_bench, and
# tests/bench/<part>.sh is run by run.sh after the benchmarks above.
include(${CMAKE_CURRENT_SOURCE_DIR}/stated.cmake)
include(${CMAKE_CURRENT_SOURCE_DIR}/render.cmake)
include(${CMAKE_CURRENT_SOURCE_DIR}/launch.cmake)

# Render benchmark (tests/bench/render.sh runs it): one renderer per level of the paper-3x3
# pyramid on this machine's GL, culled against unculled in the same run.
add_executable(metawall_render_bench EXCLUDE_FROM_ALL ${CMAKE_CURRENT_SOURCE_DIR}/render_bench.cpp)
target_link_libraries(metawall_render_bench PRIVATE metawall_render metawall_mesh metawall_pixels
  fmt::fmt)
add_dependencies(metawall_bench metawall_render_bench)

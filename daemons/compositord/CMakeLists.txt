# metawall-compositord: the loop as a small library (integration tests and benchmarks link it)
# and the program around it.
add_library(metawall_compositord STATIC compositor_daemon.cpp frame_stats_log.cpp)
target_include_directories(metawall_compositord PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(metawall_compositord
  PUBLIC metawall_core metawall_net
  PRIVATE metawall_pixels metawall_wall metawall_scanout metawall_proto fmt::fmt)

add_executable(metawall-compositord main.cpp)
target_link_libraries(metawall-compositord PRIVATE metawall_compositord metawall_scanout fmt::fmt)

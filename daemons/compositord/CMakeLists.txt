# metawall-compositord: the loop as a small library (integration tests, unit tests and benchmarks
# link it) and the program around it. compositor_daemon.cpp wires the parts; each other file is
# one part of the daemon (see its header).
add_library(metawall_compositord STATIC
  compositor_daemon.cpp
  compositor_config.cpp
  compositor_metrics.cpp
  follower_link.cpp
  follower_pacing.cpp
  frame_overlay.cpp
  frame_ring.cpp
  frame_stats_log.cpp
  master_pacing.cpp
  peer_table.cpp
)
target_include_directories(metawall_compositord PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(metawall_compositord
  PUBLIC metawall_core metawall_auth metawall_net metawall_pacing metawall_wall
  PRIVATE metawall_daemon metawall_pixels metawall_scanout metawall_proto fmt::fmt)

add_executable(metawall-compositord main.cpp)
target_link_libraries(metawall-compositord PRIVATE metawall_compositord metawall_daemon metawall_scanout fmt::fmt)

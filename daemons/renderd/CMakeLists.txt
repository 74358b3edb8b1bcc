# metawall-renderd: the loop as a small library (integration tests, unit tests of its parts and
# benchmarks link it) and the program around it.
add_library(metawall_renderd STATIC render_daemon.cpp grant_queue.cpp
  snapshot_fetcher.cpp hello_gate.cpp fragment_sender.cpp compositor_session.cpp)
target_include_directories(metawall_renderd PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(metawall_renderd
  PUBLIC metawall_core metawall_net metawall_wall metawall_mesh metawall_dataset metawall_render
  metawall_pixels metawall_proto metawall_auth
  PRIVATE metawall_daemon metawall_pacing fmt::fmt)

add_executable(metawall-renderd main.cpp)
target_link_libraries(metawall-renderd PRIVATE metawall_renderd metawall_auth metawall_daemon
  fmt::fmt)

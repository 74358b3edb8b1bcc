# metawall-stated: the loop as a small library (integration tests and benchmarks link it) and the
# program around it.
add_library(metawall_stated STATIC stated_daemon.cpp)
target_include_directories(metawall_stated PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(metawall_stated
  PUBLIC metawall_core metawall_net metawall_state metawall_daemon
  PRIVATE metawall_usb metawall_wall metawall_proto fmt::fmt)

add_executable(metawall-stated main.cpp)
target_link_libraries(metawall-stated PRIVATE metawall_stated fmt::fmt)

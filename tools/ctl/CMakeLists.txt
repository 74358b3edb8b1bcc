# metawall-ctl: asks metawall-stated for its state, a latched snapshot or its counters.
add_executable(metawall-ctl main.cpp)
target_link_libraries(metawall-ctl PRIVATE metawall_daemon metawall_state_client metawall_core metawall_proto fmt::fmt)
